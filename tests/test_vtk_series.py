"""The ParaView series (dem.render.vtk_series) read back by an independent reader (meshio)."""
from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from dem import ContactLaw, Material, PrescribedMotion, Simulation, geometry, psd
from dem.engine.packing import lattice_positions
from dem.render.vtk_series import VtkSeries

meshio = pytest.importorskip("meshio", reason="the test extra installs meshio")


def _small_run(tmp_path, every_s):
    half = 0.01
    sim = Simulation((-half, -half, 0.0), (half, half, 0.04), record_every=20, seed=3, threads=1)
    grain = sim.add_material(Material("grain", density=2500.0, youngs=5e6, poisson=0.3))
    steel = sim.add_material(Material("steel", rigid=True))
    law = ContactLaw("linear", kn=2e3, ks=8e2, restitution=0.3, friction=0.5,
                     bond_tensile_N=0.05, bond_shear_N=0.05)
    sim.set_contact(grain, grain, law)
    sim.set_contact(grain, steel, law)
    sim.walls.add(geometry.PLANE, geometry.plane_row((0, 0, 0), (0, 0, 1)), steel)
    radii = psd.UniformRadius(0.0008, 0.001).sample(150, sim.rng)
    sim.add_particles(lattice_positions(150, (-half, -half, 0.0), (half, half, 0.04), 0.001, sim.rng),
                      radii, grain)
    rod = sim.add_tool("rod", PrescribedMotion([0.0, 0.01], [[0, 0, 0.03], [0.002, 0, 0.02]]))
    sim.add_tool_primitive(rod, geometry.CYLINDER,
                           geometry.cylinder_row((0, 0, 0), (0, 0, 1), 0.02, 0.002), steel)
    sim.run(steps=20)
    sim.install_bonds(gap_tolerance=3e-4)
    series = VtkSeries(str(tmp_path / "vtk"), every_s)
    sim.run(duration=0.004, callback=series)
    series.write(sim)                  # the final state, as the trials do at their end
    return sim, series


def test_series_reads_back_with_points_cells_and_times(tmp_path):
    sim, series = _small_run(tmp_path, every_s=0.001)
    root = ET.parse(tmp_path / "vtk" / "series.pvd").getroot()
    sets = root.find("Collection").findall("DataSet")
    times = sorted({float(d.get("timestep")) for d in sets})
    assert len(times) == len(series.times) >= 5
    assert np.all(np.diff(times[:-1]) >= 0.001 * (1 - 1e-6))      # one frame per 1 ms at most
    assert times[-1] == pytest.approx(sim.time)
    last = len(times) - 1
    parts = meshio.read(tmp_path / "vtk" / f"particles_{last:05d}.vtu")
    assert parts.points.shape == (sim.n_particles, 3)
    np.testing.assert_array_equal(parts.points, sim.pos)
    np.testing.assert_array_equal(parts.point_data["radius_m"].ravel(), sim.rad)
    assert parts.point_data["velocity_m_s"].shape == (sim.n_particles, 3)
    bonds = parts.point_data["bonds"].ravel()
    assert bonds.sum() == 2 * sim.bonds_intact > 0           # each intact bond counted at both ends
    walls = meshio.read(tmp_path / "vtk" / f"walls_{last:05d}.vtu")
    tool = walls.cell_data["tool"][0].ravel()
    assert (tool == -1).sum() == 2 and (tool == 0).sum() > 40    # the floor square; the rod's sides
    rod_pts = walls.points[walls.cells[0].data[tool == 0].ravel()]
    R, x = sim.tools[0].motion.pose(series.times[-1])
    assert np.allclose(rod_pts[:, 2].min(), x[2], atol=1e-9)     # the rod's tip where the motion put it


def test_bad_interval_is_refused(tmp_path):
    with pytest.raises(ValueError, match="vtk_every_s must be > 0"):
        VtkSeries(str(tmp_path), 0.0)

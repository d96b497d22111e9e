"""Bit-exact guard: short runs whose every output bit is pinned.

Any change that should leave the physics alone (moving code, splitting functions, renaming)
must leave these hashes unchanged. A change that alters a result on purpose (a new convention,
a reordered sum) updates the hash in the same commit and says why in its message.

Covered: Hertz and linear laws, tangential and rolling springs (spring and constant-torque
rolling), SJKR cohesion, contact bonds, plane and triangle-mesh walls, a cylinder tool, a moving tool, two
threads; and a quick-scale hopper trial's result (fill, discharge, pile).
"""
from __future__ import annotations

import numpy as np
import pytest

from _hashing import array_digest

from dem import ContactLaw, Material, PrescribedMotion, Simulation, geometry, psd
from dem.engine.packing import lattice_positions


_digest = array_digest


def _box(sim, half, wall_mat, mesh_floor: bool):
    if mesh_floor:   # two triangles, meeting on the diagonal under the bed
        a, b, c, d = (-half, -half, 0), (half, -half, 0), (half, half, 0), (-half, half, 0)
        sim.walls.add_mesh(np.array([[a, b, c], [a, c, d]], dtype=float), wall_mat)
    else:
        sim.walls.add(geometry.PLANE, geometry.plane_row((0, 0, 0), (0, 0, 1)), wall_mat)
    for normal in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)):
        sim.walls.add(geometry.PLANE, geometry.plane_row(-half * np.array(normal), normal), wall_mat)


def _guard_sim(model: str, threads: int) -> Simulation:
    half = 0.015
    sim = Simulation(domain_lo=(-half, -half, 0.0), domain_hi=(half, half, 0.08), record_every=50,
                     seed=7, threads=threads)
    grain = sim.add_material(Material("grain", density=2500.0, youngs=5e6, poisson=0.3))
    steel = sim.add_material(Material("steel", rigid=True))
    if model == "hertz":
        law = ContactLaw("hertz", restitution=0.4, friction=0.5, rolling_friction=0.3,
                         cohesion_energy_density=3e4)
        wall = ContactLaw("hertz", restitution=0.4, friction=0.4, rolling_friction=0.2,
                          rolling_model="constant")
    else:
        law = ContactLaw("linear", kn=2e3, ks=8e2, restitution=0.3, friction=0.6,
                         rolling_friction=0.2, bond_tensile_N=0.05, bond_shear_N=0.05)
        wall = ContactLaw("linear", kn=2e3, ks=8e2, restitution=0.3, friction=0.4)
    sim.set_contact(grain, grain, law)
    sim.set_contact(grain, steel, wall)
    _box(sim, half, steel, mesh_floor=(model == "linear"))
    n = 1200
    radii = psd.UniformRadius(0.0007, 0.0011).sample(n, sim.rng)
    sim.add_particles(lattice_positions(n, (-half, -half, 0.0), (half, half, 0.08), 0.0011, sim.rng),
                      radii, grain)
    rod = sim.add_tool("rod", PrescribedMotion([0.0, 0.002, 0.008],
                                               [[0, 0, 0.02], [0, 0, 0.02], [0.002, 0, 0.006]]))
    sim.add_tool_primitive(rod, geometry.CYLINDER,
                           geometry.cylinder_row((0, 0, 0), (0, 0, 1), 0.04, 0.003), steel)
    return sim


def _run_digest(model: str, threads: int) -> str:
    sim = _guard_sim(model, threads)
    sim.run(steps=300)
    if model == "linear":
        sim.install_bonds(gap_tolerance=4e-4)
    sim.run(steps=300)
    ts = sim.timeseries()
    return _digest(sim.pos, sim.vel, sim.omg, sim.rad, ts.to_numpy(dtype=np.float64))


#: pinned results (sha256 of positions, velocities, spins, radii and the time series, 16 hex)
EXPECTED = {
    "hertz": "2832cb5a6d7ffee4",
    "linear": "fa35c38566bda81d",
    "hopper": "e09e5b05757fe7e8",
}


@pytest.mark.parametrize("model", ["hertz", "linear"])
def test_engine_bits_are_pinned(model):
    got = _run_digest(model, threads=2)
    assert got == EXPECTED[model], f"{model} run changed: {got}"


def test_hopper_trial_bits_are_pinned(tmp_path):
    from dem.io.card import load_card
    from dem.trials.hopper import HopperConfig, run_hopper_trial

    r = run_hopper_trial(load_card(None), HopperConfig(opening_m=0.05, scale="quick", seed=0,
                                                       threads=2, cache=str(tmp_path), max_s=1.0))
    d = r.to_dict()
    timing = {"wall_s", "fill_wall_s", "cache_hit"}
    nums = [float(d[k]) for k in sorted(d)
            if k not in timing and isinstance(d[k], (int, float, bool))]
    got = _digest(np.array(nums, dtype=np.float64), r.timeseries.to_numpy(dtype=np.float64))
    assert got == EXPECTED["hopper"], f"hopper trial changed: {got} ({d})"

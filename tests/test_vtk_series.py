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
    record_s = sim.record_every * sim.dt                         # frames at the nearest record
    assert np.all(np.diff(times[:-1]) >= 0.001 - record_s)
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


# ---------------------------------------------------------------- dem fill, dem orifice
def _pvd_times(folder) -> list:
    sets = ET.parse(folder / "series.pvd").getroot().find("Collection").findall("DataSet")
    assert [d.get("file") for d in sets] == [f"{name}_{i:05d}.vtu" for i in range(len(sets) // 2)
                                             for name in ("particles", "walls")]
    return [float(d.get("timestep")) for d in sets[::2]]


def _spy_on_writes(monkeypatch) -> dict:
    """frame index -> (particles, time s) of the simulation each frame was written from."""
    seen, write = {}, VtkSeries.write

    def spy(self, sim):
        seen[len(self.times)] = (sim.n_particles, float(sim.time))
        write(self, sim)
    monkeypatch.setattr(VtkSeries, "write", spy)
    return seen


def _check_frames(folder, every_s, dt, seen) -> list:
    """Every frame read back: point count = the particles at that frame, a walls file; frame
    times S apart within a time step (the last one is the final state). Returns the frames."""
    times = _pvd_times(folder)
    assert len(times) == len(seen) >= 5 and times[0] == 0.0
    assert np.all(np.abs(np.diff(times[:-1]) - every_s) <= dt * (1 + 1e-6)), np.diff(times)
    frames = []
    for i, t in enumerate(times):
        parts = meshio.read(folder / f"particles_{i:05d}.vtu")
        assert parts.points.shape == (seen[i][0], 3) and t == seen[i][1]
        walls = meshio.read(folder / f"walls_{i:05d}.vtu")
        assert len(walls.cells[0].data) > 0 and np.all(walls.cell_data["tool"][0] == -1)
        frames.append(parts)
    return frames


def _fill_card():
    """The seed card with larger grains (as tests/test_bin_fill.py): a longer time step."""
    import copy

    from dem.io.card import card_from_dict, load_card
    d = copy.deepcopy(load_card(None).data)
    d["classes"][0]["radius"] = {"kind": "uniform", "r_min_m": 0.002, "r_max_m": 0.003}
    d["classes"][1]["radius"] = {"kind": "uniform", "r_min_m": 0.003, "r_max_m": 0.004}
    return card_from_dict(d)


def test_fill_series_reads_back_and_continues_on_resume(tmp_path, monkeypatch):
    """``run_fill(vtk_every_s=S)`` (what ``dem fill --vtk-every S`` calls): frames from t = 0
    (layer 0 generated) through both layers to the bed as written; a fill interrupted in its
    second layer and resumed from the checkpoint writes the same series, frame for frame."""
    import dem.trials.fill as fill
    from dem.trials.bed import load_bed

    card = _fill_card()
    spec = fill.FillSpec(length_m=0.05, width_m=0.04, layers=[("coarse", 40), ("fine", 80)],
                         gen_lo_m=0.03, gen_hi_m=0.06, max_settle_s=0.1, scale="test")
    seen = _spy_on_writes(monkeypatch)
    ref = str(tmp_path / "ref.npz")
    summary = fill.run_fill(ref, card=card, spec=spec, seed=3, threads=1, progress=False,
                            vtk_every_s=0.01)
    folder = tmp_path / "ref_vtk"
    assert fill.vtk_folder(ref) == str(folder)
    frames = _check_frames(folder, 0.01, summary["dt_s"], seen)
    counts = [f.points.shape[0] for f in frames]
    assert counts[0] == 40 and 120 in counts                    # layer 0 alone, then both
    np.testing.assert_array_equal(frames[-1].points, load_bed(ref).pos)   # after the rim cut
    assert len(list(folder.glob("*.vtu"))) == 2 * len(frames)
    monkeypatch.undo()

    orig, calls = fill._fill_layer, []

    def interrupted(*a, **k):                # layer 1 stops after 5 frame checks (records)
        if not calls:
            calls.append(1)
            return orig(*a, **k)
        a = list(a)
        series = a[7]

        def boom(sim):
            calls.append(1)
            series(sim)
            if len(calls) > 6:
                raise KeyboardInterrupt
        a[7] = boom
        return orig(*a, **k)
    out = str(tmp_path / "cut.npz")
    monkeypatch.setattr(fill, "_fill_layer", interrupted)
    with pytest.raises(KeyboardInterrupt):
        fill.run_fill(out, card=card, spec=spec, seed=3, threads=1, progress=False, vtk_every_s=0.01)
    monkeypatch.undo()
    partial = _pvd_times(tmp_path / "cut_vtk")
    layer0_end = summary["layers"][0]["fall_s"] + summary["layers"][0]["settle_s"]
    assert partial[-1] > layer0_end + 0.015 and len(partial) < len(frames)  # past the checkpoint
    last = tmp_path / "cut_vtk" / f"particles_{len(partial) - 1:05d}.vtu"
    last.write_text("not this one")                             # rewritten by the resumed fill
    (tmp_path / "cut_vtk" / "walls_00999.vtu").write_text("")   # deleted by it
    fill.run_fill(out, card=card, spec=spec, seed=3, threads=1, progress=False, vtk_every_s=0.01)
    assert _pvd_times(tmp_path / "cut_vtk") == _pvd_times(folder)
    assert sorted(p.name for p in (tmp_path / "cut_vtk").iterdir()) == sorted(p.name for p in folder.iterdir())
    for i, f in enumerate(frames):
        np.testing.assert_array_equal(meshio.read(tmp_path / "cut_vtk" / f"particles_{i:05d}.vtu").points,
                                      f.points)


def test_orifice_series_reads_back(tmp_path, monkeypatch):
    """``dem orifice --vtk-every S``: the discharge from t = 0 (orifice open) to the end, the
    particles' mass in each frame falling as they leave; the run's figures are the same as
    without the series."""
    import json

    from dem.cli.main import main
    from dem.trials.orifice import OrificeConfig, run_orifice

    seen = _spy_on_writes(monkeypatch)
    out = tmp_path / "orifice"
    args = ["--diameter", "0.04", "--box-half", "0.03", "--fill-height", "0.05",
            "--max-time", "0.15", "--threads", "1"]
    assert main(["orifice", *args, "--vtk-every", "0.01", "--out", str(out)]) == 0
    res = json.loads((out / "result.json").read_text())
    frames = _check_frames(out / "vtk", 0.01, res["dt_s"], seen)
    mass = [1000.0 * 4 / 3 * np.pi * float(np.sum(f.point_data["radius_m"] ** 3)) for f in frames]
    assert frames[0].points.shape[0] == res["particles"]
    assert mass[0] == pytest.approx(res["total_mass_kg"], rel=1e-12)
    assert mass[-1] == pytest.approx(res["total_mass_kg"] - res["discharged_mass_kg"], rel=1e-12)
    assert res["discharged_mass_kg"] > 0.1 * res["total_mass_kg"] and np.all(np.diff(mass) <= 0)
    plain = run_orifice(OrificeConfig(0.04, "square", 0.05, 0.03, threads=1, max_s=0.15))
    for key in ("mass_flow_rate_kg_s", "discharged_mass_kg", "simulated_s", "stop_reason"):
        assert plain[key] == res[key], key


@pytest.mark.parametrize("command,out", [("fill", "bed.npz"), ("orifice", "orifice")])
@pytest.mark.parametrize("value", ["0", "-0.01", "nan"])
def test_cli_refuses_a_bad_vtk_interval(tmp_path, capsys, command, out, value):
    from dem.cli.main import main

    extra = ["--diameter", "0.04"] if command == "orifice" else []
    assert main([command, *extra, "--vtk-every", value, "--out", str(tmp_path / out)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [f"dem {command}: error: --vtk-every must be > 0 s, got {float(value)}"]
    assert not (tmp_path / "bed_vtk").exists() and not (tmp_path / out / "vtk").exists()

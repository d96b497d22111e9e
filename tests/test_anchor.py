"""Anchor runs on a small test bed: force signs and phases, the tool-force check on a static
plate, Albert et al.'s drag scaling for a single rod, tool-spec validation, CLI bad input."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from dem import geometry as geo
from dem.trials.anchor import AnchorConfig, run_anchor
from dem.trials.fill import run_fill
from dem.engine.kinematics import PrescribedMotion
from dem.engine.materials import ContactLaw, Material
from dem.engine.simulation import Simulation
from dem.io.tool_spec import load_tool_spec, spec_from_dict
from test_bin_fill import _card, _spec

CFG = dict(depth_m=0.02, drag_m=0.05, insert_speed_m_s=0.2, drag_speed_m_s=0.2,
           retract_speed_m_s=0.2, hold_s=0.03,
           clearance_m=0.015)


def passive_coefficient(phi_deg: float) -> float:
    """Rankine passive earth-pressure coefficient K_p = (1 + sin phi) / (1 - sin phi)."""
    s = math.sin(math.radians(phi_deg))
    return (1.0 + s) / (1.0 - s)


# Albert constant eta = F / (rho_b g d h^2) of a rod of diameter d dragged at depth h (Albert et
# al., PRL 1999: F ~ rho g d h^2). Earth pressure gives eta from the friction angle phi
# (../shared/reference/regolith_and_laws.md): Broms (1964), the ultimate lateral reaction of a pile
# in sand p_u = 3 K_p gamma z d, integrated over the depth: eta = 1.5 K_p; Rankine, a plane wall
# without the 3-D wedge: eta = 0.5 K_p.
#: any granular bed (phi 20-50 deg): from Rankine at 20 deg (1.02) to Broms at 50 deg (11.3)
ETA_BAND = (0.5 * passive_coefficient(20.0), 1.5 * passive_coefficient(50.0))
#: this bed, spheres with mu = 0.5 and no rolling resistance: DEM studies of such spheres report
#: friction angles of about 20-25 deg at the critical state and at most ~30-35 deg at peak in dense
#: packings (e.g. Thornton 2000, Geotechnique 50), so Broms at 20-35 deg: 3.06-5.54
ETA_BROMS_BED = (1.5 * passive_coefficient(20.0), 1.5 * passive_coefficient(35.0))


@pytest.fixture(scope="module")
def bed(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("anchorbed") / "bed.npz")
    run_fill(out, card=_card(), spec=_spec(), seed=2, threads=1, progress=False)
    return out


@pytest.fixture(scope="module")
def three_rod_run(bed, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("anchor3"))
    summary = run_anchor(out, bed, card=_card(), tool="three_rod", cfg=AnchorConfig(**CFG),
                         threads=1, progress=False)
    return out, summary, pd.read_csv(os.path.join(out, "forces.csv"))


def test_outputs_and_sampling(three_rod_run):
    out, summary, f = three_rod_run
    for name in ("forces.csv", "summary.json", "surface.npz", "surface.png", "forces.png"):
        assert os.path.exists(os.path.join(out, name)), name
    for col in ("t_s", "x_m", "z_m", "holding_N", "perpendicular_N", "phase"):
        assert col in f.columns
    assert np.all(np.diff(f.t_s) <= 1e-3 + 1e-12)  # >= 1 kHz
    assert set(f.phase) == {"insert", "drag", "retract", "hold"}
    for key in ("peak_insertion_N", "mean_holding_N", "peak_holding_N", "holding_buildup_N_per_m",
                "peak_disengagement_N"):
        assert math.isfinite(json.load(open(os.path.join(out, "summary.json")))[key])
    s = np.load(os.path.join(out, "surface.npz"))
    assert s["before_m"].shape == s["after_m"].shape
    # the bed's settled contact state was restored before the bonds were installed
    assert summary["bed_contact_histories"] > summary["particles"] and summary["bonds_installed"] > 0


def test_positions_only_bed_warns_and_loses_its_bonds_faster(bed, three_rod_run, tmp_path):
    """A bed without its contact state (format dem-bed-1) still runs, with a warning; its bonds
    break faster at the start (the contacts slip to rebuild their friction springs)."""
    import dataclasses

    from dem.trials.bed import load_bed

    _, full, f_full = three_rod_run
    msgs = []
    s = run_anchor(str(tmp_path), dataclasses.replace(load_bed(bed), contacts=None), card=_card(),
                   cfg=AnchorConfig(**{**CFG, "drag_m": 0.005, "hold_s": 0.0}), threads=1,
                   progress=False, plots=False, log=msgs.append)
    assert any("positions only" in m for m in msgs)
    assert s["bed_contact_histories"] == 0 and s["bonds_installed"] == full["bonds_installed"]
    f = pd.read_csv(tmp_path / "forces.csv")
    t = 0.005  # before the rods reach the surface (clearance 15 mm at 0.2 m/s: 0.075 s)
    at = lambda frame: int(frame.bonds_intact[frame.t_s <= t].iloc[-1])  # noqa: E731
    assert at(f) < 0.8 * at(f_full), (at(f), at(f_full))


def _buried_insertion(out_dir, summary):
    """(depth below the mean surface (m), perpendicular force (N)) of the insertion samples
    taken with the reference point more than 2 mm deep."""
    f = pd.read_csv(os.path.join(out_dir, "forces.csv"))
    ins = f[f.phase == "insert"]
    depth = summary["surface_z_m"] - ins.z_m
    keep = depth > 0.002
    return depth[keep].to_numpy(), ins.perpendicular_N[keep].to_numpy()


@pytest.fixture(scope="module")
def insertion_realizations(three_rod_run, tmp_path_factory):
    """The three-rod insertion in five independent beds (fill seeds 2-6; seed 2 is the
    module's full run, the others stop after 2 mm of drag)."""
    out, summary, _ = three_rod_run
    runs = [_buried_insertion(out, summary)]
    for seed in (3, 4, 5, 6):
        d = tmp_path_factory.mktemp(f"insert{seed}")
        run_fill(str(d / "bed.npz"), card=_card(), spec=_spec(), seed=seed, threads=1,
                 progress=False)
        s = run_anchor(str(d), str(d / "bed.npz"), card=_card(), tool="three_rod",
                       cfg=AnchorConfig(**{**CFG, "drag_m": 0.002, "hold_s": 0.0}), threads=1,
                       progress=False, plots=False)
        runs.append(_buried_insertion(str(d), s))
    return runs


def test_insertion_force_positive_and_growing(three_rod_run, insertion_realizations):
    """The resistance to insertion grows with depth. One small bed is too noisy to show it
    reliably (a few grains carry the rod tips: in 1 of 14 beds tried, 2026-12-13, the deeper half
    of the burial was only 4 % above the shallower half), so the trend is tested on five
    independent beds together: the mean force over the deeper half of each burial against the
    mean over its shallower half. A force growing linearly from zero at the surface gives a ratio
    of about 2.4 (half means at about 0.65 and 1.55 cm); no growth gives 1. The 14 beds tried
    (two engine builds, fill seeds 2-6, full or insertion-only runs) gave 1.04-3.2 one by one,
    2.0 on average."""
    _, summary, _ = three_rod_run
    shallow, deep = [], []
    for depth, force in insertion_realizations:
        mid = np.median(depth)
        shallow.append(force[depth < mid].mean())
        deep.append(force[depth >= mid].mean())
    assert np.mean(deep) > 1.3 * np.mean(shallow), (shallow, deep)
    for depth, force in insertion_realizations:
        assert force.mean() > 0
    assert summary["peak_insertion_N"] > 0


def test_forces_near_zero_before_contact_and_after_retraction(three_rod_run):
    _, summary, f = three_rod_run
    ref = summary["peak_insertion_N"]
    before = f[(f.phase == "insert") & (f.z_m > summary["surface_z_m"] + 0.011)]
    after = f[f.phase == "hold"]
    assert len(before) and len(after)
    for part in (before, after):
        assert np.abs(part.holding_N).max() < 0.05 * ref
        assert np.abs(part.perpendicular_N).max() < 0.05 * ref


def test_holding_positive_during_drag(three_rod_run):
    _, summary, f = three_rod_run
    drag = f[(f.phase == "drag") & (f.drag_distance_m > 0.005)]
    assert summary["mean_holding_N"] > 0
    assert np.mean(drag.holding_N > 0) > 0.9


def test_static_plate_force_equals_weight():
    """A box tool held still; spheres resting on it: the recorded Fz is -(total weight)."""
    sim = Simulation((-0.05, -0.05, -0.02), (0.05, 0.05, 0.1), record_every=200, threads=1,
                     local_damping=0.7)
    g = sim.add_material(Material("g", density=2000.0))
    steel = sim.add_material(Material("steel", rigid=True))
    law = ContactLaw("linear", kn=1e4, ks=1e4, restitution=0.3, friction=0.5)
    sim.set_contact(g, g, law)
    sim.set_contact(g, steel, law)
    plate = sim.add_tool("plate", PrescribedMotion.static((0.0, 0.0, 0.0)))
    sim.add_tool_primitive(plate, geo.BOX, geo.box_row((0, 0, -0.002), (0.03, 0.03, 0.002)), steel)
    r = 0.002
    xs = np.arange(-2, 3) * 0.0045
    pts = np.array([[x, y, r * 1.01] for x in xs for y in xs] +
                   [[x, y, 3.3 * r] for x in xs[:-1] + 0.00225 for y in xs[:-1] + 0.00225])
    sim.add_particles(pts, np.full(len(pts), r), g)
    sim.run(duration=0.4)
    weight = float(sim.mass.sum()) * 9.81
    assert sim.removed == 0
    fz = sim.timeseries().plate_Fz_mean_N.iloc[-1]
    assert abs(fz + weight) < 0.01 * weight, (fz, weight)


@pytest.fixture(scope="module")
def single_rod_eta(bed, tmp_path_factory):
    """Cohesionless bed (bonds off), drag of one vertical rod (d 6.5 mm) at h = 2 cm, 0.1 m/s:
    the mean holding force over the second half of the drag over rho_b g d h^2."""
    out = tmp_path_factory.mktemp("rod")
    card = _card().with_values(bond_tensile_N=0.0, bond_shear_N=0.0)
    cfg = AnchorConfig(**{**CFG, "drag_speed_m_s": 0.1})
    s = run_anchor(str(out), bed, card=card, tool="single_rod", cfg=cfg, threads=1,
                   progress=False, plots=False)
    f = pd.read_csv(out / "forces.csv")
    drag = f[(f.phase == "drag") & (f.drag_distance_m > 0.5 * CFG["drag_m"])]
    from dem.trials.bed import load_bed
    b = load_bed(bed)
    rho_b = 1000.0 * np.sum(4 / 3 * np.pi * b.rad**3) / (b.length * b.width * s["surface_z_m"])
    eta = drag.holding_N.mean() / (rho_b * 9.81 * 0.0065 * CFG["depth_m"] ** 2)
    print(f"Albert constant eta = {eta:.3g} (rho_b {rho_b:.0f} kg/m3)")
    return eta


def test_single_rod_drag_albert_scaling(single_rod_eta):
    """eta within the earth-pressure envelope of any granular bed, Rankine at phi = 20 deg to
    Broms at 50 deg: 1.02-11.3 (was 1-50). Measured 7.0 on this bed (fill seed 2; rho_b 508
    kg/m3; one realisation, 2026-12-18); 6.6 with the drag at 0.05 m/s (quasi-static: speed
    matters by ~5 %); 7.9 in a bin twice as wide (10 cm, 2,600 grains, fill seed 2)."""
    assert ETA_BAND[0] < single_rod_eta < ETA_BAND[1], single_rod_eta


@pytest.mark.xfail(strict=True, reason=(
    "issue 25, reported to the lead: eta = 7.0 exceeds Broms' 1.5 K_p at phi = 35 deg (5.54), "
    "the most this bed of mu = 0.5 spheres without rolling resistance should show; suspected: the "
    "not the drag speed (0.05 m/s: eta 6.6) nor the 5 cm bin's side walls (a 10 cm wide bin, fill "
    "seed 2: eta 7.9); open: the bed's friction angle is not measured in this engine (7-8 means "
    "phi ~ 41-43 deg), the rod (6.5 mm) is no wider than the coarse grains (6-8 mm) at its tip, "
    "or an engine cause"))
def test_single_rod_drag_within_broms_for_the_beds_friction_angle(single_rod_eta):
    """Broms with this bed's friction angle (20-35 deg): eta in 3.06-5.54."""
    assert ETA_BROMS_BED[0] < single_rod_eta < ETA_BROMS_BED[1], single_rod_eta


def test_zone_run_agrees_with_the_whole_bed_and_a_tight_one_does_not(bed, three_rod_run, tmp_path):
    """The zone mechanism: fixed shell, left-out particles, counts, merged height map. On this
    5 cm wide test bin the rods' footprint spans the width (the bin walls already bound the soil
    beside the rods), so only the ends of the bin are cut. Measured on this bed (with its saved
    contact state, 2026-12-12): a 15 mm zone gives x1.25 the whole bed's mean holding force (peak
    x2.0: the peaks of this 1,300-grain bed are noisy); a 20 mm shell that leaves nothing out
    x1.14 (peak x1.17). Control: a 5 mm zone (about one grain) squeezes the soil against the
    rigid shell, x2.9 (peak x21). How far
    the zone must reach in a wide bed is the subject of studies/anchor_zone (much further).

    The ratio is one realisation's: over 12 beds (fill seeds 2-9 on this engine, 2-5 on the one
    before the cell-axis order; 2026-12-13) the 15 mm zone gave x1.23 +- 0.14 (x0.99 to x1.47) of
    the whole bed's mean holding force, so the band is +-50 %; the 5 mm zone (6 beds) gave
    x1.50 to x5.2 (mean) and x9 to x33 (peak)."""
    _, full, _ = three_rod_run
    runs = {}
    for margin in (0.015, 0.005):
        out = tmp_path / f"zone{margin}"
        runs[margin] = run_anchor(str(out), bed, card=_card(), tool="three_rod",
                                  cfg=AnchorConfig(**CFG, zone_margin_m=margin), threads=1,
                                  progress=False, plots=False)
    s = runs[0.015]
    z = s["zone"]
    assert z["active"] + z["fixed_shell"] + z["excluded"] == s["bed_particles"] == full["particles"]
    assert z["fixed_shell"] > 0 and z["excluded"] > 0
    assert s["particles"] == z["active"] + z["fixed_shell"]
    assert s["mean_holding_N"] == pytest.approx(full["mean_holding_N"], rel=0.5)
    tight = runs[0.005]
    assert tight["mean_holding_N"] > 1.4 * full["mean_holding_N"]
    assert tight["peak_holding_N"] > 2.5 * full["peak_holding_N"]
    m = np.load(tmp_path / "zone0.015" / "surface.npz")
    assert np.all(np.isfinite(m["after_m"]) == np.isfinite(m["before_m"]))  # left-out columns kept


@pytest.mark.parametrize("sleep", [None, 0.01])
def test_interrupted_anchor_run_resumes_bitwise(bed, tmp_path, monkeypatch, sleep):
    """Also with a sleeping far field (its decisions follow the state, saved in the checkpoint);
    the resumed part runs on 2 threads, the reference on 1."""
    cfg = dict(CFG, drag_m=0.01, hold_s=0.0, checkpoint_every_s=0.02, sleep_margin_m=sleep)
    ref = tmp_path / "ref"
    run_anchor(str(ref), bed, card=_card(), cfg=AnchorConfig(**cfg), threads=1, progress=False,
               plots=False)
    out = tmp_path / "cut"
    calls = {"n": 0}
    original = Simulation.run

    def interrupted(self, *a, **k):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return original(self, *a, **k)

    monkeypatch.setattr(Simulation, "run", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_anchor(str(out), bed, card=_card(), cfg=AnchorConfig(**cfg), threads=1,
                   progress=False, plots=False)
    monkeypatch.setattr(Simulation, "run", original)
    assert (out / "anchor.ckpt").exists() and not (out / "forces.csv").exists()
    with pytest.raises(ValueError, match="checkpoint"):
        run_anchor(str(out), bed, card=_card(), cfg=AnchorConfig(**{**cfg, "drag_m": 0.02}),
                   threads=1, progress=False, plots=False)
    s = run_anchor(str(out), bed, card=_card(), cfg=AnchorConfig(**cfg), threads=2,
                   progress=False, plots=False)
    assert s["resumed_from_step"] > 0 and not (out / "anchor.ckpt").exists()
    a = pd.read_csv(ref / "forces.csv")
    b = pd.read_csv(out / "forces.csv")
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    if sleep is not None:
        assert 0 < a["particles_awake"].min() < a["particles_awake"].max() <= s["particles"]


def test_sleeping_far_field_keeps_the_drag_force_of_the_whole_bed(bed, three_rod_run, tmp_path):
    """On this 12 x 5 cm test bin a 10 mm sleep margin with a 1e-3 m/s "at rest" speed leaves
    about a fifth of the grains asleep on average (measured 0.78 awake, 2026-12-18; with the
    default 1e-4 m/s this small bonded bed stays 97 % awake) and the mean holding force within
    the band of the 15 mm active zone above (+-50 %; measured x1.03): the sleeping grains push
    back on the awake soil. How large the margin must be in a wide bed and at which speed:
    studies/sleeping_far_field."""
    _, full, _ = three_rod_run
    s = run_anchor(str(tmp_path / "sleep"), bed, card=_card(), tool="three_rod",
                   cfg=AnchorConfig(**CFG, sleep_margin_m=0.01, sleep_speed_m_s=1e-3), threads=1,
                   progress=False, plots=False)
    assert s["sleep"]["awake_share_mean"] < 0.9 and s["particles_lost"] == 0
    assert s["mean_holding_N"] == pytest.approx(full["mean_holding_N"], rel=0.5)


def test_a_smaller_skin_lists_fewer_pairs_and_keeps_the_forces(bed):
    """The Verlet skin (``skin_factor``) is a list parameter, not physics: on the test bed with the
    tool's bonds and a window of the insertion, 0.2 x the largest radius lists fewer pairs than the
    default 0.4, rebuilds more often, and every touching pair stays listed, so the particles
    follow the default run to rounding (positions within 1e-9 m after 400 steps; a missed
    contact would leave a grain 0.1-1 mm off)."""
    from dem.io.tool_spec import load_tool_spec
    from dem.trials.anchor import _new_anchor_sim, plan_motion
    from dem.trials.bed import load_bed
    card = _card()
    runs = {}
    for factor in (None, 0.2):
        cfg = AnchorConfig(**CFG, skin_factor=factor)
        b = load_bed(bed, card)
        _, _, motion, bounds = plan_motion(b, cfg)
        sim = _new_anchor_sim(b, card, load_tool_spec("three_rod"), cfg, motion, bounds[3], 1)
        r0 = sim.rebuilds
        listed = sim.pair_j.size
        sim.run(steps=400)
        d = sim.pos[sim.pair_i] - sim.pos[sim.pair_j]
        touching = np.einsum("ij,ij->i", d, d) < (sim.rad[sim.pair_i] + sim.rad[sim.pair_j]) ** 2
        gap = np.linalg.norm(sim.pos[:, None, :] - sim.pos[None, :, :], axis=2) \
            - sim.rad[:, None] - sim.rad[None, :]
        all_touching = int(np.sum(np.triu(gap < 0.0, 1)))
        order = np.argsort(sim.ids)
        runs[factor] = (sim.skin, listed, sim.rebuilds - r0, sim.pos[order], int(touching.sum()),
                        all_touching, float(sim.rad.max()))
    skin0, listed0, reb0, pos0, t0, all0, rmax = runs[None]
    skin1, listed1, reb1, pos1, t1, all1, _ = runs[0.2]
    assert skin0 == pytest.approx(0.4 * rmax) and skin1 == pytest.approx(0.2 * rmax)
    assert listed1 < 0.85 * listed0
    assert reb1 >= reb0
    assert t0 == all0 and t1 == all1       # every touching pair is in the list
    assert np.max(np.abs(pos1 - pos0)) < 1e-9


def test_skin_factor_is_part_of_the_run_identity_only_when_set(bed):
    from dem.io.tool_spec import load_tool_spec
    from dem.trials.anchor import _run_identity
    from dem.trials.bed import load_bed
    b, spec = load_bed(bed, _card()), load_tool_spec("three_rod")
    plain = _run_identity(b, _card(), spec, AnchorConfig(**CFG))
    assert "skin_factor" not in plain["config"]   # checkpoints from before the option resume
    assert _run_identity(b, _card(), spec, AnchorConfig(**CFG, skin_factor=0.2)) != plain


@pytest.mark.parametrize("patch, field", [
    ({"primitives": [{"type": "cylinder", "base_m": [0, 0, 0], "axis": [0, 0, 1], "length_m": 0.08,
                      "diameter_m": -1}]}, "primitives[0].diameter_m"),
    ({"primitives": [{"type": "cone"}]}, "primitives[0].type"),
    ({"arrangement": {"kind": "row", "count": 0, "spacing_m": 0.025, "direction": [0, 1, 0]}},
     "arrangement.count"),
    ({"arrangement": {"kind": "row", "count": 3, "spacing_m": 0.025}}, "arrangement.direction"),
    ({"reference_point_m": [0, 0]}, "reference_point_m"),
    ({"colour": "red"}, "colour"),
    ({"primitives": [{"type": "box", "centre_m": [0, 0, 0], "half_extents_m": [0.01, 0, 0.01]}]},
     "primitives[0].half_extents_m"),
    ({"primitives": [{"type": "stl", "path": "missing.stl"}]}, "primitives[0].path"),
])
def test_tool_spec_errors_name_the_field(patch, field):
    d = json.load(open(os.path.join(os.path.dirname(__file__), "..", "dem", "tools", "three_rod.json")))
    d.update(patch)
    with pytest.raises(ValueError, match=f"tool spec field {field.replace('[', '.').replace(']', '.')}"):
        spec_from_dict(d)


def test_builtin_tool_specs():
    t = load_tool_spec("three_rod")
    assert len(t.parts) == 3 and abs(t.lowest_z) < 1e-12
    ys = sorted(rows[0, 1] for _, rows, _ in t.parts)
    np.testing.assert_allclose(ys, [-0.025, 0.0, 0.025])
    assert len(load_tool_spec("single_rod").parts) == 1
    assert load_tool_spec("plate").parts[0][0] == geo.BOX
    d = json.load(open(os.path.join(os.path.dirname(__file__), "..", "dem", "tools", "single_rod.json")))
    d["primitives"][0]["caps"] = "round"
    assert abs(spec_from_dict(d).lowest_z) < 1e-12  # round caps keep the tip at the origin


@pytest.mark.parametrize("args, word", [
    (["fill", "--scale", "huge", "--out", "x.npz"], "scale"),
    (["fill", "--out", "x.txt"], "--out"),
    (["anchor", "--orientation", "95", "--out", "o"], "orientation"),
    (["anchor", "--tool", "no_such_tool", "--out", "o"], "tool spec"),
    (["anchor", "--bed", "missing.npz", "--out", "o"], "bed file"),
    (["anchor", "--drag-speed", "-1", "--out", "o"], "drag_speed"),
    (["anchor", "--zone-margin", "-0.01", "--out", "o"], "zone_margin"),
    (["anchor", "--sleep-margin", "-0.01", "--out", "o"], "margin_m"),
    (["anchor", "--sleep-margin", "0.01", "--sleep-speed", "0", "--out", "o"], "speed_m_s"),
    (["anchor", "--checkpoint-every", "-1", "--out", "o"], "checkpoint_every"),
    (["anchor", "--skin-factor", "0.01", "--out", "o"], "skin_factor"),
    (["anchor", "--orientation", "abc", "--out", "o"], "orientation"),
])
def test_cli_bad_input_exit_2(args, word, tmp_path):
    p = subprocess.run([sys.executable, "-m", "dem.cli", *args], capture_output=True, text=True,
                       cwd=tmp_path, timeout=60)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and word in lines[0], p.stderr


@pytest.mark.parametrize("deg", [10.0, -10.0])
def test_orientation_tilts_the_rods_about_y_with_positive_tops_forward(deg):
    """+10 deg tilts the rods' tops towards +x (the drag direction), so the tips trail; the
    tilt holds through every phase and the tip (the reference point) follows the same path."""
    from dem.trials.anchor import anchor_motion

    cfg = AnchorConfig(orientation_deg=deg)
    motion, bounds = anchor_motion(cfg, surface_z=0.1, start_x=-0.1)
    level, _ = anchor_motion(AnchorConfig(), surface_z=0.1, start_x=-0.1)
    for t in (0.0, 0.5 * bounds[0], 0.5 * (bounds[0] + bounds[1]), bounds[2]):
        R, x = motion.pose(t)
        axis = R @ np.array([0.0, 0.0, 1.0])
        a = math.radians(deg)
        assert np.allclose(axis, [math.sin(a), 0.0, math.cos(a)], atol=1e-12)
        assert np.allclose(x, level.pose(t)[1], atol=1e-15)

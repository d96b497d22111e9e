"""Layered bin fill: surface height, containment, resume, bed files (small test scale).

The test card keeps the seed card's contact law but uses larger radii (fine 2-3 mm, coarse 3-4
mm) so the time step is ~2.8x the seed card's and a 12 x 5 cm bin needs only 1,300 particles,
and no rolling resistance, so the packing fraction PHI_BULK below (poured frictional spheres) applies
(rolling resistance 0.3, the default card's, packs looser: about 0.44 in this bin).
"""
from __future__ import annotations

import copy
import os

import numpy as np
import pytest

from dem.trials.bed import load_bed, surface_height
from dem.trials.fill import FillSpec, run_fill, spec_for_scale
from dem.io.card import card_from_dict, load_card

#: solid fraction of poured spheres away from walls: random loose (0.555, Onoda & Liniger 1990)
#: to random close (0.64, Scott & Kilgour 1969)
PHI_BULK = (0.555, 0.64)


def wall_factor(length, width, height, d_side, d_floor, d_top):
    """Fraction of the bulk packing left in a small bin whose surface is the mean of the column
    tops: along each wall, the floor and the surface a layer d/2 thick is about half empty (the
    first layer of spheres against a flat boundary; the wall effect on the mean voidage of
    beds with few diameters across, e.g. de Klerk 2003, AIChE J. 49)."""
    side = 1.0 - 0.5 * d_side * (1.0 / length + 1.0 / width)
    return side * (1.0 - d_floor / (4.0 * height)) * (1.0 - d_top / (4.0 * height))


def _card():
    d = copy.deepcopy(load_card(None).data)
    d["classes"][0]["radius"] = {"kind": "uniform", "r_min_m": 0.002, "r_max_m": 0.003}
    d["classes"][1]["radius"] = {"kind": "uniform", "r_min_m": 0.003, "r_max_m": 0.004}
    for section in ("contact", "wall"):
        d[section]["rolling_friction"] = 0.0
    return card_from_dict(d)


def _spec(**kw):
    base = dict(length_m=0.12, width_m=0.05, layers=[("coarse", 300), ("fine", 1000)],
                gen_lo_m=0.04, gen_hi_m=0.10, scale="test", max_settle_s=0.5)
    base.update(kw)
    return FillSpec(**base)


@pytest.fixture(scope="module")
def filled(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("fill") / "bed.npz")
    summary = run_fill(out, card=_card(), spec=_spec(), seed=3, threads=1, progress=False)
    return out, summary


def test_surface_height_matches_mass_over_bulk_density(filled):
    """The solid fraction under the surface, mass / (rho_s L W h), lies in the poured-sphere
    band 0.555-0.64 times the bin's wall factor (d 6 mm along the walls, 7 mm coarse on the
    floor, 5 mm fine at the top, h 4 cm: 0.848, so 0.47-0.54; was PHI 0.55 +- 12 % in height,
    i.e. 0.49-0.63). Measured 0.512 / 0.503 (fill seeds 3 / 4, 2026-12-18)."""
    out, summary = filled
    bed = load_bed(out, _card())
    mass = np.sum(1000.0 * 4.0 / 3.0 * np.pi * bed.rad**3)
    h = surface_height(bed.pos, bed.rad, bed.length, bed.width)
    phi = mass / (1000.0 * bed.length * bed.width * h)
    f = wall_factor(bed.length, bed.width, h, 0.006, 0.007, 0.005)
    assert PHI_BULK[0] * f < phi < PHI_BULK[1] * f, (phi, f)
    assert summary["particles"] + summary["removed_above_rim"] == 1300


def test_no_particle_outside_the_bin(filled):
    out, _ = filled
    bed = load_bed(out)
    slack = 0.05 * bed.rad  # overlap with a wall allowed up to 5 % of a radius
    assert np.all(np.abs(bed.pos[:, 0]) + bed.rad - slack <= 0.5 * bed.length)
    assert np.all(np.abs(bed.pos[:, 1]) + bed.rad - slack <= 0.5 * bed.width)
    assert np.all(bed.pos[:, 2] - bed.rad + slack >= 0.0)
    assert np.all(bed.pos[:, 2] <= bed.height)


def test_layers_in_order_and_at_rest(filled):
    out, summary = filled
    bed = load_bed(out)
    coarse = bed.class_index == bed.class_names.index("coarse")
    # the coarse layer was settled first: its mean height is below the fine layer's
    assert bed.pos[coarse, 2].mean() < bed.pos[~coarse, 2].mean()
    # the finished bed is near rest: within 10x the rest threshold (the test fill caps
    # settling at 0.5 s per layer; a few free rollers can keep it above the threshold)
    last = summary["layers"][-1]
    assert last["kinetic_J"] < 10.0 * last["rest_threshold_J"], last


def test_bed_refuses_another_particle_set(filled):
    out, _ = filled
    with pytest.raises(ValueError, match="another particle set"):
        load_bed(out, load_card(None))


def test_rim_cut_and_resume(tmp_path):
    """Over-full bin: particles above the rim are removed and counted; a second call with the
    same arguments resumes (here: finds the bed complete) without recomputing."""
    out = str(tmp_path / "over.npz")
    spec = _spec(length_m=0.04, width_m=0.04, height_m=0.015, layers=[("coarse", 60)],
                     gen_lo_m=0.03, gen_hi_m=0.06)
    s1 = run_fill(out, card=_card(), spec=spec, seed=1, threads=1, progress=False)
    assert s1["removed_above_rim"] > 0
    bed = load_bed(out)
    assert bed.pos.shape[0] == 60 - s1["removed_above_rim"]
    assert np.all(bed.pos[:, 2] <= 0.015)
    assert not os.path.exists(out + ".fill.ckpt")
    msgs = []
    s2 = run_fill(out, card=_card(), spec=spec, seed=1, threads=1, progress=False, log=msgs.append)
    assert s2 == s1 and "already complete" in msgs[0]


def test_resume_from_layer_checkpoint(tmp_path):
    out = str(tmp_path / "two.npz")
    spec = _spec(length_m=0.04, width_m=0.04, layers=[("coarse", 30), ("coarse", 30)],
                     gen_lo_m=0.02, gen_hi_m=0.05, max_settle_s=0.2)
    card = _card()
    full = run_fill(str(tmp_path / "ref.npz"), card=card, spec=spec, seed=5, threads=1, progress=False)
    # simulate an interruption after layer 0: run only the first layer into the checkpoint
    import dem.trials.fill as bf
    orig = bf._fill_layer
    calls = []

    def one_layer(*a, **k):
        if calls:
            raise KeyboardInterrupt
        calls.append(1)
        return orig(*a, **k)

    bf._fill_layer = one_layer
    try:
        with pytest.raises(KeyboardInterrupt):
            run_fill(out, card=card, spec=spec, seed=5, threads=1, progress=False)
    finally:
        bf._fill_layer = orig
    assert os.path.exists(out + ".fill.ckpt") and not os.path.exists(out)
    msgs = []
    resumed = run_fill(out, card=card, spec=spec, seed=5, threads=1, progress=False, log=msgs.append)
    assert "resuming" in msgs[0]
    a, b = load_bed(out), load_bed(str(tmp_path / "ref.npz"))
    np.testing.assert_array_equal(a.pos, b.pos)  # bitwise: same as the uninterrupted fill
    assert resumed["particles"] == full["particles"]


def test_scale_presets():
    assert sum(n for _, n in spec_for_scale("paper").layers) == 100000
    q = spec_for_scale("quick")
    assert sum(n for _, n in q.layers) == 5000 and (q.length_m, q.width_m) == (0.16, 0.08)
    with pytest.raises(ValueError, match="scale"):
        spec_for_scale("huge")
    with pytest.raises(ValueError, match="dt_fraction"):
        _spec(dt_fraction=2.0).validate()


def _without_bonds(card):
    return card.with_values(bond_tensile_N=0.0, bond_shear_N=0.0)


def _save_as_format_1(bed, path):
    """Write ``bed`` as a bed file of the old format dem-bed-1 (positions only)."""
    import json
    np.savez(path, format="dem-bed-1", pos_m=bed.pos, radius_m=bed.rad, class_index=bed.class_index,
             class_names=np.array(bed.class_names), particle_set_key=bed.key,
             bin_m=np.asarray(bed.bin_m), spec_json=bed.spec_json,
             summary_json=json.dumps(bed.summary))


def _max_rel_force_error(a, b):
    fa, fb = a.force, b.force
    oa, ob = np.argsort(a.ids), np.argsort(b.ids)
    return np.max(np.linalg.norm(fa[oa] - fb[ob], axis=1)) / np.max(np.linalg.norm(fa, axis=1))


def test_bed_contact_state_continues_the_settled_state(filled):
    """A bed file keeps the settled contacts' friction springs: a run that starts from a bed
    saved mid-run feels the same forces as the run it was saved from, to round-off. A bed of
    positions only does not (its contacts start without tangential springs).

    Both runs start by evaluating the forces at the saved state (positions, full-step velocities,
    springs); the run they came from is made to do the same (its own last forces used the
    half-step velocities of velocity Verlet, a 1 % difference in these small net forces)."""
    import dataclasses

    from dem.trials.bed import Bed, build_bed_simulation, contact_state_of

    out, _ = filled
    bed = load_bed(out)
    assert bed.contacts is not None and bed.contacts.pair_ab.shape[0] > 0.5 * bed.rad.size
    card = _without_bonds(_card())
    first, ids, _ = build_bed_simulation(bed, card, threads=1)
    assert first.bed_histories == bed.contacts.pair_ab.shape[0]  # every saved contact restored
    first.run(steps=200)
    class_of_material = {ids[name]: i for i, name in enumerate(bed.class_names)}
    class_index = np.array([class_of_material[int(m)] for m in first.mat])
    mid = Bed(first.pos.copy(), first.rad.copy(), class_index, bed.class_names, bed.key, bed.bin_m,
              bed.spec_json, bed.summary, contact_state_of(first))
    second, _, _ = build_bed_simulation(mid, card, threads=1)
    # ids: the second sim numbers the particles of ``mid`` by class; map them back to first's ids
    order = np.concatenate([np.flatnonzero(class_index == c) for c in range(len(bed.class_names))])
    second.ids = first.ids[order][second.ids]
    positions_only, _, _ = build_bed_simulation(dataclasses.replace(mid, contacts=None), card, threads=1)
    positions_only.ids = first.ids[order][positions_only.ids]
    first.invalidate_forces()
    for s in (first, second, positions_only):
        s.run(steps=1)
    assert _max_rel_force_error(first, second) < 1e-9
    assert _max_rel_force_error(first, positions_only) > 1e-2


def test_positions_only_bed_of_format_1_still_loads(filled, tmp_path):
    """Beds written before the contact state (format dem-bed-1) load, with ``contacts = None``,
    and a run from them restores nothing."""
    from dem.trials.bed import build_bed_simulation

    bed = load_bed(filled[0])
    old = tmp_path / "old.npz"
    _save_as_format_1(bed, old)
    b1 = load_bed(str(old), _card())
    assert b1.contacts is None and np.array_equal(b1.pos, bed.pos)
    assert b1.digest() != bed.digest()  # a run's identity sees the missing contact state
    sim, _, _ = build_bed_simulation(b1, _without_bonds(_card()), threads=1)
    assert sim.bed_histories == 0 and not np.any(sim.pair_hist)


def test_fill_over_an_old_positions_only_bed_fills_again(tmp_path):
    """``dem fill`` over a bed of the old format (same spec and seed) does not call it complete:
    it fills again and saves the contact state (the positions come out the same)."""
    out = str(tmp_path / "small.npz")
    spec = _spec(length_m=0.04, width_m=0.04, layers=[("coarse", 30)], gen_lo_m=0.02,
                 gen_hi_m=0.05, max_settle_s=0.1)
    run_fill(out, card=_card(), spec=spec, seed=4, threads=1, progress=False)
    new = load_bed(out)
    _save_as_format_1(new, out)
    msgs = []
    run_fill(out, card=_card(), spec=spec, seed=4, threads=1, progress=False, log=msgs.append)
    again = load_bed(out)
    assert "positions only" in msgs[0] and again.contacts is not None
    assert np.array_equal(again.pos, new.pos)

"""The gap diagnosis' arithmetic on histories and fingerprints with known answers (no DEM)."""
import math

import numpy as np
import pandas as pd
import pytest

from calib.gap import model
from calib.gap.effects import LIBRARY, select
from calib.gap.effects.base import Effect, RunSetup
from calib.gap.features import force_features, surface_features
from dem.io.test_spec import load_test_spec
from dem.trials.replay import anchor_config_for


def _history(peak=10.0, hold0=2.0, slope=25.0, perp_drag=0.5, pull=0.3):
    """A piecewise-linear history of the micro test's motion with known features."""
    cfg = anchor_config_for(load_test_spec("micro"))
    t1 = (cfg.clearance_m + cfg.depth_m) / cfg.insert_speed_m_s
    t2 = t1 + cfg.drag_m / cfg.drag_speed_m_s
    t3 = t2 + (cfg.clearance_m + cfg.depth_m) / cfg.retract_speed_m_s
    t = np.arange(1, int(round((t3 + 0.02) * 1000)) + 1) / 1000.0
    x = np.interp(t, [0, t1, t2, t3], [cfg.start_x_m, cfg.start_x_m, cfg.start_x_m + cfg.drag_m,
                                       cfg.start_x_m + cfg.drag_m])
    stroke = cfg.clearance_m + cfg.depth_m
    z = np.interp(t, [0, t1, t2, t3], [0.06, 0.06 - stroke, 0.06 - stroke, 0.06])
    perp = np.where(t <= t1, peak * t / t1, np.where(t <= t2, perp_drag, np.where(t <= t3, -pull, 0.0)))
    hold = np.where((t > t1) & (t <= t2), hold0 + slope * (x - cfg.start_x_m), 0.0)
    return pd.DataFrame({"t_s": t, "x_m": x, "z_m": z, "holding_N": hold, "perpendicular_N": perp}), \
        (t1, t2, t3, t3 + 0.02), cfg


def test_force_features_of_a_known_history():
    frame, bounds, cfg = _history()
    f = force_features(frame, bounds)
    stroke = cfg.clearance_m + cfg.depth_m
    # the 10 ms running mean blunts the corner: the peak is the ramp's mean over the last 10 ms
    assert f["peak_insertion_N"] == pytest.approx(10.0 * (1 - 0.005 / bounds[0]), rel=0.005)
    assert f["insertion_work_J"] == pytest.approx(0.5 * 10.0 * stroke, rel=0.03)  # triangle
    assert f["holding_buildup_N_per_m"] == pytest.approx(25.0, rel=0.02)
    assert f["mean_holding_N"] == pytest.approx(2.0 + 25.0 * cfg.drag_m / 2, rel=0.02)
    assert f["mean_perpendicular_drag_N"] == pytest.approx(0.5, rel=0.05)
    assert f["peak_disengagement_N"] == pytest.approx(0.3, rel=0.05)
    assert f["full_depth_insertion_N"] == pytest.approx(0.95 * 10.0, rel=0.01)


def test_surface_features_of_a_known_trench_and_mound():
    test = load_test_spec("micro")
    x = np.linspace(-0.06, 0.06, 61)
    y = np.linspace(-0.04, 0.04, 21)
    hm = np.full((x.size, y.size), 0.04)
    m = test.motion
    corridor = np.abs(y) < 0.035          # the three rods span |y| < 28 mm; the corridor adds 5 mm
    in_drag = (x > m["start_x_m"]) & (x < m["start_x_m"] + m["drag_m"])
    hm[np.ix_(in_drag, corridor)] = 0.04 - 0.012
    ahead = (x > m["start_x_m"] + m["drag_m"]) & (x < m["start_x_m"] + m["drag_m"] + 0.01)
    hm[np.ix_(ahead, corridor)] = 0.04 + 0.008
    s = surface_features(hm, x, y, test)
    assert s["trench_depth_m"] == pytest.approx(0.012, abs=1e-6)
    assert s["mound_height_m"] == pytest.approx(0.008, abs=1e-6)


def _fake_effect(name, scale="linear", baseline=0.0):
    return Effect(name, "-", name, baseline, lambda s, m: s, lambda c: (0.5, 1.0), lambda c: (0, 1),
                  scale=scale)


FEATS = ["a", "b", "c", "d"]


def _response(effect, per_unit):
    pts = [(0.0, {f: 10.0 for f in FEATS})]
    for m in (0.5, 1.0):
        pts.append((m, {f: 10.0 + m * per_unit[f] for f in FEATS}))
    return model.Response(effect, pts)


def test_ranking_recovers_effect_and_magnitude_and_flags_twins():
    ea, eb, ec = _fake_effect("A"), _fake_effect("B"), _fake_effect("C")
    ra = _response(ea, {"a": 4, "b": 0, "c": -2, "d": 1})
    rb = _response(eb, {"a": 0, "b": 3, "c": 2, "d": 0})
    rc = _response(ec, {"a": 4.1, "b": 0.05, "c": -2, "d": 1})       # a near twin of A
    base = {f: 10.0 for f in FEATS}
    sigma = {f: 0.1 for f in FEATS}
    measured = {f: base[f] + 0.7 * d for f, d in {"a": 4, "b": 0, "c": -2, "d": 1}.items()}
    out = model.rank([rb, ra], measured, base, sigma, FEATS)
    assert out["fits"][0]["name"] == "A"
    assert out["fits"][0]["magnitude"] == pytest.approx(0.7, abs=0.01)
    assert out["fits"][0]["score"] > 0.99 and out["fits"][1]["score"] < 0.5
    assert out["tied_with_first"] == []
    assert set(out["fits"][0]["explains"]) == {"a", "c", "d"}
    twins = model.rank([ra, rb, rc], measured, base, sigma, FEATS)
    assert {twins["fits"][0]["name"], twins["tied_with_first"][0]} == {"A", "C"}


def test_detectability_finds_where_an_effect_leaves_the_noise():
    # one feature, sigma 1, delta = 10 m: chi2 = 100 m^2 reaches the p = 1e-3 chi2 of one degree
    # of freedom (10.83) at m = 0.329; the 40-step scan from the baseline first passes it at 0.35
    e = _fake_effect("A")
    r = model.Response(e, [(0.0, {"a": 0.0}), (0.5, {"a": 5.0}), (1.0, {"a": 10.0})])
    d = model.detectability(r, {"a": 1.0}, ["a"])
    assert d["threshold_chi2"] == pytest.approx(10.828, abs=1e-3)
    assert d["detectable"] and len(d["sides"]) == 1
    assert d["sides"][0]["chi2_at_end"] == pytest.approx(100.0)
    assert d["sides"][0]["detectable_from"] == pytest.approx(0.35)
    weak = model.detectability(r, {"a": 4.0}, ["a"])        # chi2 at the end 6.25: never seen
    assert not weak["detectable"] and weak["sides"][0]["detectable_from"] is None
    # two sides of a log effect: only the strong side is detectable
    s = Effect("S", "x", "s", 1.0, lambda s, m: s, lambda c: (0.5, 2.0), lambda c: (0.5, 2.0), scale="log")
    rs = model.Response(s, [(1.0, {"a": 0.0}), (0.5, {"a": -1.0}), (2.0, {"a": 20.0})])
    sides = model.detectability(rs, {"a": 1.0}, ["a"])["sides"]
    assert [x["end"] for x in sides] == [0.5, 2.0]
    assert sides[0]["detectable_from"] is None and sides[1]["detectable_from"] is not None
    assert model.toward(rs.effect, 2.0, 0.5) == pytest.approx(math.sqrt(2.0))
    # a fingerprint's own seed noise (variance 4 of its mean change at m = 1) is taken off the
    # chi2: 100 - 4 at the design point, 25 - 0.5^2 x 4 half-way
    noisy = model.Response(e, [(0.0, {"a": 0.0}), (1.0, {"a": 10.0})], noise={1.0: {"a": 4.0}})
    assert model.fingerprint_chi2(noisy, 1.0, {"a": 1.0}, ["a"]) == pytest.approx((96.0, 4.0))
    assert model.fingerprint_chi2(noisy, 0.5, {"a": 1.0}, ["a"]) == pytest.approx((24.0, 1.0))
    assert model.fingerprint_chi2(r, 0.5, {"a": 1.0}, ["a"]) == pytest.approx((25.0, 0.0))   # unknown noise


def test_selfcheck_draws_only_what_is_allowed_and_repeats_itself():
    from calib.gap.selfcheck import draw_case
    ea, eb = _fake_effect("A"), _fake_effect("B", scale="log", baseline=1.0)
    eb = Effect("B", "x", "b", 1.0, lambda s, m: s, lambda c: (0.4, 2.5), lambda c: (0.3, 3), scale="log")
    free = [draw_case([ea, eb], {}, np.random.default_rng(3)) for _ in range(1)]
    again = [draw_case([ea, eb], {}, np.random.default_rng(3)) for _ in range(1)]
    assert [(e.name, m) for e, m in free] == [(e.name, m) for e, m in again]
    rng = np.random.default_rng(0)
    only = [draw_case([ea, eb], {}, rng, {"B": [2.5]}) for _ in range(40)]
    assert {e.name for e, _ in only} == {"B"}
    assert all(math.sqrt(2.5) - 1e-9 <= m <= 2.5 for _, m in only)      # 50-100 % of the way in log m
    with pytest.raises(ValueError, match="no effect"):
        draw_case([ea, eb], {}, rng, {})


def test_excess_closed_discounts_the_noise_floor():
    from calib.gap.diagnose import excess_closed, shrink_rows
    feats = ["a", "b"]
    measured, sigma = {"a": 3.0, "b": -3.0}, {"a": 1.0, "b": 1.0}
    # after: a residual of exactly one sigma per feature, what noise alone leaves: all of the
    # excess is closed although the plain share is 1 - 1/3
    rows, plain = shrink_rows(measured, sigma, {"a": 0.0, "b": 0.0}, {"a": 2.0, "b": -2.0}, feats)
    assert plain == pytest.approx(2 / 3) and excess_closed(rows) == pytest.approx(1.0)
    rows, _ = shrink_rows(measured, sigma, {"a": 0.0, "b": 0.0}, {"a": 0.0, "b": 0.0}, feats)
    assert excess_closed(rows) == pytest.approx(0.0)              # nothing changed
    rows, _ = shrink_rows({"a": 0.5, "b": 0.5}, sigma, {"a": 0.0, "b": 0.0}, {"a": 0.5, "b": 0.5}, feats)
    assert excess_closed(rows) is None                            # the gap was within the noise


def test_log_effect_interpolates_in_log_magnitude():
    e = Effect("S", "x", "s", 1.0, lambda s, m: s, lambda c: (0.5, 2.0), lambda c: (0.5, 2.0), scale="log")
    r = model.Response(e, [(1.0, {"a": 0.0}), (0.5, {"a": -1.0}), (2.0, {"a": 1.0})])
    assert r.delta(math.sqrt(2.0), "a") == pytest.approx(0.5)
    assert r.delta(1.0 / math.sqrt(2.0), "a") == pytest.approx(-0.5)


def test_library_names_and_effects_change_what_they_say():
    assert {"rolling_resistance", "reforming_cohesion", "packing_density", "particle_size", "stiffness",
            "tool_friction", "tip_shape", "local_damping"} <= set(LIBRARY)
    from dem.io.card import load_card
    card = load_card(None).data
    test = load_test_spec("micro").data
    base = RunSetup(card=card, test=test)
    assert LIBRARY["tool_friction"].apply(base, 0.2).card["tool"]["friction"] == pytest.approx(card["tool"]["friction"] + 0.2)
    assert LIBRARY["stiffness"].apply(base, 2.0).card["contact"]["kn_N_per_m"] == 2 * card["contact"]["kn_N_per_m"]
    assert LIBRARY["tip_shape"].apply(base, 1.0).test["tool"]["primitives"][0]["caps"] == "round"
    assert LIBRARY["local_damping"].apply(base, 0.5).anchor == {"local_damping": 0.5}
    pk = LIBRARY["packing_density"].apply(base, 0.5)
    assert pk.fill_contact["friction"] == pytest.approx(0.5 * card["contact"]["friction"])
    assert pk.bed_key() != base.bed_key() and pk.key() != base.key()
    big = LIBRARY["particle_size"].apply(base, 1.25)
    assert big.card["classes"][0]["radius"]["r_max_m"] == pytest.approx(1.25 * card["classes"][0]["radius"]["r_max_m"])
    # effects that do not touch the bed share its key (one fill serves them all)
    for name in ("tool_friction", "tip_shape", "local_damping"):
        assert LIBRARY[name].apply(base, LIBRARY[name].design(card)[-1]).bed_key() == base.bed_key()
    with pytest.raises(ValueError, match="unknown effect 'grain_shape'"):
        select("tool_friction,grain_shape")


def test_hopper_check_says_when_an_effect_breaks_the_calibration(monkeypatch):
    """With the closed-form hopper stand-in (CALIB_SIMULATOR=analytic: the angle rises 20 deg per
    unit of rolling friction) a small rolling resistance keeps a 32 +- 2 deg target, a large one
    breaks it; an effect that leaves the hopper alone and a card without targets are not checked."""
    import copy
    from calib.gap.command import _hopper_statement
    from calib.gap.diagnose import hopper_check
    from dem.io.card import card_from_dict, load_card
    monkeypatch.setenv("CALIB_SIMULATOR", "analytic")
    plain = load_card(None)
    d = copy.deepcopy(plain.data)
    d["provenance"]["calibration"] = {"targets": {"repose_deg": 32.0, "repose_tol_deg": 2.0, "opening_m": 0.032},
                                      "scale": "quick"}
    card = card_from_dict(d)
    rolling = LIBRARY["rolling_resistance"]
    ok = hopper_check(card, rolling, 0.05)
    bad = hopper_check(card, rolling, 0.5)
    assert ok["checked"] and ok["meets_targets"] is True
    assert bad["checked"] and bad["meets_targets"] is False
    first = {"name": "rolling_resistance", "magnitude": 0.5, "magnitude_unit": "-"}
    assert "BREAKS the hopper match" in _hopper_statement(first, bad)
    assert hopper_check(card, LIBRARY["tool_friction"], 0.3)["checked"] is False
    assert "no hopper targets" in hopper_check(plain, rolling, 0.05)["reason"]


def test_measured_surface_maps_are_read_as_npy_and_csv(tmp_path):
    from calib.gap.measured import GapInputError, read_surface
    test = load_test_spec("micro")
    hm = np.full((24, 16), 0.05)
    np.save(tmp_path / "s.npy", hm)
    got, x, y = read_surface(str(tmp_path / "s.npy"), test)
    assert got.shape == (24, 16) and x[0] == pytest.approx(-0.06 + 0.0025) and y[-1] == pytest.approx(0.04 - 0.0025)
    pts = pd.DataFrame({"x_m": [-0.05, 0.0, 0.05], "y_m": [0.0, 0.01, -0.01], "z_m": [0.05, 0.04, 0.06]})
    pts.to_csv(tmp_path / "s.csv", index=False)
    grid, _, _ = read_surface(str(tmp_path / "s.csv"), test)
    assert np.nanmax(grid) == pytest.approx(0.06) and np.isfinite(grid).sum() == 3
    np.save(tmp_path / "bad.npy", np.zeros(5))
    with pytest.raises(GapInputError, match="must be a 2-D height map"):
        read_surface(str(tmp_path / "bad.npy"), test)

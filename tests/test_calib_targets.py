"""Targets, search space and scoring (unit tests, no DEM)."""
import json
import math
import os

import pytest

from calib.errors import MeasurementError
from calib.fit.objective import score
from calib.fit.space import build_space
from calib.fit.targets import TargetError, TargetSet, build_targets, parse_target


def test_parse_target():
    assert parse_target("repose_deg=38.5+-1.0") == {"repose_deg": 38.5, "repose_tol_deg": 1.0}
    assert parse_target("repose_deg = 38.5") == {"repose_deg": 38.5}
    assert parse_target("no_flow_opening_m=0.013") == {"no_flow_opening_m": 0.013}
    for bad in ("repose=3", "repose_deg:3", "repose_deg=abc", "opening_m=0.03+-0.1"):
        with pytest.raises(TargetError):
            parse_target(bad)


def test_targets_without_video_and_json(tmp_path):
    ts, res = build_targets(None, 0.032, 0.013, ["repose_deg=38.5+-1.0"])
    assert res is None and ts.repose_deg == 38.5 and ts.repose_tol_deg == 1.0
    f = tmp_path / "t.json"
    f.write_text(json.dumps({"repose_deg": 30.0, "discharge_s": 2.0}))
    ts, _ = build_targets(None, 0.032, None, [], str(f))
    assert ts.repose_deg == 30.0 and ts.discharge_tol_s == pytest.approx(0.5)
    assert TargetSet.from_dict(ts.to_dict()).fingerprint() == ts.fingerprint()


@pytest.mark.parametrize("kw,msg", [
    (dict(target_args=["repose_deg=38", "repose_deg=39"]), "contradictory"),
    (dict(target_args=["repose_deg=38"], no_flow_opening_m=0.04), "contradictory"),
    (dict(target_args=["repose_deg=95"]), "angle"),
    (dict(target_args=[]), "no repose-angle target"),
    (dict(target_args=["repose_deg=30+-0"]), "tolerance"),
])
def test_bad_targets(kw, msg):
    args = dict(video=None, opening_m=0.032, no_flow_opening_m=None)
    args.update(kw)
    with pytest.raises(TargetError, match=msg):
        build_targets(**args)


def test_space_overrides():
    names = [p.name for p in build_space()]
    assert names == ["bond_tensile_N", "bond_shear_N", "friction", "kn_N_per_m", "ks_N_per_m"]
    sp = {p.name: p for p in build_space(["friction=0.2:0.9", "ks_N_per_m=fixed"], rolling=True)}
    assert "ks_N_per_m" not in sp and sp["friction"].lo == 0.2 and "rolling_friction" in sp
    assert sp["bond_tensile_N"].log
    for bad in ("friction=0.9:0.2", "bogus=1:2", "kn_N_per_m=0:10:log"):
        with pytest.raises(TargetError):
            build_space([bad])


def test_score_constraints_and_tolerance():
    ts = TargetSet(repose_deg=30.0, repose_tol_deg=1.0, no_flow_opening_m=0.013).validate()
    ok = score({"flowed": True, "discharged_fraction": 1.0, "vision_deg": 30.5, "geometric_deg": 31.0,
                "noflow_flowed": False, "noflow_discharged_fraction": 0.0}, ts)
    assert ok["feasible"] and ok["meets_targets"] and ok["objective"] == pytest.approx(0.25)
    noflow = score({"flowed": False, "discharged_fraction": 0.01, "vision_deg": None, "geometric_deg": None}, ts)
    assert not noflow["feasible"] and noflow["constraints"][0] > 0 and noflow["objective"] >= 1e3
    nf = score({"flowed": True, "discharged_fraction": 1.0, "vision_deg": 30.0, "geometric_deg": 30.0,
                "noflow_flowed": True, "noflow_discharged_fraction": 0.5}, ts)
    assert not nf["feasible"] and not nf["meets_targets"] and nf["constraints"][1] > 0
    fb = score({"flowed": True, "discharged_fraction": 1.0, "vision_deg": None, "geometric_deg": 29.5,
                "noflow_flowed": False, "noflow_discharged_fraction": 0.0}, ts)
    assert fb["angle_source"].startswith("geometric") and fb["meets_targets"]
    assert math.isfinite(fb["objective"])


# ----------------------------------------------------------------------------- weighed charge
def _mirror_card():
    from dem.io.card import load_card
    return load_card(os.path.join(os.path.dirname(__file__), "..", "studies", "hopper_reach",
                                  "card_liggghts_mirror.json"))


def test_beverloo_band_brackets_the_measured_discharges():
    """LIGGGHTS 3.8 (0.290 kg/s) and this engine (0.274-0.363 kg/s, studies/hopper_reach) on the
    issue-20 material through the 3.2 cm outlet lie inside the band the charge check uses."""
    from calib.fit.charge import beverloo_range_kg_s
    low, high = beverloo_range_kg_s(_mirror_card(), 0.032)
    assert low < 0.274 and 0.363 < high < 4 * low


def test_charge_turns_the_duration_into_a_mean_rate_target():
    ts = TargetSet(repose_deg=30.0, discharge_s=0.8, discharge_tol_s=0.2).validate()
    before = TargetSet(repose_deg=30.0, discharge_s=0.8, discharge_tol_s=0.2).validate().fingerprint()
    assert "mean_rate_kg_s" not in ts.core()          # studies made before the field keep their name
    ts.with_charge(0.2, _mirror_card())
    assert ts.mean_rate_kg_s == pytest.approx(0.25) and ts.mean_rate_tol_kg_s == pytest.approx(0.0625)
    assert ts.discharge_s is None and ts.source["charge_mass_kg"] == 0.2 and ts.fingerprint() != before
    assert TargetSet.from_dict(ts.to_dict()).core() == ts.core()


@pytest.mark.parametrize("charge, discharge, words", [
    (5.0, 1.0, "outside"), (1e-4, 1.0, "outside"), (-1.0, 1.0, "must be > 0 kg"), (0.2, None, "needs the discharge")])
def test_charge_that_contradicts_the_film_is_refused(charge, discharge, words):
    ts = TargetSet(repose_deg=30.0, discharge_s=discharge).validate()
    with pytest.raises(MeasurementError) as e:
        ts.with_charge(charge, _mirror_card())
    msg = str(e.value)
    assert "--charge-mass-kg" in msg and words in msg and "\n" not in msg


def test_mean_rate_enters_the_score():
    ts = TargetSet(repose_deg=30.0, mean_rate_kg_s=0.2, mean_rate_tol_kg_s=0.05).validate()
    base = {"flowed": True, "discharged_fraction": 1.0, "vision_deg": 30.0}
    hit = score({**base, "mean_rate_kg_s": 0.21}, ts)
    miss = score({**base, "mean_rate_kg_s": 0.30}, ts)
    assert hit["meets_targets"] and hit["mean_rate_within"]
    assert not miss["meets_targets"] and miss["objective"] == pytest.approx(0.5 * 2.0 ** 2)

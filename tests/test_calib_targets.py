"""Targets, search space and scoring (unit tests, no DEM)."""
import json
import math

import pytest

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

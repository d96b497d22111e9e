"""calib fit --model presets and the reachability check before the study (calib/fit/reach.py).

The analytic stand-in simulator (CALIB_SIMULATOR=analytic, calib/fit/trial.py) replaces the DEM:
its angle is 18 + 14 friction + 2 (log10 bonds + 6) + 20 rolling + 1e-4 cohesion deg, and it
jams from cohesion 6e4 J/m3, so with the seed card --model bonded reaches 26.3-41.7 deg at
its friction corners and --model cohesive jams at its high corner."""
import json

import optuna
import pytest

from _calib_helpers import calib, one_line_error

Q = ["--scale", "quick", "--trials", "2"]


def _fit(tmp_path, target, *extra, db="s.db"):
    return calib(["fit", "--target", target, "--storage", str(tmp_path / db), *Q, *extra], tmp_path,
                 analytic=True)


def test_target_inside_reach_runs_and_rerun_reuses_the_corners(tmp_path):
    r = _fit(tmp_path, "repose_deg=30+-1")
    assert r.returncode == 0, r.stderr
    lines = [l for l in r.stdout.splitlines() if l.startswith("reach")]
    assert lines[0].startswith("reach low corner (friction 0.1): angle=26.3 deg flowed=True")
    assert lines[1].startswith("reach high corner (friction 1.2): angle=41.7 deg flowed=True")
    assert "26.3-41.7 deg from 2 corner trials (2 run, 0 cached" in lines[2] and "within reach" in lines[2]
    cache = json.loads((tmp_path / "s_reach.json").read_text())
    assert len(cache) == 2 and {v["model"] for v in cache.values()} == {"bonded"}
    st = optuna.load_study(study_name=None, storage=f"sqlite:///{tmp_path / 's.db'}")
    assert st.user_attrs["reach"]["angle_max_deg"] == pytest.approx(41.7, abs=0.01)
    assert st.user_attrs["definition"]["model"] == "bonded"
    r = _fit(tmp_path, "repose_deg=30+-1", "--trials", "3")
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("(cached)") == 2 and "(0 run, 2 cached" in r.stdout
    assert len(json.loads((tmp_path / "s_reach.json").read_text())) == 2


def test_target_outside_reach_is_refused_before_any_study(tmp_path):
    r = _fit(tmp_path, "repose_deg=60+-1")
    assert r.returncode == 2
    err = one_line_error(r)
    assert err.startswith("calib fit: error: target repose angle 60.0 +- 1.0 deg is outside what --model bonded "
                          "reaches at --scale quick (26.3-41.7 deg from 2 corner trials"), err
    assert "try --model cohesive or --scale paper" in err and "studies/hopper_reach/" in err
    assert "reach high corner" in r.stdout               # the corners were printed as they ran
    assert not (tmp_path / "s.db").exists()              # nothing half-written: no study database
    assert len(json.loads((tmp_path / "s_reach.json").read_text())) == 2   # only the corner cache
    # below the low corner
    err = one_line_error(_fit(tmp_path, "repose_deg=20+-1"))
    assert "outside what --model bonded" in err and "already steeper" in err and "friction" in err
    assert not (tmp_path / "s.db").exists()
    # --no-reach-check runs the study anyway and runs no corner
    r = _fit(tmp_path, "repose_deg=60+-1", "--no-reach-check", db="n.db")
    assert r.returncode == 0, r.stderr
    assert "reach low corner" not in r.stdout and not (tmp_path / "n_reach.json").exists()


def test_cohesive_model_jams_at_its_high_corner(tmp_path):
    err = one_line_error(_fit(tmp_path, "repose_deg=45+-1", "--model", "cohesive"))
    assert "outside what --model cohesive reaches at --scale quick" in err
    # corners, 3 on the diagonal, then one parameter at a time off it: the stand-in's steepest flowing
    # pile, friction 1 and rolling 0.7 with cohesion under 6e4, is found (36 of its 37 deg)
    assert "from 10 trials" in err and "the high corner (friction 1, rolling 0.7, cohesion 1e+05 J/m3) jams" in err
    assert "6.8-36.0 deg" in err and "steepest flowing pile is at friction 1, rolling 0.7, cohesion 5e+04" in err
    assert "the 3.2 cm opening that must flow" in err and "--scale paper" in err and "--model cohesive" not in \
        err.split("; try")[1]
    # nothing flows: the whole cohesion range arches
    err = one_line_error(_fit(tmp_path, "repose_deg=20+-1", "--model", "cohesive",
                              "--param", "cohesion_energy_density_J_per_m3=7e4:1e5"))
    assert "nothing flows in --model cohesive at --scale quick: even the low corner" in err
    # inside: runs, bonds off, the preset is part of the study definition
    r = _fit(tmp_path, "repose_deg=15+-1", "--model", "cohesive", "--study", "s")
    assert r.returncode == 0, r.stderr
    st = optuna.load_study(study_name="s", storage=f"sqlite:///{tmp_path / 's.db'}")
    d = st.user_attrs["definition"]
    assert d["model"] == "cohesive" and d["card_in"]["contact"]["bond_tensile_N"] == 0.0
    assert {p["name"] for p in d["space"]} == {"friction", "rolling_friction", "cohesion_energy_density_J_per_m3"}
    assert set(st.trials[0].params) == {"friction", "rolling_friction", "cohesion_energy_density_J_per_m3"}
    # resuming it with another preset is refused like any other mismatch
    err = one_line_error(_fit(tmp_path, "repose_deg=15+-1", "--study", "s", "--no-reach-check"))
    assert "exists with other --model" in err


def test_model_presets_round_trip():
    from calib.fit.space import MODELS, build_space, model_fixed, space_from_dict, space_to_dict
    from calib.fit.targets import TargetError

    for name in MODELS:
        sp = build_space(model=name)
        assert space_from_dict(json.loads(json.dumps(space_to_dict(sp)))) == sp
    assert build_space() == build_space(model="bonded")     # the default is today's space
    coh = {p.name: p for p in build_space(model="cohesive")}
    assert coh["cohesion_energy_density_J_per_m3"].lo == 0.0 and coh["cohesion_energy_density_J_per_m3"].hi == 1e5
    assert (coh["friction"].lo, coh["friction"].hi, coh["rolling_friction"].lo, coh["rolling_friction"].hi) == \
        (0.2, 1.0, 0.05, 0.7)
    assert model_fixed("cohesive") == {"bond_tensile_N": 0.0, "bond_shear_N": 0.0}
    assert model_fixed("cohesive", ["bond_tensile_N=1e-5:1e-2:log"]) == {"bond_shear_N": 0.0}
    assert model_fixed("bonded") == {}
    with pytest.raises(TargetError, match="--model must be one of"):
        build_space(model="hertzian")
    with pytest.raises(TargetError, match="already searches rolling"):
        build_space(rolling=True, model="cohesive")


def test_partial_discharge_does_not_count_as_flowing(tmp_path, monkeypatch):
    """A discharge that arches after 22 % leaves a steep small pile (the DEM did: 29 deg at
    friction 0.65, quick scale): the reach counts only points that empty the hopper."""
    import calib.fit.trial as trial
    from calib.errors import MeasurementError
    from calib.fit.reach import check_reach
    from calib.fit.space import build_space
    from calib.fit.targets import TargetSet
    from dem.io.card import load_card

    def fake(card, targets, cfg, frame_path=None):
        f = card.data["contact"]["friction"]
        out = 1.0 if f < 0.6 else (0.22 if f < 0.9 else 0.04)
        return {"flowed": out > 0.1, "discharged_fraction": out, "vision_deg": 5 + 40 * (f - 0.1) if out > 0.1 else None,
                "geometric_deg": None, "mass_flow_rate_kg_s": 0.1 if out > 0.1 else 0.0}

    monkeypatch.setattr(trial, "simulate", fake)
    card, space = load_card(None), build_space(model="bonded")
    sim = trial.SimConfig(scale="quick")
    logs = []
    with pytest.raises(MeasurementError) as e:
        check_reach(card, space, TargetSet(repose_deg=27.0, repose_tol_deg=2.0), sim, "bonded",
                    str(tmp_path / "c.json"), log=logs.append)
    msg = str(e.value)
    assert "outside what --model bonded reaches at --scale quick (5.0-" in msg and "from 5 trials" in msg
    assert "does not empty" in msg and "try --model cohesive or --scale paper" in msg
    assert any("diagonal t=0.5 " in l and "out=22%" in l for l in logs)
    # the same points come from the cache the second time
    logs.clear()
    check_reach(card, space, TargetSet(repose_deg=10.0, repose_tol_deg=2.0), sim, "bonded",
                str(tmp_path / "c.json"), log=logs.append)
    assert sum("(cached)" in l for l in logs) == 5 and "within reach" in logs[-1]

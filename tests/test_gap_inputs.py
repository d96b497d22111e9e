"""Bad input to ``calib gap``: one line naming the problem, exit code 2, before any simulation."""
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from calib.gap.measured import GapInputError, check_run, phase_bounds, planned_path, read_run
from dem.io.test_spec import load_test_spec
from dem.trials.replay import anchor_config_for


def _good_run(test="micro", n=800):
    cfg = anchor_config_for(load_test_spec(test))
    bounds = phase_bounds(cfg)
    t = np.linspace(0.0, bounds[3], n)
    x, dz = planned_path(cfg, t)
    rng = np.random.default_rng(0)
    ph_drag = (t > bounds[0]) & (t <= bounds[1])
    ph_ins = t <= bounds[0]
    hold = np.where(ph_drag, 2.0, 0.0) + rng.normal(0, 0.05, n)
    perp = np.where(ph_ins, 8.0 * t / bounds[0], 0.3) + rng.normal(0, 0.05, n)
    return pd.DataFrame({"t_s": t, "x_m": x, "z_m": 0.045 + dz, "holding_N": hold,
                         "perpendicular_N": perp, "extra": 1.0}), cfg


def _write(tmp_path, frame, name="run.csv"):
    p = tmp_path / name
    frame.to_csv(p, index=False)
    return str(p)


def test_a_good_run_passes(tmp_path):
    frame, cfg = _good_run()
    f = read_run(_write(tmp_path, frame))
    assert list(f.columns) == ["t_s", "x_m", "z_m", "holding_N", "perpendicular_N"]   # extra ignored
    assert check_run(f, cfg, "run.csv") == []


def _bad(kind, frame):
    f = frame.copy()
    if kind == "missing":
        f = f.drop(columns=["holding_N"])
    elif kind == "nan":
        f.loc[10, "perpendicular_N"] = np.nan
    elif kind == "unsorted":
        f.loc[[20, 21], "t_s"] = f.loc[[21, 20], "t_s"].to_numpy()
    elif kind == "duplicate":
        f.loc[30, "t_s"] = f.loc[29, "t_s"]
    elif kind == "sign":
        f["holding_N"] = -f["holding_N"]
    elif kind == "perp_sign":
        f["perpendicular_N"] = -f["perpendicular_N"]
    elif kind == "path":
        f["x_m"] = f["x_m"] * 2.0 + 0.01
    elif kind == "short":
        f = f[f.t_s < 0.3]
    return f


@pytest.mark.parametrize("kind, message", [
    ("missing", "missing column\\(s\\) holding_N"),
    ("nan", "column perpendicular_N has 1 NaN"),
    ("unsorted", "time stamps are not sorted"),
    ("duplicate", "duplicated time stamp"),
    ("sign", "holding_N must be > 0 when the soil resists the drag"),
    ("perp_sign", "perpendicular_N must be > 0 when the soil pushes the tool up"),
    ("path", "the tool path does not match the test spec's motion"),
    ("short", "covers t = "),
])
def test_bad_runs_are_named(tmp_path, kind, message):
    frame, cfg = _good_run()
    path = _write(tmp_path, _bad(kind, frame))
    with pytest.raises(GapInputError, match=message):
        check_run(read_run(path), cfg, "run.csv")


def _calib(args, cwd):
    return subprocess.run([sys.executable, "-m", "calib.cli", "gap", *args], capture_output=True, text=True,
                          timeout=180, cwd=cwd)


def test_cli_errors_are_one_line_and_leave_nothing(tmp_path):
    frame, _ = _good_run()
    good = _write(tmp_path, frame, "good.csv")
    bad = _write(tmp_path, _bad("sign", frame), "bad.csv")
    cases = [
        (["--measured", bad, "--test", "micro", "--out", str(tmp_path / "o1")], "flip its sign"),
        (["--measured", good, "--test", "micro", "--effects", "grain_shape", "--out", str(tmp_path / "o2")],
         "unknown effect 'grain_shape'"),
        (["--measured", good, "--test", "nosuch.json", "--out", str(tmp_path / "o3")], "--test 'nosuch.json'"),
        (["--measured", str(tmp_path / "missing.csv"), "--test", "micro", "--out", str(tmp_path / "o4")],
         "does not exist"),
        (["--test", "micro", "--out", str(tmp_path / "o5")], "needs --measured"),
        (["selfcheck", "--cases", "0", "--out", str(tmp_path / "o6")], "--cases must be >= 1"),
        (["selfcheck", "--scan-noise", "0.5", "--out", str(tmp_path / "o7")], "--scan-noise must be in [0, 0.01] m"),
        (["selfcheck", "--holdout-drag-speed", "9", "--out", str(tmp_path / "o8")],
         "--holdout-drag-speed must be in [0.25, 4]"),
        (["selfcheck", "--holdout-depth", "1", "--out", str(tmp_path / "o9")], "would be the test itself"),
    ]
    for args, message in cases:
        r = _calib(args, tmp_path)
        assert r.returncode == 2, (args, r.stderr)
        lines = [ln for ln in r.stderr.strip().splitlines() if "Heartbeat" not in ln and "optuna_warn" not in ln]
        assert len(lines) == 1 and message in lines[0], (args, r.stderr)
    assert not (tmp_path / "o1" / "gap.json").exists()

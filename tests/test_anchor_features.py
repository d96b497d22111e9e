"""Phase features of an anchor force history (studies/anchor_paper/features.py) on a synthetic
history whose features are known exactly."""
import importlib.util
import json
import os

import numpy as np
import pandas as pd
import pytest

_PATH = os.path.join(os.path.dirname(__file__), "..", "studies", "anchor_paper", "features.py")
_spec = importlib.util.spec_from_file_location("anchor_features", _PATH)
features_mod = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(features_mod)


def synthetic_history(buildup: bool) -> pd.DataFrame:
    """1 kHz: insert 0-0.5 s (perpendicular peak 20 N at 0.45 s, then 5 N), drag 20 cm at 0.1 m/s
    (holding a ramp 0 -> 8 N over the first 4 cm then 8 N, or with ``buildup`` a straight 2 + 30 s
    N; perpendicular 1 + 5 s N), retract 0.5 s (perpendicular -0.5 N), bonds 100 -> 10."""
    t = np.arange(1, 3001) * 1e-3
    phase = np.where(t <= 0.5, "insert", np.where(t <= 2.5, "drag", "retract"))
    s = np.clip((t - 0.5) * 0.1, 0.0, 0.2)
    z = np.where(t <= 0.5, 0.105 - 0.11 * t, 0.05)
    perp = np.where(phase == "insert", np.where(np.abs(t - 0.45) < 1e-4, 20.0, 5.0), 1.0 + 5.0 * s)
    perp = np.where(phase == "retract", -0.5, perp)
    hold = (2.0 + 30.0 * s) if buildup else np.minimum(s / 0.04, 1.0) * 8.0
    hold = np.where(phase == "drag", hold, 0.0)
    bonds = np.linspace(100, 10, t.size).round().astype(int)
    return pd.DataFrame({"t_s": t, "z_m": z, "holding_N": hold, "perpendicular_N": perp,
                         "drag_distance_m": s, "phase": phase, "bonds_intact": bonds})


def test_plateau_history_features():
    f = features_mod.features(synthetic_history(buildup=False), surface_z_m=0.1)
    ins, drag = f["insert"], f["drag"]
    assert ins["peak_N"] == 20.0
    assert ins["peak_t_s"] == pytest.approx(0.45)
    assert ins["peak_depth_below_surface_m"] == pytest.approx(0.1 - (0.105 - 0.11 * 0.45))
    assert ins["last_10pct_mean_N"] == 5.0
    q = drag["holding_quarter_means_N"]
    assert q[1] == q[2] == q[3] == pytest.approx(8.0)
    assert q[0] < 8.0 * 0.7  # the ramp over the first 4 of 5 cm
    assert drag["holding_second_half_mean_N"] == pytest.approx(8.0)
    # the 1 cm running mean reaches 7.2 N (90 %) once the window's mean passes it: ~4 cm
    assert 0.035 < drag["distance_to_90pct_plateau_m"] < 0.045
    assert drag["perpendicular_slope_N_per_m"] == pytest.approx(5.0, rel=1e-3)
    assert f["retract"]["peak_disengagement_N"] == pytest.approx(0.5)
    assert f["bonds_intact"]["start"] == 100 and f["bonds_intact"]["end"] == 10


def test_buildup_history_has_its_slope_and_a_late_plateau():
    drag = features_mod.features(synthetic_history(buildup=True))["drag"]
    assert drag["holding_slope_N_per_m"] == pytest.approx(30.0, rel=1e-3)
    q = drag["holding_quarter_means_N"]
    assert q[0] < q[1] < q[2] < q[3]
    # 90 % of the second half's mean (2 + 30 * 0.15 = 6.5 N) is reached at ~12.8 cm, not early
    assert drag["distance_to_90pct_plateau_m"] > 0.1


def test_cli_writes_the_json(tmp_path):
    csv = tmp_path / "forces.csv"
    synthetic_history(buildup=False).to_csv(csv, index=False)
    (tmp_path / "summary.json").write_text(json.dumps({"surface_z_m": 0.1}))
    out = tmp_path / "features.json"
    assert features_mod.main(["--forces", str(csv), "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["insert"]["peak_depth_below_surface_m"] == pytest.approx(0.1 - (0.105 - 0.11 * 0.45))


@pytest.mark.parametrize("content", [None, "t_s,holding_N\n0.001,1.0\n", ""])
def test_cli_refuses_a_file_that_is_not_a_force_table(tmp_path, capsys, content):
    path = tmp_path / "forces.csv"
    if content is not None:
        path.write_text(content)
    with pytest.raises(SystemExit) as exc:
        features_mod.main(["--forces", str(path), "--out", str(tmp_path / "f.json")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "--forces" in err
    assert not (tmp_path / "f.json").exists()

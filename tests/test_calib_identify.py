"""calib.fit.identify: where the targets could be met, on response surfaces with a known answer."""
from types import SimpleNamespace

import numpy as np
import pytest

from calib.fit.identify import identified_ranges
from calib.fit.space import Param

SPACE = [Param("friction", 0.1, 1.2), Param("rolling_friction", 0.0, 0.5)]


def _trials(n=24, seed=0, noise_deg=0.0):
    """Trials of a linear stand-in: angle = 18 + 14 f + 20 r (deg), mean rate = 0.08 (1 + f) kg/s."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        f, r = rng.uniform(0.1, 1.2), rng.uniform(0.0, 0.5)
        out.append(SimpleNamespace(params={"friction": f, "rolling_friction": r},
                                   user_attrs={"angle_deg": 18 + 14 * f + 20 * r + rng.normal(0, noise_deg) if noise_deg
                                               else 18 + 14 * f + 20 * r, "mean_rate_kg_s": 0.08 * (1 + f)}))
    return out


def test_angle_alone_leaves_the_trade_off_open():
    res = identified_ranges(_trials(), SPACE, {"repose_deg": 30.0, "repose_tol_deg": 0.5})
    assert res["ok"] and res["r2"] == pytest.approx(1.0)
    f, r = res["params"]["friction"], res["params"]["rolling_friction"]
    assert not f["pinned"] and not r["pinned"]
    # the exact trade-off: f from (30 - 18 - 20 r) / 14 over r in [0, 0.5], +- 0.5/14
    assert f["lo"] == pytest.approx(0.1, abs=0.012) and f["hi"] == pytest.approx(12.5 / 14, abs=0.012)
    assert f["slope_deg"] == pytest.approx(14 * 1.1) and r["slope_deg"] == pytest.approx(20 * 0.5)


def test_a_rate_target_pins_both():
    targets = {"repose_deg": 30.0, "repose_tol_deg": 0.5, "mean_rate_kg_s": 0.12, "mean_rate_tol_kg_s": 0.004}
    res = identified_ranges(_trials(), SPACE, targets)
    assert res["ok"] and [u["quantity"] for u in res["used"]] == ["angle_deg", "mean_rate_kg_s"]
    f, r = res["params"]["friction"], res["params"]["rolling_friction"]
    assert f["pinned"] and f["lo"] <= 0.5 <= f["hi"] and f["hi"] - f["lo"] < 0.13      # 0.5 +- 0.05
    assert r["pinned"] and r["lo"] <= 0.25 <= r["hi"]                                  # (30 - 25) / 20


def test_noise_widens_and_too_few_trials_claim_nothing():
    quiet = identified_ranges(_trials(), SPACE, {"repose_deg": 30.0, "repose_tol_deg": 0.5,
                                                 "mean_rate_kg_s": 0.12, "mean_rate_tol_kg_s": 0.004})
    noisy = identified_ranges(_trials(noise_deg=2.0), SPACE, {"repose_deg": 30.0, "repose_tol_deg": 0.5,
                                                              "mean_rate_kg_s": 0.12, "mean_rate_tol_kg_s": 0.004})
    span = lambda res: res["params"]["rolling_friction"]["hi"] - res["params"]["rolling_friction"]["lo"]  # noqa: E731
    assert noisy["residual_sd_deg"] > 1.0 and span(noisy) > span(quiet)
    few = identified_ranges(_trials(n=6), SPACE, {"repose_deg": 30.0, "repose_tol_deg": 0.5})
    assert not few["ok"] and "at least 7" in few["reason"]

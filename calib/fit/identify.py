"""Which searched parameters the hopper test pins down, and which it leaves open.

The acceptable set (trials that meet every target) shows where the sampler *went*, not
where else the targets could be met: a sampler that converged on one corner of a trade-off
(friction against rolling resistance, say) reports a narrow range for both.  This module
asks instead where the targets *could* be met, from a response surface fitted to every
finished trial with an angle:

* the repose angle (deg) is fitted as a linear function of the normalised parameters
  ``t_i`` in [0, 1] (log ranges in log space), ``angle ~ a0 + sum a_i t_i`` (least squares);
* for parameter ``p`` at position ``x``, the other parameters can bring the angle anywhere in
  ``a0 + a_p x + [sum min(0, a_i), sum max(0, a_i)]``; ``p`` is *possible* at ``x`` when
  that interval comes within the angle tolerance (widened by the fit's residual scatter) of
  the target;
* the *identified range* is the span of possible ``x``; a parameter whose identified range
  covers at most :data:`PINNED_FRACTION` of its search range is *pinned*.

The linear surface is a first-order picture of the response (exact for the analytic stand-in,
an approximation for the DEM, whose residual scatter it reports); with fewer than
``2 k + 3`` trials (k parameters) or a poor fit (R^2 < :data:`MIN_R2`) nothing is claimed and
the reason is given.  The flow constraints are not part of the surface: a range may include
values at which the material would not flow; the acceptable set keeps that information.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["identified_ranges", "PINNED_FRACTION", "MIN_R2"]

PINNED_FRACTION = 0.3  #: identified range at most this fraction of the search range: pinned
MIN_R2 = 0.5           #: the linear surface must explain at least this share of the angle's variance
_GRID = 201            #: positions tried along each parameter's range


def _design(trials, space):
    rows, y = [], []
    for t in trials:
        ang = t.user_attrs.get("angle_deg")
        if ang is None or not all(p.name in t.params for p in space):
            continue
        rows.append([p.normalised(t.params[p.name]) for p in space])
        y.append(float(ang))
    return np.asarray(rows, float).reshape(-1, len(space)), np.asarray(y, float)


def identified_ranges(trials, space, target_deg: float, tol_deg: float) -> dict:
    """``{"ok": bool, "reason": str, "r2", "residual_sd_deg", "n_trials", "params": {name:
    {"lo", "hi", "fraction_of_search_range", "pinned", "slope_deg"}}}`` (values in the
    parameter's units; ``slope_deg``: angle change over the whole search range)."""
    X, y = _design(trials, space)
    k, n = len(space), len(y)
    out = {"ok": False, "n_trials": n, "r2": None, "residual_sd_deg": None, "params": {}}
    if n < 2 * k + 3:
        out["reason"] = f"{n} trials with an angle: at least {2 * k + 3} are needed for {k} parameters"
        return out
    A = np.column_stack([np.ones(n), X])
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    resid = y - A @ coef
    ss = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum(resid ** 2)) / ss if ss > 0 else 0.0
    sd = float(np.sqrt(np.sum(resid ** 2) / max(n - k - 1, 1)))
    out.update(r2=round(r2, 4), residual_sd_deg=round(sd, 4))
    if r2 < MIN_R2:
        out["reason"] = (f"the angle is not close to linear in the parameters (R^2 {r2:.2f} < {MIN_R2}): "
                         "use the acceptable set")
        return out
    a0, a = coef[0], coef[1:]
    tol = math.hypot(tol_deg, sd)
    grid = np.linspace(0.0, 1.0, _GRID)
    for i, p in enumerate(space):
        others = np.delete(a, i)
        lo = a0 + a[i] * grid + np.minimum(others, 0.0).sum()
        hi = a0 + a[i] * grid + np.maximum(others, 0.0).sum()
        possible = (lo - tol <= target_deg) & (target_deg <= hi + tol)
        if not possible.any():
            out["params"][p.name] = {"lo": None, "hi": None, "fraction_of_search_range": 0.0, "pinned": False,
                                     "slope_deg": round(float(a[i]), 4)}
            continue
        t_lo, t_hi = float(grid[possible].min()), float(grid[possible].max())
        frac = round(t_hi - t_lo, 3)
        out["params"][p.name] = {"lo": p.at(t_lo), "hi": p.at(t_hi), "fraction_of_search_range": frac,
                                 "pinned": frac <= PINNED_FRACTION, "slope_deg": round(float(a[i]), 4)}
    out["ok"] = True
    out["reason"] = (f"linear response surface of the angle over {n} trials (R^2 {r2:.2f}, residual "
                     f"{sd:.2f} deg)")
    if all(v["lo"] is None for v in out["params"].values()):
        out["ok"] = False
        out["reason"] = "no part of the search space reaches the target on the response surface"
    return out

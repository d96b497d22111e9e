"""Which searched parameters the hopper test pins down, and which it leaves open.

The acceptable set (trials that meet every target) shows where the sampler *went*, not
where else the targets could be met: a sampler that converged on one corner of a trade-off
(friction against rolling resistance, say) reports a narrow range for both.  This module
asks instead where the targets *could* be met, from response surfaces fitted to every
finished trial:

* each targeted quantity ``q`` (the repose angle, deg; the discharge duration, s; the mean
  discharge rate, kg/s: whichever the study targets) is fitted as a linear function of the
  normalised parameters ``t_i`` in [0, 1] (log ranges in log space), ``q ~ b_q + sum a_qi t_i``
  (least squares over the trials that have it);
* parameter ``p`` is *possible* at position ``x`` when some ``t_others`` in [0, 1] puts every
  quantity within its tolerance (widened by that surface's residual scatter) of its target: a
  linear feasibility problem (:func:`scipy.optimize.linprog`), solved on a grid of ``x``;
* the *identified range* is the span of possible ``x``; a parameter whose identified range
  covers at most :data:`PINNED_FRACTION` of its search range is *pinned*.

The linear surfaces are a first-order picture of the response (exact for the analytic stand-in,
an approximation for the DEM, whose residual scatter they report).  The angle's surface is
required: with fewer than ``2 k + 3`` trials (k parameters) or a poor fit (R^2 < :data:`MIN_R2`)
nothing is claimed and the reason is given; a duration or rate surface that fits poorly is left
out (and named).  The flow constraints are not part of the surfaces: a range may include
values at which the material would not flow; the acceptable set keeps that information.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["identified_ranges", "quantities", "PINNED_FRACTION", "MIN_R2"]

PINNED_FRACTION = 0.3  #: identified range at most this fraction of the search range: pinned
MIN_R2 = 0.5           #: a surface must explain at least this share of its quantity's variance
_GRID = 101            #: positions tried along each parameter's range


def quantities(targets) -> list:
    """``[(record key, target, tolerance, unit)]`` of a study's targets (a TargetSet or its dict)."""
    get = targets.get if isinstance(targets, dict) else (lambda k: getattr(targets, k, None))
    out = [("angle_deg", get("repose_deg"), get("repose_tol_deg"), "deg")]
    for key, tol, unit in (("discharge_s", "discharge_tol_s", "s"), ("mean_rate_kg_s", "mean_rate_tol_kg_s", "kg/s")):
        if get(key) is not None and get(tol):
            out.append((key, get(key), get(tol), unit))
    return out


def _surface(trials, space, key):
    """Least-squares linear surface of ``key`` over the trials that have it:
    (intercept, slopes, R^2, residual sd, n) or None with fewer than 2 k + 3 points."""
    rows, y = [], []
    for t in trials:
        v = t.user_attrs.get(key)
        if v is None or not all(p.name in t.params for p in space):
            continue
        rows.append([p.normalised(t.params[p.name]) for p in space])
        y.append(float(v))
    k, n = len(space), len(y)
    if n < 2 * k + 3:
        return None, n
    A = np.column_stack([np.ones(n), np.asarray(rows, float)])
    y = np.asarray(y, float)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    resid = y - A @ coef
    ss = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum(resid ** 2)) / ss if ss > 0 else 0.0
    sd = float(np.sqrt(np.sum(resid ** 2) / max(n - k - 1, 1)))
    return (float(coef[0]), coef[1:], r2, sd, n), n


def _feasible(i, x, surfaces, k) -> bool:
    """Is there t (t_i = x, the others in [0, 1]) with every surface within its band?"""
    from scipy.optimize import linprog

    others = [j for j in range(k) if j != i]
    if not others:
        return all(lo <= b + a[i] * x <= hi for b, a, lo, hi in surfaces)
    A, ub = [], []
    for b, a, lo, hi in surfaces:
        c = b + a[i] * x
        row = [a[j] for j in others]
        A.append(row)
        ub.append(hi - c)
        A.append([-v for v in row])
        ub.append(c - lo)
    r = linprog(np.zeros(len(others)), A_ub=np.asarray(A), b_ub=np.asarray(ub),
                bounds=[(0.0, 1.0)] * len(others), method="highs")
    return r.status == 0


def identified_ranges(trials, space, targets) -> dict:
    """``{"ok": bool, "reason": str, "r2", "residual_sd_deg", "n_trials", "used": [quantities],
    "params": {name: {"lo", "hi", "fraction_of_search_range", "pinned", "slope_deg"}}}``
    (values in the parameter's units; ``slope_deg``: the angle's change over the search range)."""
    k = len(space)
    out = {"ok": False, "n_trials": 0, "r2": None, "residual_sd_deg": None, "used": [], "params": {}}
    surfaces, notes, angle = [], [], None
    for key, target, tol, unit in quantities(targets):
        fit, n = _surface(trials, space, key)
        if key == "angle_deg":
            out["n_trials"] = n
            if fit is None:
                out["reason"] = f"{n} trials with an angle: at least {2 * k + 3} are needed for {k} parameters"
                return out
            out.update(r2=round(fit[2], 4), residual_sd_deg=round(fit[3], 4))
            if fit[2] < MIN_R2:
                out["reason"] = (f"the angle is not close to linear in the parameters (R^2 {fit[2]:.2f} < {MIN_R2}): "
                                 "more trials or a narrower search space are needed")
                return out
            angle = fit
        elif fit is None or fit[2] < MIN_R2:
            notes.append(f"{key} left out ({'too few trials' if fit is None else f'R^2 {fit[2]:.2f}'})")
            continue
        b, a, r2, sd, n = fit
        w = math.hypot(tol, sd)
        surfaces.append((b, a, target - w, target + w))
        out["used"].append({"quantity": key, "unit": unit, "r2": round(r2, 4), "residual_sd": round(sd, 6), "n": n})
    grid = np.linspace(0.0, 1.0, _GRID)
    for i, p in enumerate(space):
        possible = np.array([_feasible(i, x, surfaces, k) for x in grid])
        slope = round(float(angle[1][i]), 4)
        if not possible.any():
            out["params"][p.name] = {"lo": None, "hi": None, "fraction_of_search_range": 0.0, "pinned": False,
                                     "slope_deg": slope}
            continue
        t_lo, t_hi = float(grid[possible].min()), float(grid[possible].max())
        frac = round(t_hi - t_lo, 3)
        out["params"][p.name] = {"lo": p.at(t_lo), "hi": p.at(t_hi), "fraction_of_search_range": frac,
                                 "pinned": frac <= PINNED_FRACTION, "slope_deg": slope}
    used = ", ".join(f"{u['quantity']} (R^2 {u['r2']:.2f})" for u in out["used"])
    out["ok"] = True
    out["reason"] = f"linear response surfaces over {out['n_trials']} trials: {used}" + \
        (f"; {'; '.join(notes)}" if notes else "")
    if all(v["lo"] is None for v in out["params"].values()):
        out["ok"] = False
        out["reason"] = "no part of the search space meets the targets on the response surfaces"
    return out

"""Features of an anchor force history: the numbers the gap diagnosis compares, phase by phase.

Input: a table with ``t_s, x_m, z_m, holding_N, perpendicular_N`` (tool reference point and the
soil's force on the tool, signs as ``dem anchor``'s ``forces.csv``: holding > 0 resists the drag,
perpendicular > 0 pushes the tool up) and the phase end times (s) of the test's motion. Peaks are
taken after a running mean over ``SMOOTH_S`` (10 ms), so that they do not depend on the sampling
rate of a load cell or of the simulation's records; means, slopes and work use the raw samples.
The gap diagnosis computes every feature on 200 Hz interval means (:func:`resample`), and adds
to the simulated histories the measurement's own noise (:func:`sensor_noise`, the scatter of the
force while the tool is in the air), so that noise lifts measured and simulated peaks alike.

Features (name, phase, unit):

* ``peak_insertion_N`` (insertion, N): the largest perpendicular force while inserting;
* ``insertion_work_J`` (insertion, J): work of the perpendicular force over the insertion stroke,
  the integral of perpendicular_N over the downward travel of the tool;
* ``full_depth_insertion_N`` (insertion, N): mean perpendicular force over the last 10 % of the
  insertion time (the force at full depth);
* ``mean_holding_N``, ``peak_holding_N`` (drag, N): mean and largest holding force while dragging;
* ``holding_buildup_N_per_m`` (drag, N/m): least-squares slope of holding against drag distance
  (the seed's tests build up, its simulation plateaus);
* ``mean_perpendicular_drag_N`` (drag, N);
* ``peak_disengagement_N`` (retraction, N): the largest downward pull (-perpendicular) while
  retracting;
* ``trench_depth_m``, ``mound_height_m`` (surface, m), from a height map after the pass
  (:func:`surface_features`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

SMOOTH_S = 0.010
_trapezoid = getattr(np, "trapezoid", None) or np.trapz   # numpy 2 renamed it


@dataclass(frozen=True)
class Feature:
    name: str
    phase: str
    unit: str
    description: str


FORCE_FEATURES = (
    Feature("peak_insertion_N", "insertion", "N", "largest perpendicular force while inserting"),
    Feature("insertion_work_J", "insertion", "J", "work of the perpendicular force over the insertion"),
    Feature("full_depth_insertion_N", "insertion", "N",
            "mean perpendicular force over the last 10 % of the insertion"),
    Feature("mean_holding_N", "drag", "N", "mean holding force while dragging"),
    Feature("holding_buildup_N_per_m", "drag", "N/m", "slope of holding against drag distance"),
    Feature("peak_holding_N", "drag", "N", "largest holding force while dragging"),
    Feature("mean_perpendicular_drag_N", "drag", "N", "mean perpendicular force while dragging"),
    Feature("peak_disengagement_N", "retraction", "N", "largest downward pull while retracting"),
)
SURFACE_FEATURES = (
    Feature("trench_depth_m", "surface", "m",
            "depth of the trench behind the tool below the untouched surface"),
    Feature("mound_height_m", "surface", "m",
            "height of the mound in front of the tool's end position above the untouched surface"),
)
ALL_FEATURES = FORCE_FEATURES + SURFACE_FEATURES
BY_NAME = {f.name: f for f in ALL_FEATURES}


SERIES_HZ = 200.0


def resample(frame, hz: float = SERIES_HZ) -> dict:
    """Interval means of ``t_s, x_m, z_m, holding_N, perpendicular_N`` over 1/hz bins (a dict of
    lists): measured and simulated histories are compared at the same rate."""
    t = np.asarray(frame["t_s"], float)
    bins = np.floor(t * hz).astype(int)
    _, start = np.unique(bins, return_index=True)
    counts = np.diff(np.append(start, len(t)))
    out = {}
    for c in ("t_s", "x_m", "z_m", "holding_N", "perpendicular_N"):
        v = np.asarray(frame[c], float)
        out[c] = [round(float(x), 7) for x in np.add.reduceat(v, start) / counts]
    return out


def in_air(t: np.ndarray, bounds, cfg) -> np.ndarray:
    """Samples where the tool is out of the soil: before the tip reaches the surface (the
    clearance stroke) and after the retraction (the hold)."""
    return (t < 0.8 * cfg.clearance_m / cfg.insert_speed_m_s) | (t > bounds[2] + 1e-9)


def sensor_noise(frames: list, bounds, cfg) -> float:
    """Standard deviation (N) of the force samples (200 Hz) while the tool is in the air, pooled
    over the repeats and both force components: the measurement's own noise."""
    vals = []
    for f in frames:
        r = resample(f)
        t = np.asarray(r["t_s"])
        sel = in_air(t, bounds, cfg)
        for c in ("holding_N", "perpendicular_N"):
            v = np.asarray(r[c])[sel]
            vals.append(v - v.mean() if v.size else v)
    v = np.concatenate(vals) if vals else np.zeros(0)
    return float(np.sqrt(np.mean(v * v))) if v.size >= 4 else 0.0


def add_noise(series: dict, sd: float, rng: np.random.Generator) -> dict:
    """A copy of a 200 Hz series with white noise of ``sd`` (N) on both forces."""
    out = dict(series)
    for c in ("holding_N", "perpendicular_N"):
        v = np.asarray(series[c], float)
        out[c] = (v + rng.normal(0.0, sd, v.size)).tolist() if sd > 0 else list(v)
    return out


def phase_of(t: np.ndarray, bounds) -> np.ndarray:
    """Phase name per time (s): insertion, drag, retraction, hold; ``bounds`` = end times."""
    t1, t2, t3 = bounds[:3]
    return np.where(t <= t1, "insertion", np.where(t <= t2, "drag",
                                                   np.where(t <= t3, "retraction", "hold")))


def _smooth(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    if len(t) < 3:
        return y
    dt = float(np.median(np.diff(t)))
    n = max(1, int(round(SMOOTH_S / dt)))
    if n <= 1:
        return y
    return pd.Series(y).rolling(n, center=True, min_periods=1).mean().to_numpy()


def force_features(frame: pd.DataFrame, bounds) -> dict:
    """The force features (module docstring) of one history; NaN where a phase has no samples."""
    t = frame["t_s"].to_numpy(float)
    hold_raw = frame["holding_N"].to_numpy(float)
    perp_raw = frame["perpendicular_N"].to_numpy(float)
    hold, perp = _smooth(t, hold_raw), _smooth(t, perp_raw)     # for the peaks only
    x = frame["x_m"].to_numpy(float)
    z = frame["z_m"].to_numpy(float)
    ph = phase_of(t, bounds)
    out = {f.name: float("nan") for f in FORCE_FEATURES}
    ins = ph == "insertion"
    if ins.sum() >= 2:
        out["peak_insertion_N"] = float(perp[ins].max())
        out["insertion_work_J"] = float(_trapezoid(perp_raw[ins], -z[ins]))
        last = ins & (t >= t[ins].min() + 0.9 * (bounds[0] - t[ins].min()))
        out["full_depth_insertion_N"] = float(perp_raw[last].mean()) if last.any() else float("nan")
    drag = ph == "drag"
    if drag.sum() >= 3:
        out["mean_holding_N"] = float(hold_raw[drag].mean())
        out["peak_holding_N"] = float(hold[drag].max())
        out["mean_perpendicular_drag_N"] = float(perp_raw[drag].mean())
        dist = x[drag] - x[drag][0]
        if np.ptp(dist) > 0:
            out["holding_buildup_N_per_m"] = float(np.polyfit(dist, hold_raw[drag], 1)[0])
    ret = ph == "retraction"
    if ret.any():
        out["peak_disengagement_N"] = float((-perp[ret]).max())
    return out


def surface_features(after: np.ndarray, x_m: np.ndarray, y_m: np.ndarray, test) -> dict:
    """Trench depth and mound height (m) from a height map ``after`` (nx, ny; z of the surface
    above the floor, m; NaN = no data) on cell centres ``x_m``, ``y_m``, for ``test``
    (:class:`dem.io.test_spec.TestSpec`). The untouched level is the median height over the
    strip before the tool's start (x < start_x - 1 cm), or the test's bed depth when that strip
    is empty. The corridor is |y| <= half the tool's width across the drag + 5 mm; the trench is
    the untouched level minus the corridor's mean height over the middle half of the drag; the
    mound is the corridor's highest cross-section mean within two depths ahead of the end."""
    m = test.motion
    x0, x1 = m["start_x_m"], m["start_x_m"] + m["drag_m"]
    half = _tool_half_width(test) + 0.005
    after = np.asarray(after, float)
    ref_cols = x_m < x0 - 0.01
    ref = np.nanmedian(after[ref_cols]) if ref_cols.any() and np.isfinite(after[ref_cols]).any() \
        else test.bin["bed_depth"]
    rows = np.abs(y_m) <= half
    profile = np.nanmean(after[:, rows], axis=1) if rows.any() else np.nanmean(after, axis=1)
    mid = (x_m >= x0 + 0.25 * m["drag_m"]) & (x_m <= x0 + 0.75 * m["drag_m"])
    ahead = (x_m >= x1) & (x_m <= x1 + 2 * m["depth_m"])
    trench = float(ref - np.nanmean(profile[mid])) if mid.any() else float("nan")
    mound = float(np.nanmax(profile[ahead]) - ref) if ahead.any() and np.isfinite(profile[ahead]).any() \
        else float("nan")
    return {"trench_depth_m": trench, "mound_height_m": mound}


def _tool_half_width(test) -> float:
    """Half the tool's extent across the drag (largest |y| of its bounding boxes, m)."""
    import dem.engine.geometry as geo
    ext = 0.0
    for ptype, rows, _ in test.tool.parts:
        for r in rows:
            box = geo.primitive_aabb(int(ptype), r)
            ext = max(ext, abs(float(box[1])), abs(float(box[4])))
    return ext

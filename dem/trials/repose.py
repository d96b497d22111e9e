"""Repose angle of a pile from particle positions: the geometric ground truth of the vision checks.

Convention: the pile is seen from the side along +y (orthographic, as ``dem.render`` draws it), so
each sphere projects to a disc of radius r centred at (x, z) in the x-z plane, heights measured
from ``floor_z`` (m). Method (:func:`geometric_repose_angle`):

1. **Silhouette.** The upper envelope of the discs, ``env(x) = max_i z_i + sqrt(r_i^2 - (x - x_i)^2)``,
   sampled exactly every ``step`` (default: the mean radius / 8). This is the outline a camera sees,
   computed from the positions rather than from pixels.
2. **Window.** h = the envelope's maximum; the apex is the middle of the samples within 1 % h of it.
   Walking outwards from the apex on each side, the flank ends at the first dip below ``lo_frac`` h
   wider than a quarter of the mean radius (``TOE_GAP_RADII``): a monolayer skirt (a splashed
   pile's toe, tops at about one diameter, which on a low pile is close to ``lo_frac`` h) and
   particles scattered beyond the toe are never reached. The flank samples are those between ``lo_frac`` h and ``hi_frac`` h (tip and toe
   left out).
3. **Robust line.** A repeated-median line (Siegel; 50 % breakdown, deterministic) starts a Tukey
   biweight total-least-squares fit, so the bumps of single spheres do not drag the line. The
   flank angle is that line's angle to the floor.

Why not the highest sphere top per one-diameter bin with ordinary least squares (this module's
predecessor, :func:`binned_repose_angle`, kept for comparison): on low piles with a monolayer
skirt near ``lo_frac`` h, the skirt's bins entered the fit and flattened the angle by up to 12 deg
(tests/test_repose.py), and one point per diameter left 3-13 points per flank.
On cones carved out of a settled random bed (known angle) the silhouette fit scatters less
(``studies/vision_accuracy/README.md``, "Geometric reference").
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["silhouette_profile", "robust_line", "geometric_repose_angle", "surface_profile",
           "binned_repose_angle"]

TOE_GAP_RADII = 0.25  # the flank ends at the first dip below lo_frac h wider than this x mean radius
_TUKEY_C = 4.685  # biweight tuning constant (95 % efficiency for Gaussian residuals)
_MAX_MEDIAN_POINTS = 400  # repeated median on at most this many evenly spaced samples (O(n^2))


def silhouette_profile(x, z, r, step: float | None = None):
    """Exact upper envelope of the discs (x_i, z_i, r_i) (m) sampled every ``step`` m along x.

    Returns (xs, env): sample positions and envelope heights (m); NaN where no disc covers xs.
    """
    x = np.asarray(x, float)
    z = np.asarray(z, float)
    r = np.asarray(r, float)
    if x.size == 0:
        raise ValueError("silhouette_profile needs at least one particle")
    if np.any(r <= 0):
        raise ValueError("radii must be > 0 m")
    step = float(step) if step else float(np.mean(r)) / 8.0
    if not step > 0:
        raise ValueError(f"step must be > 0 m, got {step}")
    x0 = float(np.min(x - r))
    ns = int(math.ceil((float(np.max(x + r)) - x0) / step)) + 1
    xs = x0 + step * np.arange(ns)
    first = np.ceil((x - r - x0) / step).astype(np.int64)
    last = np.floor((x + r - x0) / step).astype(np.int64)
    count = np.maximum(last - first + 1, 0)
    owner = np.repeat(np.arange(x.size), count)
    offset = np.arange(owner.size) - np.repeat(np.cumsum(count) - count, count)
    k = first[owner] + offset
    dx = xs[k] - x[owner]
    top = z[owner] + np.sqrt(np.maximum(r[owner] ** 2 - dx * dx, 0.0))
    env = np.full(ns, -np.inf)
    np.maximum.at(env, k, top)
    env[~np.isfinite(env)] = np.nan
    return xs, env


def _repeated_median(u, v):
    """Siegel's repeated-median line v = a + b u: (a, b)."""
    n = u.size
    if n > _MAX_MEDIAN_POINTS:
        pick = np.linspace(0, n - 1, _MAX_MEDIAN_POINTS).round().astype(int)
        u, v = u[pick], v[pick]
        n = u.size
    du = u[None, :] - u[:, None]
    dv = v[None, :] - v[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = dv / du
    s[~np.isfinite(s)] = np.nan
    b = float(np.nanmedian(np.nanmedian(s, axis=1)))
    a = float(np.median(v - b * u))
    return a, b


def robust_line(u, v, iterations: int = 20):
    """Robust straight line through points (u, v): repeated-median start, then Tukey-biweight
    total least squares on orthogonal residuals (scale: 1.4826 x median absolute residual,
    floored at 1e-3 x the points' extent). Returns (centre (2,), unit direction (2,) with
    du >= 0, number of points with non-zero weight)."""
    u = np.asarray(u, float)
    v = np.asarray(v, float)
    a, b = _repeated_median(u, v)
    d = np.array([1.0, b]) / math.hypot(1.0, b)
    c = np.array([float(np.median(u)), a + b * float(np.median(u))])
    p = np.c_[u, v]
    floor_scale = 1e-3 * max(float(np.ptp(u)), float(np.ptp(v)), 1e-12)
    w = np.ones(u.size)
    for _ in range(iterations):
        res = (p - c) @ np.array([-d[1], d[0]])
        s = max(1.4826 * float(np.median(np.abs(res))), floor_scale)
        t = res / (_TUKEY_C * s)
        w = np.where(np.abs(t) < 1.0, (1.0 - t * t) ** 2, 0.0)
        if np.count_nonzero(w) < 3:
            break
        c_new = (p * w[:, None]).sum(0) / w.sum()
        q = (p - c_new) * np.sqrt(w)[:, None]
        d_new = np.linalg.svd(q, full_matrices=False)[2][0]
        if d_new[0] < 0:
            d_new = -d_new
        done = np.allclose(d_new, d, atol=1e-12) and np.allclose(c_new, c, atol=1e-15)
        c, d = c_new, d_new
        if done:
            break
    return c, d, int(np.count_nonzero(w))


def _flank_indices(env, ipk, step_dir, lo, gap_samples):
    """Indices walked from the apex ``ipk`` in direction ``step_dir`` (+-1) until a run of more than
    ``gap_samples`` samples below ``lo`` (or uncovered)."""
    idx = []
    below = 0
    i = ipk
    while 0 <= i < env.size:
        if np.isfinite(env[i]) and env[i] >= lo:
            below = 0
            idx.append(i)
        else:
            below += 1
            if below > gap_samples:
                break
        i += step_dir
    return np.array(idx, dtype=np.int64)


def geometric_repose_angle(x, z, r, lo_frac: float = 0.2, hi_frac: float = 0.7,
                           floor_z: float = 0.0, step: float | None = None) -> dict:
    """Repose angle (deg) of a pile from particle centres x, z and radii r (m), side view (x-z).

    Default window 20-70 % of the height: the vision pipeline's (``calib measure --window``).

    See the module docstring for the method. Returns {'left_deg', 'right_deg', 'mean_deg',
    'height_m', 'peak_x_m', 'left_points', 'right_points'}; a flank with fewer than 8 samples in
    its window gets NaN.
    """
    if not 0.0 <= lo_frac < hi_frac <= 1.0:
        raise ValueError(f"need 0 <= lo_frac < hi_frac <= 1, got {lo_frac}, {hi_frac}")
    x = np.asarray(x, float)
    z = np.asarray(z, float) - floor_z
    r = np.asarray(r, float)
    if x.size == 0:
        raise ValueError("geometric_repose_angle needs at least one particle")
    xs, env = silhouette_profile(x, z, r, step)
    step = float(xs[1] - xs[0]) if xs.size > 1 else 1.0
    h = float(np.nanmax(env))
    near_top = np.flatnonzero(env >= 0.99 * h)
    ipk = int(near_top[near_top.size // 2])
    out = {"height_m": h, "peak_x_m": float(xs[ipk])}
    gap = int(math.ceil(TOE_GAP_RADII * float(np.mean(r)) / step))
    for side, direction in (("left", -1), ("right", 1)):
        idx = _flank_indices(env, ipk, direction, lo_frac * h, gap)
        idx = idx[env[idx] <= hi_frac * h] if idx.size else idx
        out[f"{side}_points"] = int(idx.size)
        if idx.size >= 8:
            _, d, _ = robust_line(xs[idx], env[idx])
            out[f"{side}_deg"] = math.degrees(math.atan2(abs(d[1]), abs(d[0])))
        else:
            out[f"{side}_deg"] = float("nan")
    finite = [a for a in (out["left_deg"], out["right_deg"]) if math.isfinite(a)]
    out["mean_deg"] = float(np.mean(finite)) if finite else float("nan")
    return out


def surface_profile(x, z, r, bin_width: float | None = None):
    """Upper surface of a side view: bin centres (m) and the highest sphere top (z + r) per bin
    (NaN where a bin is empty). Default bin width: the mean diameter."""
    x = np.asarray(x, float)
    top = np.asarray(z, float) + np.asarray(r, float)
    w = float(bin_width) if bin_width else 2.0 * float(np.mean(r))
    lo = float(np.min(x - r)) - 1e-12
    nb = max(int(math.ceil((float(np.max(x + r)) - lo) / w)), 1)
    k = np.clip(((x - lo) / w).astype(int), 0, nb - 1)
    prof = np.full(nb, -np.inf)
    np.maximum.at(prof, k, top)
    prof[~np.isfinite(prof)] = np.nan
    return lo + w * (np.arange(nb) + 0.5), prof


def binned_repose_angle(x, z, r, lo_frac: float = 0.2, hi_frac: float = 0.8,
                           bin_width: float | None = None, floor_z: float = 0.0) -> dict:
    """The former reference, kept for comparison: repose angle (deg) from particle positions,
    side view (x-z plane), one point per bin.

    Method: project the spheres on the x-z plane; the upper surface profile is the highest
    sphere top (z + r) in bins of ``bin_width`` (default: the mean diameter) along x; the pile
    height h is the profile maximum above ``floor_z`` and the peak is its bin. Walking outwards
    from the peak on each side, bins are kept while the profile stays above ``lo_frac`` h (so
    stray particles beyond the toe are never reached); among them, those between ``lo_frac`` h and
    ``hi_frac`` h (leaving out the tip and the toe) get a least-squares straight line, whose slope
    gives the flank angle atan|slope|. Returns {'left_deg', 'right_deg', 'mean_deg',
    'height_m', 'peak_x_m', 'left_points', 'right_points'} (NaN for a flank with < 3 points).
    """
    x = np.asarray(x, float)
    z = np.asarray(z, float) - floor_z
    r = np.asarray(r, float)
    if x.size == 0:
        raise ValueError("binned_repose_angle needs at least one particle")
    xc, prof = surface_profile(x, z, r, bin_width)
    h = float(np.nanmax(prof))
    ipk = int(np.nanargmax(prof))
    out = {"height_m": h, "peak_x_m": float(xc[ipk])}
    for side, step in (("left", -1), ("right", 1)):
        xs, zs = [], []
        i = ipk
        while 0 <= i < xc.size and np.isfinite(prof[i]) and prof[i] >= lo_frac * h:
            if prof[i] <= hi_frac * h:
                xs.append(xc[i])
                zs.append(prof[i])
            i += step
        out[f"{side}_points"] = len(xs)
        if len(xs) >= 3:
            slope = np.polyfit(np.array(xs), np.array(zs), 1)[0]
            out[f"{side}_deg"] = math.degrees(math.atan(abs(slope)))
        else:
            out[f"{side}_deg"] = float("nan")
    out["mean_deg"] = float(np.nanmean([out["left_deg"], out["right_deg"]])) \
        if np.isfinite([out["left_deg"], out["right_deg"]]).any() else float("nan")
    return out

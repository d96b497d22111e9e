"""Flank fitting on the pile's upper contour.

The pile mask's outer contour is mapped into the floor frame (``u`` along the
floor line, ``v`` height above it), which removes camera tilt.  With ``Hm``
the apex height, the points with ``lo*Hm <= v <= hi*Hm`` (default 0.20-0.70)
on each side of the apex form the flanks; the rounded tip (above ``hi``) and
the toe (below ``lo``) are excluded.  Each flank is fitted with RANSAC on
orthogonal distances (tolerance 1.5 px) then refined by total least squares
with Tukey biweights; the repose angle is the angle of that line to the floor.

Per-flank uncertainty = root-sum-square of (a) the fit's standard error,
doubled for the correlation of neighbouring contour pixels, and (b) the
half-range of the angle when the height window is shifted by +-0.05 Hm.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .errors import NoPileError, PileCutError
from .floor import FloorLine

__all__ = ["FlankFit", "PileGeometry", "pile_contour", "fit_flanks"]


@dataclass
class FlankFit:
    angle_deg: float
    se_deg: float
    n_points: int
    point: tuple  # a point on the line (u, v)
    direction: tuple  # unit direction (du, dv), du > 0


@dataclass
class PileGeometry:
    left: FlankFit
    right: FlankFit
    left_unc_deg: float
    right_unc_deg: float
    height_px: float
    base_width_px: float
    apex_u: float
    window: tuple
    contour_uv: np.ndarray  # (N, 2)
    contour_xy: np.ndarray  # (N, 2)


def pile_contour(mask: np.ndarray, floor: FloorLine):
    cs, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not cs:
        raise NoPileError("no pile found: empty segmentation")
    c = max(cs, key=cv2.contourArea).reshape(-1, 2).astype(float)
    H, W = mask.shape
    u, v = floor.to_floor_frame(c[:, 0], c[:, 1])
    above = v > 2.0
    on_border = (c[:, 0] <= 0) | (c[:, 0] >= W - 1) | (c[:, 1] <= 0)
    if np.any(on_border & above):
        side = "left" if np.any((c[:, 0] <= 0) & above) else ("right" if np.any((c[:, 0] >= W - 1) & above) else "top")
        raise PileCutError(f"pile is cut by the {side} image border: its flank is incomplete")
    return c, np.c_[u, v]


def _tls(p, w=None):
    if w is None:
        w = np.ones(len(p))
    c = (p * w[:, None]).sum(0) / w.sum()
    q = (p - c) * np.sqrt(w)[:, None]
    _, _, vt = np.linalg.svd(q, full_matrices=False)
    d = vt[0]
    if d[0] < 0:
        d = -d
    return c, d


def _fit_line(p, rng, tol=1.5, iters=300):
    n = len(p)
    best = None
    if n >= 6:
        i1 = rng.integers(0, n, iters)
        i2 = rng.integers(0, n, iters)
        for a, b in zip(i1, i2):
            dd = p[b] - p[a]
            L = np.hypot(*dd)
            if L < 5:
                continue
            nrm = np.array([-dd[1], dd[0]]) / L
            inl = np.abs((p - p[a]) @ nrm) < tol
            k = inl.sum()
            if best is None or k > best[0]:
                best = (k, inl)
    inl = best[1] if best is not None else np.ones(n, bool)
    c, d = _tls(p[inl])
    w = np.ones(n)
    for _ in range(6):
        nrm = np.array([-d[1], d[0]])
        r = (p - c) @ nrm
        s = max(1.4826 * np.median(np.abs(r)), 0.3)
        z = r / (4.685 * s)
        w = np.where(np.abs(z) < 1, (1 - z * z) ** 2, 0.0)
        if w.sum() < 3:
            break
        c, d = _tls(p, w)
    nrm = np.array([-d[1], d[0]])
    r = (p - c) @ nrm
    t = (p - c) @ d
    sel = w > 0
    dof = max(sel.sum() - 2, 1)
    sig = np.sqrt(np.sum((r[sel] ** 2) * w[sel]) / dof)
    st = np.sqrt(np.sum(w[sel] * t[sel] ** 2))
    se = 2.0 * sig / max(st, 1e-9)
    return c, d, float(np.degrees(se)), int(sel.sum())


def _flank(uv, side, apex_u, hm, lo, hi, rng):
    u, v = uv[:, 0], uv[:, 1]
    sel = (v >= lo * hm) & (v <= hi * hm) & ((u < apex_u) if side == "left" else (u > apex_u))
    p = uv[sel]
    if len(p) < 8:
        raise NoPileError(f"no pile found: too few points on the {side} flank ({len(p)})")
    c, d, se, n = _fit_line(p, rng)
    ang = float(np.degrees(np.arctan2(abs(d[1]), abs(d[0]))))
    return FlankFit(ang, se, n, (float(c[0]), float(c[1])), (float(d[0]), float(d[1])))


def fit_flanks(mask: np.ndarray, floor: FloorLine, lo: float = 0.20, hi: float = 0.70,
               min_height_px: float = 12.0, seed: int = 0) -> PileGeometry:
    xy, uv = pile_contour(mask, floor)
    v = uv[:, 1]
    hm = float(v.max()) + 0.5  # top pixel centre lies on average 0.5 px below the edge
    if hm < min_height_px:
        raise NoPileError(f"no pile found: segmented object only {hm:.1f} px high")
    top = uv[v >= hm - 0.5 - max(1.5, 0.01 * hm)]
    apex_u = float(np.median(top[:, 0]))
    rng = np.random.default_rng(seed)
    L = _flank(uv, "left", apex_u, hm, lo, hi, rng)
    R = _flank(uv, "right", apex_u, hm, lo, hi, rng)
    uncs = []
    for side, F in (("left", L), ("right", R)):
        alt = []
        for dl in (-0.05, 0.05):
            try:
                alt.append(_flank(uv, side, apex_u, hm, lo + dl, hi + dl, rng).angle_deg)
            except NoPileError:
                pass
        sens = 0.5 * (max(alt + [F.angle_deg]) - min(alt + [F.angle_deg]))
        uncs.append(float(np.hypot(F.se_deg, sens)))

    def u_at_floor(F):
        (cu, cv), (du, dv) = F.point, F.direction
        return cu - cv * du / dv if abs(dv) > 1e-9 else np.nan

    base = u_at_floor(R) - u_at_floor(L)
    return PileGeometry(L, R, uncs[0], uncs[1], hm, float(base), apex_u, (lo, hi), uv, xy)

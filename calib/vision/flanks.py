"""Flank fitting on the pile's upper contour.

The pile mask's outer contour is mapped into the floor frame (``u`` along the
floor line, ``v`` height above it), which removes camera tilt.  With ``Hm``
the apex height, the points with ``lo*Hm <= v <= hi*Hm`` (default 0.20-0.70)
on each side of the apex, up to the toe, form the flanks; the rounded tip
(above ``hi``) and the toe (below ``lo``) are excluded.  The toe is where the
outline's top, walked from the apex outwards, first stays below ``lo*Hm`` for
more than ``TOE_GAP_PX`` columns: beyond it, a skirt of grains splashed over
the floor is not flank even where it reaches the window.  Each flank is fitted with RANSAC on
orthogonal distances (tolerance 1.5 px) then refined by total least squares
with Tukey biweights.  The contour points are then moved to sub-pixel edge
positions: along the fitted line's normal, the contrast profile (+-5 px) is
sampled and the crossing of the *local* 50 % level between its material and
background plateaus is taken (robust to shadows and lighting that change the
contrast along the flank); the fit is repeated on these points (tolerance
0.75 px).  The repose angle is the angle of that line to the floor.

Per-flank uncertainty = root-sum-square of (a) the fit's standard error,
doubled for the correlation of neighbouring contour pixels, and (b) the
half-range of the angle when the height window is shifted by +-0.05 Hm.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.errors import NoPileError, PileCutError
from calib.vision.floor import FloorLine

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


def _refine(p, d, edge_img, floor, radius=5.0, step=0.25):
    """Sub-pixel edge points: along the normal of the first fit, the crossing
    of the local 50 % level between the material plateau (inside) and the
    background plateau (outside) of the contrast profile."""
    nrm = np.array([-d[1], d[0]])
    s = np.arange(-radius, radius + 1e-9, step)
    pu = p[:, 0:1] + s[None, :] * nrm[0]
    pv = p[:, 1:2] + s[None, :] * nrm[1]
    x, y = floor.from_floor_frame(pu, pv)
    prof = cv2.remap(edge_img, x.astype(np.float32), y.astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)
    if prof[:, :4].mean() < prof[:, -4:].mean():  # make index 0 the material side
        prof = prof[:, ::-1]
        s = -s[::-1]
    hi_ = np.median(prof[:, :4], 1)
    lo_ = np.median(prof[:, -4:], 1)
    lev = 0.5 * (hi_ + lo_)
    below = prof < lev[:, None]
    j = np.argmax(below, 1)
    ok = below.any(1) & (j > 0) & ((hi_ - lo_) > 0.25 * np.median(hi_ - lo_))
    ii = np.arange(len(p))
    jm = np.maximum(j - 1, 0)
    a, b = prof[ii, jm], prof[ii, j]
    f = np.where(np.abs(a - b) > 1e-9, (a - lev) / np.where(a == b, 1, a - b), 0.5)
    off = s[jm] + f * (s[j] - s[jm])
    q = p + off[:, None] * nrm[None, :]
    return q[ok]


TOE_GAP_PX = 2  # the flank ends at the first dip of the outline below the window wider than this


def _toe_u(uv, side, apex_u, level, gap_px=TOE_GAP_PX):
    """Where the flank ends (u, px): walking from the apex outwards along the outline's top
    (highest contour point per pixel column), the first run of more than ``gap_px`` columns
    below ``level``. A monolayer skirt beyond a dip, or grains scattered beyond the toe, are
    then outside the flank even where they reach above the window's lower edge (the same rule as
    the geometric reference, :func:`dem.trials.repose.geometric_repose_angle`)."""
    u, v = uv[:, 0], uv[:, 1]
    col = np.round(u).astype(np.int64)
    c0 = int(col.min())
    top = np.full(int(col.max()) - c0 + 1, -np.inf)
    np.maximum.at(top, col - c0, v)
    start = int(round(apex_u)) - c0
    step = -1 if side == "left" else 1
    below = 0
    i = start
    while 0 <= i < top.size:
        if top[i] >= level:
            below = 0
        else:
            below += 1
            if below > gap_px:
                return float(i - step * below + c0) - 0.5 * step
        i += step
    return -np.inf if side == "left" else np.inf


def _flank(uv, side, apex_u, hm, lo, hi, rng, edge_img=None, floor=None):
    u, v = uv[:, 0], uv[:, 1]
    toe = _toe_u(uv, side, apex_u, lo * hm)
    inside = ((u < apex_u) & (u > toe)) if side == "left" else ((u > apex_u) & (u < toe))
    sel = (v >= lo * hm) & (v <= hi * hm) & inside
    p = uv[sel]
    if len(p) < 8:
        raise NoPileError(f"no pile found: too few points on the {side} flank ({len(p)})")
    c, d, se, n = _fit_line(p, rng)
    if edge_img is not None:
        q = _refine(p, d, edge_img, floor)
        if len(q) >= 8:
            c, d, se, n = _fit_line(q, rng, tol=0.75)
    ang = float(np.degrees(np.arctan2(abs(d[1]), abs(d[0]))))
    return FlankFit(ang, se, n, (float(c[0]), float(c[1])), (float(d[0]), float(d[1])))


def fit_flanks(mask: np.ndarray, floor: FloorLine, lo: float = 0.20, hi: float = 0.70,
               min_height_px: float = 12.0, seed: int = 0, edge_img: np.ndarray | None = None) -> PileGeometry:
    """``edge_img``: the signed contrast image (material positive); when given,
    flank points are refined to sub-pixel edge positions."""
    xy, uv = pile_contour(mask, floor)
    v = uv[:, 1]
    hm = float(v.max()) + 0.5  # top pixel centre lies on average 0.5 px below the edge
    if hm < min_height_px:
        raise NoPileError(f"no pile found: segmented object only {hm:.1f} px high")
    top = uv[v >= hm - 0.5 - max(1.5, 0.01 * hm)]
    apex_u = float(np.median(top[:, 0]))
    rng = np.random.default_rng(seed)
    ei = None if edge_img is None else np.ascontiguousarray(edge_img, np.float32)
    L = _flank(uv, "left", apex_u, hm, lo, hi, rng, ei, floor)
    R = _flank(uv, "right", apex_u, hm, lo, hi, rng, ei, floor)
    uncs = []
    for side, F in (("left", L), ("right", R)):
        alt = []
        for dl in (-0.05, 0.05):
            try:
                alt.append(_flank(uv, side, apex_u, hm, lo + dl, hi + dl, rng, ei, floor).angle_deg)
            except NoPileError:
                pass
        sens = 0.5 * (max(alt + [F.angle_deg]) - min(alt + [F.angle_deg]))
        uncs.append(float(np.hypot(F.se_deg, sens)))

    def u_at_floor(F):
        (cu, cv), (du, dv) = F.point, F.direction
        return cu - cv * du / dv if abs(dv) > 1e-9 else np.nan

    base = u_at_floor(R) - u_at_floor(L)
    return PileGeometry(L, R, uncs[0], uncs[1], hm, float(base), apex_u, (lo, hi), uv, xy)

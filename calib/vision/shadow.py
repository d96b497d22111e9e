"""Telling the pile's cast shadow from its grains.

A lamp to one side makes the pile throw a shadow onto the backdrop and the floor
beside one flank.  Where that shadow is deep, the relative contrast of
:mod:`calib.vision.segment` takes it for material (a dark material is darker than the wall,
and so is the shadowed wall), and the flank is fitted along the shadow's edge.

A shadow only scales the light falling on a surface: it keeps the surface's hue and
texture.  Grains bring their own.  Two cues, neither of them the brightness, follow:

* **hue change** against the background model: ``q = log(I_c / I_g) - log(B_c / B_g)``
  for c = blue, red (``I`` the image, ``B`` the background, per channel).  A grey
  shadow leaves ``q = 0``; grains of another hue do not;
* **texture**: ``T = G_w * e^2`` with ``e = I - B exp(med_5(d))`` the grey levels
  left once the background, darkened by the contrast ``d`` with its fine detail
  removed (a 5x5 median, which keeps the step of a hard shadow's edge, so an edge
  is not taken for texture), is removed.  In a shadow ``e`` is noise (the backdrop's own texture cancels against a
  per-pixel background from the empty rig; on a still, with a smooth background, the
  faint backdrop texture stays and is scaled down by the shadow); on grains it is
  the grain texture plus noise.  Linear grey levels, not logarithms: additive sensor
  noise is then the same in the shadow as on the lit wall.

The statistics of both classes are taken from the frame itself: *grains* from the
pile's core (a column under the apex, 15-60 % of its height, which no side shadow
reaches) and *background* from the wall around the pile, away from anything the
contrast segmented.  Fisher's linear discriminant of the two gives each candidate
pixel a *grain score* (0 = like the background, 1 = like the core).  Pixels of the
segmented pile with a score below 0.5, in regions wider than the cue window
(a morphological opening drops the thin band where the window straddles an edge),
are the shadow, and are removed from the segmentation (:func:`spare_tip` then gives
back the parts that sit on the remaining pile's tip).  When the two classes are
not separated by the cues (Mahalanobis distance below ``MIN_SEPARATION``: a grey,
untextured material, or texture drowned by noise) nothing is removed and the
status says so; the flank checks (:mod:`calib.vision.flank_checks`) then carry the warning.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.vision.floor import FloorLine

__all__ = ["ShadowCheck", "detect_shadow", "spare_tip", "cue_window", "MIN_SEPARATION", "TIP_FRAC"]

MIN_SEPARATION = 2.5  # Mahalanobis distance between grain and background cues needed to use them
TIP_FRAC = 0.2  # a removed part on the remaining pile, wholly in this top fraction of its height, is its tip


@dataclass
class ShadowCheck:
    shadow: np.ndarray  # uint8 mask (frame's shape) of the pixels removed as shadow
    score: np.ndarray | None  # float32 grain score (frame's shape; 0 outside the crop), None without a cue
    separation: float  # Mahalanobis distance of grains from background in the cue space
    status: str  # "applied", "no shadow found" or "no cue: ..."
    as_dark_as_grains: bool = False  # the removed shadow's contrast is the grains': its border is the cue's only


def cue_window(shape) -> float:
    """Gaussian sigma (px) of the cue averaging: 0.2 % of the frame's long side, at least 1.5 px."""
    return max(1.5, 0.002 * max(shape))


def _features(bgr, bg_bgr, gray, bg_gray, d, win):
    """(h, w, 3) float32 cue image: two hue changes and the texture amplitude (grey levels)."""
    lI = np.log(bgr.astype(np.float32) + 1.0)
    lB = np.log(bg_bgr.astype(np.float32) + 1.0)
    qb = (lI[..., 0] - lI[..., 1]) - (lB[..., 0] - lB[..., 1])
    qr = (lI[..., 2] - lI[..., 1]) - (lB[..., 2] - lB[..., 1])
    g = gray.astype(np.float32)
    e = g - bg_gray.astype(np.float32) * np.exp(cv2.medianBlur(np.ascontiguousarray(d, np.float32), 5))
    T = np.sqrt(cv2.GaussianBlur(e * e, (0, 0), win))
    f = np.dstack([cv2.GaussianBlur(qb, (0, 0), win), cv2.GaussianBlur(qr, (0, 0), win), T])
    return f.astype(np.float32)


def _classes(mask, d, pol, thr, floor: FloorLine, x0, y0, win):
    """Boolean maps (crop) of the core (grains) and of the surrounding clear wall (background)."""
    h, w = mask.shape
    yy, xx = np.mgrid[0:h, 0:w]
    u, v = floor.to_floor_frame((xx + x0).astype(np.float64), (yy + y0).astype(np.float64))
    vm = v[mask > 0]
    hm = float(vm.max())
    apex_u = float(np.median(u[(mask > 0) & (v >= hm - max(2.0, 0.01 * hm))]))
    core = (mask > 0) & (np.abs(u - apex_u) < 0.15 * hm) & (v > 0.15 * hm) & (v < 0.6 * hm)
    core = cv2.erode(core.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    r = int(round(3 * win)) | 1
    near = cv2.dilate(((pol * d > 0.5 * thr) | (mask > 0)).astype(np.uint8), np.ones((2 * r + 1, 2 * r + 1), np.uint8))
    ring = (near == 0) & (v > 0.05 * hm) & (v < 1.2 * hm) & (np.abs(u - apex_u) < 3.0 * hm)
    return core, ring, hm


def _fisher(f, core, ring):
    """Score map (0 background, 1 core) and the classes' Mahalanobis distance."""
    a, b = f[core].astype(np.float64), f[ring].astype(np.float64)
    mc, mb = a.mean(0), b.mean(0)
    S = 0.5 * (np.cov(a.T) + np.cov(b.T)) + 1e-8 * np.eye(f.shape[2])
    dm = mc - mb
    wv = np.linalg.solve(S, dm)
    sep = float(np.sqrt(max(dm @ wv, 0.0)))
    score = ((f.reshape(-1, f.shape[2]) - mb) @ wv / max(dm @ wv, 1e-12)).reshape(f.shape[:2])
    return score.astype(np.float32), sep


def _as_dark(lev_g: float, lev_s: float) -> bool:
    return abs(lev_g - lev_s) < 0.2 * abs(lev_g)


def _levels(sh, e, core):
    es = cv2.GaussianBlur(e, (0, 0), 1.0)
    return es, float(np.median(es[core])), float(np.median(es[sh > 0]))


def _sharpen(sh, m, e, core, reach):
    """Move the shadow's border onto the intensity step between grains and shadow.

    The cue windows (and a codec's coarse colour) blur the score, so the shadow found
    from it stops a few pixels short of the grains.  Where the shadow's contrast
    differs clearly from the grains' (``e`` = signed contrast, material positive; a
    shadow lighter or darker than the grains), the pile's pixels on the shadow's side
    of the mid level between the two, connected to that shadow, are shadow too; a
    shadow as dark as the grains is left as found (its flank is then flagged,
    :mod:`calib.vision.flank_checks`).  The shadow grows by at most ``reach`` px (the cue
    window's blur), so a part of the pile darker or lighter than its core (its toe, a
    self-shaded flank) is not taken with it."""
    es, lev_g, lev_s = _levels(sh, e, core)
    if _as_dark(lev_g, lev_s):
        return sh
    side = np.sign(lev_s - lev_g)
    low = ((side * (es - 0.5 * (lev_g + lev_s)) > 0) & (m > 0)) | (sh > 0)
    low = cv2.morphologyEx(low.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)) | sh
    low &= cv2.dilate(sh, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * reach + 1, 2 * reach + 1)))
    n, lab = cv2.connectedComponents(low, connectivity=4)
    hit = np.unique(lab[sh > 0])
    return np.isin(lab, hit[hit > 0]).astype(np.uint8)


def detect_shadow(bgr, bg_bgr, gray, bg_gray, d, mask, pol, thr, floor: FloorLine) -> ShadowCheck:
    """Find the cast shadow inside a pile mask (``mask``, from :func:`calib.vision.segment.segment_pile`).

    ``bgr``/``bg_bgr``: the frame and its background model in colour (uint8 or float, BGR);
    ``gray``/``bg_gray``: the same in grey; ``d``: the contrast; ``pol``, ``thr``: the
    segmentation's polarity and threshold."""
    H, W = mask.shape
    zero = np.zeros((H, W), np.uint8)
    ys, xs = np.nonzero(mask)
    if ys.size == 0:
        return ShadowCheck(zero, None, 0.0, "no cue: empty mask")
    hm_px = float(ys.max() - ys.min() + 1)
    mg = int(0.6 * hm_px) + 8
    x0, x1 = max(int(xs.min()) - mg, 0), min(int(xs.max()) + mg + 1, W)
    y0, y1 = max(int(ys.min()) - mg, 0), min(int(ys.max()) + mg // 4 + 1, H)
    sl = (slice(y0, y1), slice(x0, x1))
    win = cue_window((H, W))
    m = mask[sl]
    core, ring, hm = _classes(m, d[sl], pol, thr, floor, x0, y0, win)
    if core.sum() < 30 or ring.sum() < 30:
        return ShadowCheck(zero, None, 0.0, "no cue: too few core or background pixels")
    if bgr.ndim != 3 or bg_bgr.ndim != 3:
        bgr, bg_bgr = np.dstack([gray] * 3), np.dstack([bg_gray] * 3)
    f = _features(bgr[sl], bg_bgr[sl], gray[sl], bg_gray[sl], d[sl], win)
    score, sep = _fisher(f, core, ring)
    full = np.zeros((H, W), np.float32)
    full[sl] = score
    if sep < MIN_SEPARATION:
        return ShadowCheck(zero, full, sep, f"no cue: grains and background not told apart by hue or texture "
                                            f"(separation {sep:.1f} < {MIN_SEPARATION})")
    r = max(2, int(round(win)))
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    sh = cv2.morphologyEx(((score < 0.5) & (m > 0)).astype(np.uint8), cv2.MORPH_OPEN, k)
    dark = False
    if sh.any():
        dark = _as_dark(*_levels(sh, pol * d[sl], core)[1:])
        sh = _sharpen(sh, m, pol * d[sl], core, r + 3)
    out = zero.copy()
    out[sl] = sh
    return ShadowCheck(out, full, sep, "applied" if sh.any() else "no shadow found", bool(dark and sh.any()))


def spare_tip(shadow: np.ndarray, pile: np.ndarray, floor: FloorLine) -> np.ndarray:
    """``shadow`` (uint8 mask) without the parts that sit on the tip of ``pile`` (the pile
    segmented with the shadow removed).

    A lamp above the pile throws its shadow downwards and sideways, so the shadow lies
    below the apex of the pile that casts it.  A removed part that touches the remaining
    pile and lies wholly in the top :data:`TIP_FRAC` of that pile's height is therefore
    the tip's own grains (a thin tip whose texture a codec's blocks erased), not shadow.
    Returns ``shadow`` itself when nothing is given back."""
    ys, xs = np.nonzero(pile)
    if ys.size == 0 or not shadow.any():
        return shadow
    v_pile = floor.to_floor_frame(xs.astype(np.float64), ys.astype(np.float64))[1]
    top = float(v_pile.max())
    n, lab = cv2.connectedComponents(shadow, connectivity=8)
    near_pile = cv2.dilate(pile.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    out = shadow
    for i in range(1, n):
        yy, xx = np.nonzero(lab == i)
        v = floor.to_floor_frame(xx.astype(np.float64), yy.astype(np.float64))[1]
        if v.min() >= (1.0 - TIP_FRAC) * top and near_pile[yy, xx].any():
            if out is shadow:
                out = shadow.copy()
            out[yy, xx] = 0
    return out

"""Pile segmentation.

The material is separated from the background by its *relative* contrast
``d = log((I + 1) / (B + 1))`` against a background model ``B``:

* video: ``B`` is the per-pixel temporal median of the first frames (empty
  floor), so uneven lighting and static shadows cancel exactly;
* still: ``B`` is a smooth illumination field estimated from the image itself
  by iterated normalised convolution (a Gaussian-weighted average of the
  pixels currently classed as background, material excluded), which follows
  lighting gradients and soft shadows.

Polarity (material darker or lighter than the background) is decided from the
band just above the floor: the sign with more strongly deviating pixels wins.
The signed contrast is thresholded at half the material's median contrast
(a 50 % level puts the boundary at the middle of a blurred edge), after Otsu
has separated material from background.  A 3x3 opening, 5x5 closing and hole
filling clean the mask; of the connected components the pile is the one with
the longest contact with the floor line (the hopper, the stream's top and rig
parts that do not touch the floor are discarded, and rig posts touch it only
over their narrow width).
"""

from __future__ import annotations

import cv2
import numpy as np

from calib.errors import NoPileError
from calib.vision.floor import FloorLine

__all__ = ["illumination_model", "contrast", "segment_pile", "to_gray"]


def to_gray(img: np.ndarray) -> np.ndarray:
    if img.ndim == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    return img


def _height_map(shape, floor: FloorLine, scale: float = 1.0) -> np.ndarray:
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    xx = (xx + 0.5) / scale - 0.5
    yy = (yy + 0.5) / scale - 0.5
    return ((floor.b * xx - (yy - floor.a)) / np.hypot(1.0, floor.b)).astype(np.float32)


def illumination_model(gray: np.ndarray, floor: FloorLine, iters: int = 4) -> np.ndarray:
    """Smooth background estimate of a still (full resolution float32)."""
    g = np.asarray(gray, np.float32)
    H, W = g.shape
    s = min(1.0, 256.0 / max(H, W))
    sw, sh = max(8, round(W * s)), max(8, round(H * s))
    small = cv2.resize(g, (sw, sh), interpolation=cv2.INTER_AREA)
    v = _height_map((sh, sw), floor, s)
    roi = (v > 1.0 / s).astype(np.float32)
    sig = 0.035 * max(sw, sh)
    # 1) robust cubic polynomial of (x, y) over the ROI (material = outliers)
    yy, xx = np.mgrid[0:sh, 0:sw].astype(np.float64)
    xn, yn = xx / sw - 0.5, yy / sh - 0.5
    terms = [np.ones_like(xn)]
    for deg in range(1, 4):
        for i in range(deg + 1):
            terms.append(xn ** (deg - i) * yn ** i)
    A = np.stack([t[roi > 0] for t in terms], 1)
    z = np.log(small[roi > 0].astype(np.float64) + 1)
    w = np.ones(len(z))
    for _ in range(8):
        coef = np.linalg.lstsq(A * w[:, None], z * w, rcond=None)[0]
        r = z - A @ coef
        sc = max(1.4826 * np.median(np.abs(r[w > 0])), 0.01)
        q = r / (3.0 * sc)
        w = np.where(np.abs(q) < 1, (1 - q * q), 0.0)
    poly = np.exp(sum(c * t for c, t in zip(coef, terms))) - 1
    d = np.log((small + 1) / (poly + 1))
    t = max(0.10, 3.0 * sc)
    # 2) normalised convolution of the background pixels (follows soft shadows)
    bg = poly.astype(np.float32)
    for _ in range(iters):
        cand = (np.abs(d) > t).astype(np.uint8)
        cand = cv2.dilate(cand, np.ones((5, 5), np.uint8))
        w2 = (roi * (1 - cand)).astype(np.float32)
        num = cv2.GaussianBlur(small * w2, (0, 0), sig)
        den = cv2.GaussianBlur(w2, (0, 0), sig)
        a = np.clip((den - 0.05) / 0.25, 0, 1)
        bg = a * (num / np.maximum(den, 1e-6)) + (1 - a) * poly
        d = np.log((small + 1) / (bg + 1))
    return cv2.resize(bg, (W, H), interpolation=cv2.INTER_LINEAR)


def contrast(gray: np.ndarray, background: np.ndarray, blur: float = 1.0) -> np.ndarray:
    g = np.asarray(gray, np.float32)
    d = np.log((g + 1.0) / (np.asarray(background, np.float32) + 1.0))
    if blur:
        d = cv2.GaussianBlur(d, (0, 0), blur)
    return d


def _otsu(x: np.ndarray) -> float:
    hi = float(np.percentile(x, 99.9))
    if hi <= 0:
        return 0.0
    q = np.clip(x / hi * 255, 0, 255).astype(np.uint8).reshape(-1, 1)
    t, _ = cv2.threshold(q, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return t / 255.0 * hi


def decide_polarity(d: np.ndarray, v: np.ndarray, band_px: float) -> int:
    """+1 if material is lighter than the background, -1 if darker."""
    band = (v > 2) & (v < band_px)
    x = d[band]
    if x.size == 0:
        raise NoPileError("no pile found: nothing above the floor line")
    t = 0.15
    neg = np.count_nonzero(x < -t)
    pos = np.count_nonzero(x > t)
    if neg == 0 and pos == 0:
        raise NoPileError("no pile found: no material contrasts with the background above the floor")
    return 1 if pos > neg else -1


def segment_pile(d: np.ndarray, floor: FloorLine, polarity: int | None = None,
                 min_contact_frac: float = 0.03, thresh: float | None = None,
                 exclude: np.ndarray | None = None):
    """Binary pile mask from a contrast image.  ``exclude``: pixels never material
    (the cast shadow found by :func:`calib.vision.shadow.detect_shadow`).

    Returns ``(mask_uint8, polarity, threshold)``; raises :class:`NoPileError`.
    """
    H, W = d.shape
    v = _height_map((H, W), floor)
    roi = v > -0.5
    if polarity is None:
        polarity = decide_polarity(d, v, band_px=0.1 * H)
    m = polarity * d
    x = m[roi & (m > 0)]
    if thresh is None:
        if x.size < 50:
            raise NoPileError("no pile found: no material contrasts with the background above the floor")
        xs = x[:: max(1, x.size // 200000)]
        t0 = max(_otsu(xs), 0.08)
        fg = xs[xs > t0]
        if fg.size < 50:
            raise NoPileError("no pile found: no material contrasts with the background above the floor")
        thresh = max(0.5 * float(np.median(fg)), 0.06)
    mask = ((m > thresh) & roi).astype(np.uint8)
    if exclude is not None:
        mask[exclude > 0] = 0
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    mask &= roi.astype(np.uint8)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n <= 1:
        raise NoPileError("no pile found: nothing segmented above the floor line")
    contact = (v > -0.5) & (v < 4.0)
    labs = lab[contact]
    xs_c = np.broadcast_to(np.arange(W), (H, W))[contact]
    best, best_len = 0, 0
    for k in range(1, n):
        sel = labs == k
        if not sel.any():
            continue
        ln = len(np.unique(xs_c[sel]))
        if ln > best_len:
            best, best_len = k, ln
    if best == 0 or best_len < max(8, min_contact_frac * W):
        raise NoPileError("no pile found: no material standing on the floor line")
    pile = _fill_holes((lab == best).astype(np.uint8), v)
    if exclude is not None:  # a shadow enclosed by pile and floor stays out
        pile[exclude > 0] = 0
    return pile, polarity, float(thresh)


def _fill_holes(pile: np.ndarray, v: np.ndarray, band_px: float = 1.5, max_open_frac: float = 0.5) -> np.ndarray:
    """Fill the pile's holes: those it encloses, and low ones that it encloses together with the
    floor line (the darkest part of a pile's base can fall below the threshold when a cast
    shadow darkens the background model there).  For the latter the band ``v < band_px`` along
    the floor is a barrier to the flood from outside (the toe meets the floor in it); such a
    hole is filled only when it is at most ``max_open_frac`` of the pile's height tall (the
    inside of a rig frame standing on the floor, joined to the pile, is not), and it is extended
    down through the band to the floor line."""
    ff = np.pad(pile, 1)
    closed = (1 - ff).astype(np.uint8)
    cv2.floodFill(closed, None, (0, 0), 0)
    inv = (1 - ff).astype(np.uint8)
    band = np.pad(v < band_px, 1, constant_values=False)
    inv[band] = 0
    cv2.floodFill(inv, None, (0, 0), 0)
    inv &= 1 - closed
    vv = np.pad(v, 1, constant_values=-1.0)
    top = float(vv[ff > 0].max()) if ff.any() else 0.0
    n, lab, st, _ = cv2.connectedComponentsWithStats(inv, connectivity=4)
    for k in range(1, n):
        sel = lab == k
        if float(vv[sel].max()) > max_open_frac * top:
            inv[sel] = 0
    k = np.zeros((2 * int(band_px + 2) + 1, 1), np.uint8)
    k[: k.shape[0] // 2 + 1] = 1  # dilate downwards only
    down = cv2.dilate(inv, k, anchor=(0, k.shape[0] // 2)) & band.astype(np.uint8)
    ff |= closed | inv | (down & (vv > -0.5))
    return ff[1:-1, 1:-1].copy()

"""Floor-line detection (the table edge the pile stands on).

Method
------
1. Work on a copy downsampled to at most 640 px, Gaussian-smoothed; take the
   vertical Sobel gradient.  In every column keep the 4 strongest local maxima
   of |dI/dy| as candidate edge points.
2. RANSAC for near-horizontal lines (|tilt| <= 15 deg) through the candidates;
   a line's score is the number of columns it explains.  Up to 5 distinct
   lines are extracted (inliers removed after each one).
   Edge polarity is ignored: the wall/table edge and the pile/table contact
   line are the same physical line and are fitted together.
3. The floor is the *lowest* line that spans at least 25 % of the image width
   (a rig cross-bar or hopper rim above it can be longer, but they are higher
   in the frame).
4. Refinement at full resolution: in every column supported by the line, the
   sub-pixel (parabolic) peak of the gradient within a few pixels of the line;
   a Huber-weighted least-squares fit gives ``y = a + b x``.

The floor's angle ``atan(b)`` is the camera roll; the flank angles are measured
relative to this line, which removes camera tilt.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from calib.errors import FloorNotFoundError

__all__ = ["FloorLine", "EdgeLine", "detect_floor", "detect_lines"]


@dataclass
class FloorLine:
    """The floor line ``y = a + b x`` in the image and the map from image pixels
    to the floor frame (u along the floor, v height above it).

    Without ``T`` the floor frame is the image rotated by the floor's tilt.  With
    ``T`` (a 3x3 homography, ``[u, v, 1] ~ T [x, y, 1]``, set by
    :func:`calib.vision.perspective.rectify`) it also removes the camera's perspective.
    """

    a: float  # y intercept at x = 0 (full-resolution pixels)
    b: float  # slope dy/dx
    n_support: int = 0
    T: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def tilt_deg(self) -> float:
        return float(np.degrees(np.arctan(self.b)))

    def y_at(self, x):
        return self.a + self.b * np.asarray(x, float)

    def with_frame(self, T) -> "FloorLine":
        """The same floor line with the image -> floor-frame homography ``T``."""
        return FloorLine(self.a, self.b, self.n_support, None if T is None else np.asarray(T, float))

    def to_floor_frame(self, x, y):
        """(u along the floor, v = height above the floor, positive upward)."""
        x = np.asarray(x, float)
        if self.T is not None:
            return _apply_h(self.T, x, np.asarray(y, float))
        n = np.hypot(1.0, self.b)
        dy = np.asarray(y, float) - self.a
        u = (x + self.b * dy) / n
        v = (self.b * x - dy) / n
        return u, v

    def from_floor_frame(self, u, v):
        u = np.asarray(u, float)
        v = np.asarray(v, float)
        if self.T is not None:
            return _apply_h(np.linalg.inv(self.T), u, v)
        n = np.hypot(1.0, self.b)
        x = (u + self.b * v) / n
        y = self.a + (self.b * u - v) / n
        return x, y


def _apply_h(M, x, y):
    w = M[2, 0] * x + M[2, 1] * y + M[2, 2]
    return (M[0, 0] * x + M[0, 1] * y + M[0, 2]) / w, (M[1, 0] * x + M[1, 1] * y + M[1, 2]) / w


def _ransac_lines(px, py, sg, width, rng, max_lines=5, tol=1.5, iters=500):
    lines = []
    alive = np.ones(len(px), bool)
    tmax = np.tan(np.radians(15))
    for _ in range(max_lines):
        idx = np.flatnonzero(alive)
        if len(idx) < 10:
            break
        i1 = rng.choice(idx, iters)
        i2 = rng.choice(idx, iters)
        # all hypotheses at once (same result as testing them one by one: the first
        # hypothesis with the largest number of distinct supporting columns wins)
        dx = px[i2] - px[i1]
        ok = np.abs(dx) >= width / 6
        s = np.where(ok, (py[i2] - py[i1]) / np.where(ok, dx, 1.0), np.inf)
        ok &= np.abs(s) <= tmax
        best = None
        if ok.any():
            h = np.flatnonzero(ok)
            order = np.argsort(px[idx], kind="stable")
            ids = idx[order]
            pxs, pys = px[ids], py[ids]
            starts = np.flatnonzero(np.r_[True, pxs[1:] != pxs[:-1]])
            scores = np.empty(len(h), int)
            for c0 in range(0, len(h), 128):  # chunks bound the memory
                hh = h[c0 : c0 + 128]
                r = np.abs(pys[None, :] - (py[i1[hh], None] + s[hh, None] * (pxs[None, :] - px[i1[hh], None])))
                inl = r < tol
                scores[c0 : c0 + 128] = np.logical_or.reduceat(inl, starts, axis=1).sum(1)
            k = int(np.argmax(scores))
            a, sk = i1[h[k]], s[h[k]]
            r = np.abs(py[idx] - (py[a] + sk * (px[idx] - px[a])))
            best = (int(scores[k]), idx[r < tol])
        if best is None or best[0] < 8:
            break
        score, inl = best
        A = np.c_[np.ones(len(inl)), px[inl]]
        coef = np.linalg.lstsq(A, py[inl], rcond=None)[0]
        lines.append((score, coef[0], coef[1], sg[inl[0]], px[inl]))
        # remove everything near this line (both polarities)
        r = np.abs(py - (coef[0] + coef[1] * px))
        alive &= r > 2 * tol
    return lines


def _edge_candidates(g: np.ndarray, exclude: np.ndarray | None = None, max_side: float = 640.0):
    """Candidate edge points of near-horizontal edges on a <= ``max_side`` px copy:
    the 4 strongest local maxima of |dI/dy| per column.  Returns
    ``(s, px, py, sg, w)``: scale factor, column and row of each candidate (small
    image), sign of the gradient, small-image width."""
    H, W = g.shape
    s = min(1.0, max_side / max(H, W))
    small = cv2.resize(g, (max(1, round(W * s)), max(1, round(H * s))), interpolation=cv2.INTER_AREA) if s < 1 else g
    small = cv2.GaussianBlur(small, (0, 0), 1.2)
    gy = cv2.Sobel(small, cv2.CV_32F, 0, 1, ksize=3)
    a = np.abs(gy)
    h, w = a.shape
    thr = max(8.0, 4.0 * float(np.median(a)))
    pk = np.zeros_like(a, bool)
    pk[1:-1] = (a[1:-1] >= a[:-2]) & (a[1:-1] > a[2:]) & (a[1:-1] > thr)
    pk[: max(2, h // 50)] = False
    if exclude is not None:
        ex = cv2.resize(np.asarray(exclude, np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
        pk &= ~ex
    am = np.where(pk, a, 0)
    k = 4
    top = np.argpartition(-am, k, axis=0)[:k]  # rows of the k strongest per column
    cols = np.broadcast_to(np.arange(w), top.shape)
    val = am[top, cols]
    ok = val > 0
    py = top[ok].astype(float)
    px = cols[ok].astype(float)
    sg = np.sign(gy[top[ok], cols[ok]])
    return s, px, py, sg, w


def _refine_line(g: np.ndarray, gf: np.ndarray, a0: float, b0: float, xs: np.ndarray, s: float):
    """Full-resolution refinement of a coarse line ``y = a0/s + b0 x`` supported by
    the small-image columns ``xs``: parabolic sub-pixel gradient peak per column
    near the line, Huber-weighted least squares.  ``gf`` is ``g`` blurred (sigma 1).
    Returns ``(a, b, X)`` (X: the full-resolution columns used) or a reason string."""
    H, W = g.shape
    a_full, b_full = a0 / s, b0
    xs_full = np.unique(np.clip(np.round(np.repeat(xs / s, int(np.ceil(1 / s))) + np.tile(np.arange(int(np.ceil(1 / s))), len(xs))), 0, W - 1).astype(int))
    rad = int(np.ceil(2.0 / s)) + 2
    yc = np.round(a_full + b_full * xs_full).astype(int)
    offs = np.arange(-rad, rad + 1)
    rows = yc[:, None] + offs[None, :]
    valid = (rows >= 1).all(1) & (rows < H - 1).all(1)
    xs_full, rows, yc = xs_full[valid], rows[valid], yc[valid]
    if len(xs_full) < 10:
        return "edge too close to the image border"
    gyf = np.abs(gf[rows + 1, xs_full[:, None]] - gf[rows - 1, xs_full[:, None]]) * 0.5
    j = np.argmax(gyf, axis=1)
    j = np.clip(j, 1, len(offs) - 2)
    ii = np.arange(len(j))
    y0, y1, y2 = gyf[ii, j - 1], gyf[ii, j], gyf[ii, j + 1]
    den = y0 - 2 * y1 + y2
    d = np.where(np.abs(den) > 1e-9, 0.5 * (y0 - y2) / np.where(den == 0, 1, den), 0.0)
    good = (y1 > 0.5 * np.median(y1)) & (np.abs(d) <= 1)
    X = xs_full[good].astype(float)
    Y = rows[ii, j][good] + d[good]
    if len(X) < 10:
        return "edge too weak at full resolution"
    coef = huber_line(X, Y, iters=8, min_scale_px=0.1)
    return float(coef[0]), float(coef[1]), X


def huber_line(t, y, iters=6, min_scale_px=0.05):
    """Huber-weighted (IRLS) straight-line fit y = c0 + c1 t; returns (c0, c1).

    The residual scale is 1.4826 x the median absolute residual, floored at ``min_scale_px``."""
    w = np.ones(len(t))
    coef = np.zeros(2)
    for _ in range(iters):
        A = np.c_[np.ones(len(t)), t] * w[:, None]
        coef = np.linalg.lstsq(A, y * w, rcond=None)[0]
        r = y - (coef[0] + coef[1] * t)
        sc = max(1.4826 * np.median(np.abs(r)), min_scale_px)
        z = np.abs(r) / (1.345 * sc)
        w = np.sqrt(np.where(z <= 1, 1.0, 1.0 / np.maximum(z, 1e-9)))
    return coef


@dataclass
class EdgeLine:
    """A straight edge ``y = a + b x`` supported over columns ``x0..x1``
    (full-resolution pixels; for a search on the transposed image read
    ``x = a + b y`` over rows ``x0..x1``)."""

    a: float
    b: float
    x0: float
    x1: float
    n_support: int


def detect_lines(gray: np.ndarray, max_lines: int = 8, exclude: np.ndarray | None = None,
                 seed: int = 0, max_side: float = 640.0, iters: int = 500) -> list:
    """All near-horizontal (|tilt| <= 15 deg) straight edges found by the floor
    detector's RANSAC, each refined at full resolution (:class:`EdgeLine`).
    Pixels where ``exclude`` is non-zero give no candidates.  Pass the transposed
    image to find near-vertical edges."""
    g = np.asarray(gray, np.float32)
    s, px, py, sg, w = _edge_candidates(g, exclude, max_side)
    if len(px) < 10:
        return []
    lines = _ransac_lines(px, py, sg, w, np.random.default_rng(seed), max_lines=max_lines, iters=iters)
    gf = cv2.GaussianBlur(g, (0, 0), 1.0)
    out = []
    for score, a0, b0, _, xs in lines:
        r = _refine_line(g, gf, a0, b0, xs, s)
        if isinstance(r, str):
            continue
        a, b, X = r
        out.append(EdgeLine(a, b, float(X.min()), float(X.max()), int(len(X))))
    return out


def detect_floor(gray: np.ndarray, seed: int = 0) -> FloorLine:
    """Detect the floor line in a grey image (uint8 or float)."""
    g = np.asarray(gray, np.float32)
    s, px, py, sg, w = _edge_candidates(g)
    if len(px) < 10:
        raise FloorNotFoundError("no floor line found: the image has no horizontal edge")
    rng = np.random.default_rng(seed)
    lines = _ransac_lines(px, py, sg, w, rng)
    cand = [L for L in lines if L[0] >= 0.25 * w]
    if not cand:
        raise FloorNotFoundError("no floor line found: no horizontal edge spans 25% of the image width")
    # lowest line = largest y at the image centre
    score, a0, b0, sgn, xs = max(cand, key=lambda L: L[1] + L[2] * w / 2)
    # full-resolution refinement
    gf = cv2.GaussianBlur(g, (0, 0), 1.0)
    r = _refine_line(g, gf, a0, b0, xs, s)
    if isinstance(r, str):
        raise FloorNotFoundError(f"no floor line found: {r}")
    a, b, X = r
    return FloorLine(a, b, int(len(X)))

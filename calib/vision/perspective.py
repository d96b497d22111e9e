"""Perspective (keystone) correction from the scene's own straight edges.

Why
---
The flank angle is measured in the plane of the pile's silhouette (the vertical
plane through the pile axis facing the camera).  A pinhole camera images that
plane by a homography.  The floor line removes the camera's roll, but a camera
that is also pitched or yawed relative to the plane (a few degrees is usual on
a tripod) makes lines that are parallel in the scene converge in the image
(keystone); the angle between a flank and the floor is then biased, by up to
~1.4 deg for a 3 % corner shift in a portrait frame.  A single floor line
cannot reveal it.

Method (affine rectification from two vanishing points; Hartley & Zisserman,
*Multiple View Geometry*, 2nd ed., sec. 2.7.2 and 8.6)
---------------------------------------------------------------------------
1. **Reference edges.**  The floor detector's RANSAC + sub-pixel refinement
   (:func:`calib.vision.floor.detect_lines`) finds the long straight edges of the
   frame, excluding the pile (its dilated mask):

   * *verticals* -- edges within ``MAX_DEV_DEG`` of the floor's normal, at
     least ``MIN_VERT_SPAN`` of the height above the floor long: rig posts,
     the walls of a cylindrical hopper, door or wall edges;
   * *horizontals* -- edges within ``MAX_DEV_DEG`` of the floor direction,
     at least ``MIN_HORIZ_LEN`` of the frame width long, at least
     ``MIN_HORIZ_SEP`` of the frame height above the floor: rig cross-bar,
     hopper rim, shelf edges; the floor line itself always belongs to them.

   Assumption: these edges are truly vertical (plumb) and horizontal and run
   parallel to the silhouette plane (a rig that faces the camera).  Vanishing
   points are properties of 3-D directions, so edges at any depth count.
2. **Vanishing points.**  For each family the point ``v`` minimising
   ``sum_i w_i (l_i . v)^2`` (normalised homogeneous lines ``l_i``, weights
   = edge length; coordinates centred and scaled, Hartley normalisation); the
   floor line has 10x the weight of the other horizontals (it is the reference
   of the whole measurement).  With three or more edges the worst edge is
   dropped while its direction misses the vanishing point by more than
   ``OUTLIER_DEG``.  The vertical vanishing point needs at least two edges
   whose positions differ by ``MIN_VERT_SEP`` of the width (else it is taken at
   infinity along the floor normal: no pitch); the horizontal one needs one
   horizontal besides the floor (else at infinity along the floor: no yaw).
3. **Projective part.**  The vanishing line ``l = v_vert x v_horiz`` is the
   image of the silhouette plane's line at infinity.  The homography
   ``Hp(x) = c + (x - c) / (1 + l'.(x - c))`` (``l'`` = ``l`` scaled so that
   ``l'.(x - c) + 1 = 0`` on it) sends it back to infinity: afterwards the
   verticals are parallel and so are the horizontals.  ``Hp`` has a unit
   Jacobian at ``c``, the principal point, taken as the frame centre: for a
   pinhole camera with square pixels turned by small angles the true
   rectification is isotropic there (to second order), so this choice fixes
   the remaining aspect ratio physically.  (A keystone whose isotropic point is
   elsewhere -- a cropped frame, or an arbitrary corner-shift warp -- leaves an
   aspect error of first order in the corner shift.)
4. **Affine part.**  The floor frame is spanned by the rectified floor
   direction ``e`` (u axis) and the rectified vertical direction ``d``
   (v axis, the length-weighted mean direction of the rectified vertical
   edges, or the floor normal when there are none): this removes the shear
   left by step 3.  Unit lengths along ``e`` and ``d`` (square pixels: for a
   camera turned by ``theta`` the aspect error left is of order
   ``theta^2/2``; 0.04 deg on a flank for pitch 5 deg, yaw 4 deg, roll 3 deg).
   The origin is the floor point under the pile, and the frame is scaled
   uniformly so that one unit is one image pixel there (angles unchanged,
   pile sizes stay in image pixels at the pile).
5. **Sanity.**  The correction is refused (the plain floor frame is kept,
   ``status`` says why) when the vanishing line comes closer to the frame than
   ``1 / MAX_KEYSTONE`` of its size (i.e. the implied scale change across the
   frame exceeds ``MAX_KEYSTONE``), or when the rectified verticals are more
   than ``MAX_DEV_DEG`` off the floor normal.

Without any reference edge besides the floor nothing is changed (bit-identical
to the uncorrected pipeline).  A marker of known shape is not used: a small
ArUco marker far from the pile extrapolates its corner noise (tried, rejected;
see ``studies/vision_accuracy/README.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.vision.floor import FloorLine, detect_lines

__all__ = ["Rectification", "rectify"]

MAX_DEV_DEG = 8.0
MIN_VERT_SPAN = 0.25
MIN_HORIZ_LEN = 0.15
MIN_HORIZ_SEP = 0.25
MIN_VERT_SEP = 0.30
OUTLIER_DEG = 0.5
MAX_KEYSTONE = 0.25
FLOOR_WEIGHT = 10.0


@dataclass
class Rectification:
    floor: FloorLine  # the floor line carrying the image -> floor-frame map
    status: str  # "vertical+horizontal", "vertical", "horizontal", "none: ..." or "refused: ..."
    n_vertical: int
    n_horizontal: int  # besides the floor
    keystone: float  # max |relative scale change| across the frame implied by the correction
    vertical_edges: list  # [(x0, y0, x1, y1)] image pixels, used edges
    horizontal_edges: list

    @property
    def applied(self) -> bool:
        return self.floor.T is not None


def _seg_h(L):  # EdgeLine y = a + b x over x0..x1
    return np.array([L.x0, L.a + L.b * L.x0]), np.array([L.x1, L.a + L.b * L.x1])


def _seg_v(L):  # EdgeLine of the transposed image: x = a + b y over rows x0..x1
    return np.array([L.a + L.b * L.x0, L.x0]), np.array([L.a + L.b * L.x1, L.x1])


def _angle_between(d1, d2):
    c = abs(d1[0] * d2[1] - d1[1] * d2[0])
    return np.degrees(np.arctan2(c, abs(d1 @ d2)))


def _vanishing_point(segs, weights, c, S, protect_first=False):
    """Least-squares vanishing point (pixel homogeneous coordinates) of the
    segments [(p, q)], dropping the worst segment while it misses the point by
    more than OUTLIER_DEG (three segments or more; the first one is never
    dropped when ``protect_first``).  Returns ``(v, kept_indices)``."""
    N_inv = np.array([[S, 0, c[0]], [0, S, c[1]], [0, 0, 1.0]])
    keep = list(range(len(segs)))
    while True:
        L = []
        for i in keep:
            p, q = (segs[i][0] - c) / S, (segs[i][1] - c) / S
            ln = np.cross(np.r_[p, 1.0], np.r_[q, 1.0])
            L.append(ln / np.hypot(ln[0], ln[1]))
        A = np.array(L) * np.sqrt(np.array([weights[i] for i in keep]))[:, None]
        v = np.linalg.svd(A)[2][-1]
        if len(keep) <= 2:
            return N_inv @ v, keep
        res = []
        for i in keep:
            p, q = (segs[i][0] - c) / S, (segs[i][1] - c) / S
            to_v = v[:2] - 0.5 * (p + q) * v[2]  # from the midpoint towards v (also at infinity)
            res.append(-1.0 if (protect_first and i == 0) else _angle_between(q - p, to_v))
        j = int(np.argmax(res))
        if res[j] <= OUTLIER_DEG:
            return N_inv @ v, keep
        keep.pop(j)


def _reference_edges(g, floor, e0, n0, exclude, height):
    """Step 1: the floor and the long near-horizontal edges above it (``hsegs``, weights
    ``hw``), and the long near-vertical edges standing on it (``vsegs``, ``vw``)."""
    H, W = g.shape
    hsegs = [(np.array([0.0, floor.y_at(0.0)]), np.array([W - 1.0, floor.y_at(W - 1.0)]))]
    hw = [FLOOR_WEIGHT * W]
    for L in detect_lines(g, max_lines=6, exclude=exclude, max_side=480, iters=300):
        p, q = _seg_h(L)
        if L.n_support < MIN_HORIZ_LEN * W or _angle_between(q - p, e0) > MAX_DEV_DEG:
            continue
        if min(height(p), height(q)) < MIN_HORIZ_SEP * H:
            continue
        hsegs.append((p, q))
        hw.append(float(np.hypot(*(q - p))))
    vsegs, vw = [], []
    ex_t = None if exclude is None else np.ascontiguousarray(exclude.T)
    for L in detect_lines(np.ascontiguousarray(g.T), max_lines=6, exclude=ex_t, max_side=480, iters=300):
        p, q = _seg_v(L)  # p: top end (smaller row)
        top = max(height(p), height(q))
        h_floor = max(floor.y_at(0.5 * (p[0] + q[0])), 1.0)  # height of the floor below the image top at the edge
        if L.n_support < MIN_VERT_SPAN * h_floor or _angle_between(q - p, n0) > MAX_DEV_DEG:
            continue
        if top <= 0 or min(height(p), height(q)) < -0.02 * H:  # must stand above the floor
            continue
        vsegs.append((p, q))
        vw.append(float(np.hypot(*(q - p))))
    return hsegs, hw, vsegs, vw


def _vanishing_points(hsegs, hw, vsegs, vw, e0, n0, c, S, W):
    """Step 2: the vertical and horizontal vanishing points (pixel homogeneous coordinates;
    the floor's own directions when too few edges agree) and the edges that made them."""
    v_vert = np.r_[n0, 0.0]
    n_vert = 0
    used_v = []
    if len(vsegs) >= 2:
        v, keep = _vanishing_point(vsegs, vw, c, S)
        xm = [0.5 * (vsegs[i][0][0] + vsegs[i][1][0]) for i in keep]
        if len(keep) >= 2 and max(xm) - min(xm) >= MIN_VERT_SEP * W:
            v_vert = v
            n_vert = len(keep)
            used_v = [vsegs[i] for i in keep]
    v_hor = np.r_[e0, 0.0]
    n_hor = 0
    used_h = []
    if len(hsegs) >= 2:
        v, keep = _vanishing_point(hsegs, hw, c, S, protect_first=True)
        if len(keep) >= 2:
            v_hor = v
            n_hor = len(keep) - 1
            used_h = [hsegs[i] for i in keep[1:]]
    return v_vert, n_vert, used_v, v_hor, n_hor, used_h


def rectify(gray: np.ndarray, floor: FloorLine, mask: np.ndarray | None = None) -> Rectification:
    """Estimate the perspective correction; returns a :class:`Rectification`
    whose ``floor`` maps image pixels to the corrected floor frame (or is the
    plain floor line when no correction is possible)."""
    g = np.asarray(gray, np.float32)
    H, W = g.shape
    exclude = None
    ref_x = 0.5 * W
    if mask is not None and np.any(mask):
        k = max(3, int(0.02 * max(H, W)) | 1)
        exclude = cv2.dilate(np.asarray(mask, np.uint8), np.ones((k, k), np.uint8))
        ys, xs = np.nonzero(mask)
        ref_x = float(xs.mean())
    e0 = np.array([1.0, floor.b]) / np.hypot(1.0, floor.b)  # floor direction (image, +x)
    n0 = np.array([e0[1], -e0[0]])  # floor normal, pointing up (image y points down)

    def height(p):  # height above the floor line, px
        return (floor.y_at(p[0]) - p[1]) * e0[0]

    hsegs, hw, vsegs, vw = _reference_edges(g, floor, e0, n0, exclude, height)

    c = np.array([0.5 * W, 0.5 * H])
    S = 0.5 * max(W, H)
    v_vert, n_vert, used_v, v_hor, n_hor, used_h = _vanishing_points(hsegs, hw, vsegs, vw, e0, n0, c, S, W)
    if n_vert == 0 and n_hor == 0:
        return Rectification(floor, "none: no vertical or horizontal reference edge besides the floor",
                             0, 0, 0.0, [], [])
    status = "+".join(s for s, n in (("vertical", n_vert), ("horizontal", n_hor)) if n)

    # ---- 3. projective part, isotropic at the principal point (taken as the frame centre)
    lv = np.cross(v_vert, v_hor)
    cr = lv[0] * c[0] + lv[1] * c[1] + lv[2]
    corners = np.array([[0, 0], [W - 1, 0], [W - 1, H - 1], [0, H - 1]], float)
    if abs(cr) < 1e-12 * np.hypot(lv[0], lv[1]):
        return Rectification(floor, "refused: vanishing line through the frame centre", n_vert, n_hor, np.inf, [], [])
    lp = lv[:2] / cr
    keystone = float(np.max(np.abs((corners - c) @ lp)))
    if keystone > MAX_KEYSTONE:
        return Rectification(floor, f"refused: implied keystone {keystone:.2f} > {MAX_KEYSTONE}",
                             n_vert, n_hor, keystone, [], [])
    Tc = np.array([[1, 0, c[0]], [0, 1, c[1]], [0, 0, 1.0]])
    Tci = np.array([[1, 0, -c[0]], [0, 1, -c[1]], [0, 0, 1.0]])
    Hp = Tc @ np.array([[1, 0, 0], [0, 1, 0], [lp[0], lp[1], 1.0]]) @ Tci

    def hp(p):
        q = Hp @ np.r_[p, 1.0]
        return q[:2] / q[2]

    # ---- 4. affine part: u along the rectified floor, v along the rectified vertical
    f0, f1 = hp(np.array([0.0, floor.y_at(0.0)])), hp(np.array([W - 1.0, floor.y_at(W - 1.0)]))
    e = (f1 - f0) / np.hypot(*(f1 - f0))
    up = np.array([e[1], -e[0]])
    if used_v:
        ds, ws = [], []
        for (p, q) in used_v:
            d = hp(p) - hp(q)
            d /= np.hypot(*d)
            ds.append(d if d @ up > 0 else -d)
            ws.append(np.hypot(*(q - p)))
        dv = np.average(np.array(ds), axis=0, weights=ws)
        dv /= np.hypot(*dv)
    else:
        dv = up
    if _angle_between(dv, up) > MAX_DEV_DEG:
        return Rectification(floor, "refused: rectified verticals far from the floor normal",
                             n_vert, n_hor, keystone, [], [])
    # u, v with unit lengths along e and dv, origin at the floor point under the pile,
    # scaled so that one unit is one image pixel there (uniform: angles unchanged)
    r = np.array([ref_x, floor.y_at(ref_x)])
    w_r = 1.0 + lp @ (r - c)  # Hp's Jacobian at r is (I - (r - c) lp^T / w_r) / w_r, det 1 / w_r^3
    Bi = np.linalg.inv(np.c_[e, dv]) * abs(w_r) ** 1.5
    A = np.eye(3)
    A[:2, :2] = Bi
    A[:2, 2] = -Bi @ hp(r)
    T = A @ Hp
    flat = lambda segs: [tuple(float(x) for x in (*p, *q)) for p, q in segs]  # noqa: E731
    return Rectification(floor.with_frame(T), status, n_vert, n_hor, keystone, flat(used_v), flat(used_h))

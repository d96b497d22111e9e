"""Metric scale: explicit ``px_per_m``, an ArUco marker of known side, or the
known outer width of the hopper's top rim (``--object-width-m``).

The angle of repose needs no scale; heights and widths in metres do.
A marker is searched for only when its side length is given (a marker of
unknown size gives no scale; no default size is assumed).

Hopper rim (:func:`hopper_rim_width_px`)
----------------------------------------
The object is the hopper hanging above the pile, and its width is the
distance, at the height of its top edge, between the straight lines of its two
outer side walls (a conical or a cylindrical hopper; for a round rim seen from
slightly above this is its diameter, at the depth of the pile's axis).  Found
and measured in the perspective-corrected floor frame (so the rim, near the
top of the frame, and the pile are on one scale), resampled upright at one
unit per image pixel at the pile:

1. above the apex, the first object with a sharp outline contrasting with the
   wall (the contrast against the still-image illumination model, in which
   the hopper is not background), on the apex column or on the nearest
   column that has one (apex beside the outlet); a soft shadow edge does not
   qualify;
2. its region: contrast beyond half its level, an opening (cuts hanger rods),
   a horizontal closing (bridges highlights and seams), cut above the first
   drop below 0.6 of the level going up the hopper's axis (a cross-bar a few
   pixels above the rim), holes filled;
3. the top edge: median of the sub-pixel 50 % crossings (wall level to the
   hopper's level) over the central half of the rim;
4. the side walls: in the rows 10-40 % of the hopper's height below the rim,
   the first falling edge outward from the axis beyond which the contrast
   stays low for ``max(12 px, 4 % of the width)`` (inner highlights are
   narrower), its sub-pixel 50 % crossing between local plateaus; a Huber
   straight-line fit of each wall, evaluated at the top edge;
5. checks: the rim must be wider than the hopper's bottom and contain its axis.

Each failure is a :class:`ScaleNotFoundError` naming ``--object-width-m``.
"""

from __future__ import annotations

import cv2
import numpy as np

from calib.errors import ScaleNotFoundError
from calib.vision.floor import huber_line

__all__ = ["aruco_px_per_m", "resolve_scale", "check_scale_args", "hopper_rim_width_px"]


def aruco_px_per_m(gray: np.ndarray, marker_size_m: float, dictionary: str = "DICT_4X4_50"):
    """Mean side length of the detected markers (px) / marker side (m), or None."""
    if not hasattr(cv2.aruco, dictionary):
        raise ScaleNotFoundError(f"unknown ArUco dictionary: {dictionary}")
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    det = cv2.aruco.ArucoDetector(d, cv2.aruco.DetectorParameters())
    corners, ids, _ = det.detectMarkers(np.ascontiguousarray(gray))
    if ids is None or len(ids) == 0:
        return None
    sides = []
    for c in corners:
        c = c.reshape(4, 2)
        sides.extend(np.hypot(*(c - np.roll(c, -1, 0)).T))
    # detected corners sit on the centres of the outer corner pixels: +1 px
    return (float(np.mean(sides)) + 1.0) / marker_size_m


def check_scale_args(px_per_m=None, marker_size_m=None, object_width_m=None) -> None:
    """Reject invalid scale parameters before any measurement work (one-line errors)."""
    for name, v in (("--px-per-m", px_per_m), ("--marker-size-m", marker_size_m), ("--object-width-m", object_width_m)):
        if v is not None and not (np.isfinite(v) and v > 0):
            raise ScaleNotFoundError(f"invalid {name} value: {v}")


def resolve_scale(gray, px_per_m=None, marker_size_m=None, dictionary="DICT_4X4_50", require=False,
                  object_width_m=None, object_width_px=None):
    """Returns ``(px_per_m or None, source)``; raises ScaleNotFoundError.

    Precedence: ``px_per_m`` ("user"), then ``marker_size_m`` ("aruco"), then
    ``object_width_m`` ("hopper_rim"): ``object_width_px`` is then a callable
    returning the hopper rim's measured width in pixels (it raises
    :class:`ScaleNotFoundError` when the rim cannot be found)."""
    if px_per_m is not None:
        if not (np.isfinite(px_per_m) and px_per_m > 0):
            raise ScaleNotFoundError(f"invalid --px-per-m value: {px_per_m}")
        return float(px_per_m), "user"
    if marker_size_m is not None:
        if not (np.isfinite(marker_size_m) and marker_size_m > 0):
            raise ScaleNotFoundError(f"invalid marker size: {marker_size_m}")
        s = aruco_px_per_m(gray, marker_size_m, dictionary)
        if s is None:
            raise ScaleNotFoundError(f"scale not found: no ArUco marker ({dictionary}) detected in the frame")
        return s, "aruco"
    if object_width_m is not None:
        if not (np.isfinite(object_width_m) and object_width_m > 0):
            raise ScaleNotFoundError(f"invalid --object-width-m value: {object_width_m}")
        if object_width_px is None:
            raise ScaleNotFoundError("scale not found (--object-width-m): no hopper measurement available")
        return float(object_width_px()) / float(object_width_m), "hopper_rim"
    if require:
        raise ScaleNotFoundError("scale required but none available: give --px-per-m, --marker-size-m "
                                 "or --object-width-m")
    return None, None



# ----------------------------------------------------------------------------
# scale from a known object width: the hopper's top rim
# ----------------------------------------------------------------------------


def _crossing(prof: np.ndarray, lo: float | None = None, n_plateau: int = 3):
    """Sub-pixel position of the 50 % crossing between the outside level ``lo``
    (default: the plateau at the start of the profile) and the inside plateau at
    its end, in a 1-D profile rising from outside to inside; None if it does not rise."""
    if lo is None:
        lo = float(np.median(prof[:n_plateau]))
    hi = float(np.median(prof[-n_plateau:]))
    if hi - lo <= 0:
        return None
    lev = 0.5 * (lo + hi)
    above = prof >= lev
    if not above.any() or above[0]:
        return None
    j = int(np.argmax(above))
    a, b = prof[j - 1], prof[j]
    return (j - 1) + (lev - a) / (b - a) if b != a else j - 0.5


def _upright_above_apex(contrast_img, floor, apex_u: float, apex_v: float, what: str):
    """Step 0: the frame above the apex resampled upright in the floor frame (1 unit = 1 px at
    the pile): ``(R, valid, jc)``, jc the apex column."""
    d = np.asarray(contrast_img, np.float32)
    H, W = d.shape
    # 0. upright resampling of the frame above the apex in the floor frame (1 unit = 1 px at the pile)
    cu, cv = floor.to_floor_frame(np.array([0, W - 1, W - 1, 0.0]), np.array([0, 0, H - 1, H - 1.0]))
    v_top = float(np.max(cv))
    u_lo, u_hi = float(np.min(cu)), float(np.max(cu))
    v0 = apex_v + 3.0
    if v_top - v0 < 10:
        raise ScaleNotFoundError(f"{what}: no room above the pile for a hopper")
    UU, VV = np.meshgrid(np.arange(u_lo, u_hi, 1.0), np.arange(v_top, v0, -1.0))
    X, Y = floor.from_floor_frame(UU, VV)
    R = cv2.remap(d, X.astype(np.float32), Y.astype(np.float32), cv2.INTER_LINEAR,
                  borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
    valid = np.isfinite(R)
    R = np.where(valid, R, 0.0).astype(np.float32)
    nv, nu = R.shape
    jc = int(round(apex_u - u_lo))
    if not (3 <= jc < nu - 3):
        raise ScaleNotFoundError(f"{what}: the pile's axis is at the frame border")
    return R, valid, jc


def _first_run(R, j):
    """The first sharp-edged run contrasting with the wall above the apex on column ``j``:
    ``(row index from the apex upward or None, the column's profile upward)``."""
    ax = np.median(R[:, max(j - 2, 0) : j + 3], axis=1)[::-1]  # from the apex upward
    noise = 1.4826 * float(np.median(np.abs(np.diff(ax)))) + 1e-6
    strong = np.abs(ax) > max(0.12, 8.0 * noise)
    for i in range(4, len(strong) - 5):
        if strong[i : i + 5].all() and not strong[i - 1]:
            if abs(ax[i + 2] - ax[i - 3]) >= 0.6 * abs(ax[i + 2]):  # risen within ~5 px: a sharp edge
                return i, ax
    return None, ax


def _hopper_column(R, jc: int, what: str):
    """Step 1: the hopper above the apex, on the apex column or, if none there (asymmetric
    pile, apex off the outlet), on the nearest column that has one (a soft shadow edge does
    not qualify): ``(R with the hopper positive, run, jc, level)``."""
    nu = R.shape[1]
    run = None
    for dj in sorted(range(-int(0.25 * nu), int(0.25 * nu) + 1, 4), key=abs):
        if 3 <= jc + dj < nu - 3:
            run, axis = _first_run(R, jc + dj)
            if run is not None:
                jc += dj
                break
    if run is None:
        raise ScaleNotFoundError(f"{what}: no hopper found above the pile (nothing with a sharp outline above it)")
    seg = axis[run : run + 40]
    pol = 1.0 if np.median(seg) > 0 else -1.0
    R = pol * R
    level = float(np.percentile(pol * seg, 90))  # the hopper's plateau (inner highlights are weaker)
    return R, run, jc, level


def _hopper_region(R, valid, run: int, jc: int, level: float, what: str):
    """Step 2: the hopper's region (contrast above half its level; an opening >= 7 px cuts thin
    hanger rods, a horizontal closing bridges inner highlights and seams), re-centred on its
    own axis and cut at the rim: ``(comp, top, bot, jh)``."""
    nv, nu = R.shape
    B = (R > 0.5 * level).astype(np.uint8)
    ko = max(7, int(0.01 * max(nu, nv)) | 1)
    B = cv2.morphologyEx(B, cv2.MORPH_OPEN, np.ones((ko, ko), np.uint8))
    kw = 2 * max(2, int(round(0.02 * nu))) + 1
    B = cv2.morphologyEx(B, cv2.MORPH_CLOSE, np.ones((1, kw), np.uint8))
    # re-centre on the hopper's own axis (the apex may sit a little off it): the middle of its
    # extent in a row just above the outlet
    i_row = nv - 1 - min(run + ko + 2, nv - 1)
    js = np.flatnonzero(B[i_row])
    near = js[np.abs(js - jc) <= max(ko, 0.05 * nu)] if len(js) else js
    if len(near) == 0:
        raise ScaleNotFoundError(f"{what}: no hopper found above the pile (its outline is too thin)")
    j0 = int(near[0])
    while j0 - 1 in js:  # contiguous extent through the nearest pixel
        j0 -= 1
    j1 = int(near[-1])
    while j1 + 1 in js:
        j1 += 1
    jh = (j0 + j1) // 2
    axis = np.median(R[:, max(jh - 2, 0) : jh + 3], axis=1)[::-1]
    # the rim is the first drop below 0.6 of the level going up the hopper's axis: cut there,
    # so a rig cross-bar a few pixels above the rim cannot join the hopper's region
    k0 = run + int(np.argmax(axis[run:] >= 0.8 * level))
    above_rim = np.flatnonzero(axis[k0:] < 0.6 * level)
    if len(above_rim):
        B[: nv - 1 - (k0 + int(above_rim[0])) + 1] = 0
    ax_rows = np.flatnonzero(B[:, jh][::-1])
    if len(ax_rows) == 0:
        raise ScaleNotFoundError(f"{what}: no hopper found above the pile (its outline is too thin)")
    jc = jh
    n, lab = cv2.connectedComponents(B, connectivity=4)
    comp = lab == lab[nv - 1 - ax_rows[0], jh]
    ff = np.pad(comp.astype(np.uint8), 1)
    inv = (1 - ff).astype(np.uint8)
    cv2.floodFill(inv, None, (0, 0), 0)
    comp = (ff | inv)[1:-1, 1:-1] > 0
    rows = np.flatnonzero(comp.any(1))
    top, bot = int(rows[0]), int(rows[-1])
    cols = np.flatnonzero(comp.any(0))
    if top <= 2 or not valid[top - 3, cols].all():
        raise ScaleNotFoundError(f"{what}: the hopper's top rim is cut by the image border")
    if cols[0] <= 1 or cols[-1] >= nu - 2 or cols[-1] - cols[0] > 0.9 * nu:
        raise ScaleNotFoundError(f"{what}: the hopper is not separated from the frame border or the rig")
    h_hop = bot - top + 1
    if h_hop < 12:
        raise ScaleNotFoundError(f"{what}: the hopper found above the pile is only {h_hop} px high")
    return comp, top, bot, jh


def _rim_top_edge(R, comp, top: int, bot: int, level: float, what: str) -> float:
    """Step 3: the rim's sub-pixel top edge (row, px): the median, over the central half of
    the rim, of the vertical 50 % crossings between the wall just above it and the hopper."""
    nv = R.shape[0]
    q = 8
    c0, c1 = np.flatnonzero(comp[min(top + 2, bot)])[[0, -1]]
    ys = []
    for j in range(c0 + (c1 - c0) // 4, c1 - (c1 - c0) // 4 + 1):
        # rows above the rim down its edge onto the wall, up to the next object (or q rows)
        g = 0
        while g < min(q, top) and abs(R[top - g - 1, j]) < 0.75 * level and \
                (g == 0 or R[top - g - 1, j] <= R[top - g, j] + 0.05 * level):
            g += 1
        if g < 1 or top + q >= nv:
            continue
        wall = R[top - g + 1 : top - 1, j]
        wall = wall[np.abs(wall) < 0.3 * level]
        lo = float(np.median(wall)) if len(wall) >= 2 else 0.0  # the wall's contrast is ~0 by construction
        y = _crossing(R[top - g : top + q + 1, j], lo=lo)
        if y is not None:
            ys.append(top - g + y)
    if len(ys) < 5:
        raise ScaleNotFoundError(f"{what}: the hopper's top rim edge is not visible")
    y_rim = float(np.median(ys))
    return y_rim


def _side_walls(R, valid, jc: int, top: int, h_hop: int, y_rim: float, level: float, what: str):
    """Step 4: the hopper's two side walls extrapolated to the rim row ``y_rim`` (columns, px)."""
    nu = R.shape[1]
    # 4. the side walls, row by row 10-40 % of the hopper's height below the rim: scanning
    #    outward from the axis, the first falling edge (drop >= 0.3 level over 4 px) beyond
    #    which the contrast stays below the hopper's for G px (inner highlights and seams
    #    are narrower) -- found on the local contrast, so a shadow across the hopper and
    #    the wall does not move it; its sub-pixel 50 % crossing between the local plateaus.
    #    Straight-line fits of both walls, extrapolated to the rim.
    G = max(12, int(0.04 * nu))
    walls = []
    for side in (-1, 1):
        pts = []
        for i in range(top + max(3, int(0.10 * h_hop)), top + max(8, int(0.40 * h_hop)) + 1):
            prof = R[i, jc::-1] if side < 0 else R[i, jc:]
            ok = valid[i, jc::-1] if side < 0 else valid[i, jc:]
            m = len(prof)
            drop = np.full(m, -np.inf)
            drop[2 : m - 2] = prof[: m - 4] - prof[4:]
            edge = None
            for k in np.flatnonzero(drop > 0.3 * level):
                if k < 6 or k + 6 + G > m or not ok[k - 6 : k + 6 + G].all():
                    continue
                if drop[k] < max(drop[k - 1], drop[k + 1]):
                    continue  # not the steepest point of this edge
                inside = float(np.median(prof[k - 6 : k - 2]))
                if prof[k + 3 : k + 3 + G].max() < inside - 0.3 * level:
                    edge = k
                    break
            if edge is None:
                continue
            k = edge
            # from outside (k+5) to inside (k-5); plateaus 4-5 px from the steepest point
            # (the edge's blur is ~1 px; an inner highlight may start a few px further in)
            x = _crossing(prof[k + 5 : k - 6 : -1], n_plateau=2)
            if x is None:
                continue
            off = (k + 5) - x  # distance from the axis, px
            pts.append((i, jc + side * off))
        if len(pts) < 5:
            raise ScaleNotFoundError(f"{what}: the hopper's {'left' if side < 0 else 'right'} wall is not visible")
        p = np.array(pts, float)
        c = huber_line(p[:, 0], p[:, 1])
        walls.append(c[0] + c[1] * y_rim)
    return walls


def hopper_rim_width_px(contrast_img: np.ndarray, floor, apex_u: float, apex_v: float) -> float:
    """Width of the hopper's top rim in floor-frame pixels (see :func:`resolve_scale`).

    ``contrast_img``: relative contrast of the frame against a background model in
    which the hopper is *not* part of the background (the still-image illumination
    model); ``floor``: the (perspective-corrected) floor frame; ``apex_u, apex_v``:
    the pile's apex in that frame.  Raises :class:`ScaleNotFoundError`."""
    what = "scale not found (--object-width-m)"
    R, valid, jc = _upright_above_apex(contrast_img, floor, apex_u, apex_v, what)
    R, run, jc, level = _hopper_column(R, jc, what)
    comp, top, bot, jh = _hopper_region(R, valid, run, jc, level, what)
    h_hop = bot - top + 1
    y_rim = _rim_top_edge(R, comp, top, bot, level, what)
    walls = _side_walls(R, valid, jh, top, h_hop, y_rim, level, what)
    width = float(walls[1] - walls[0])
    bottom = np.flatnonzero(comp[bot])
    if not (width > 10 and walls[0] < jh < walls[1] and width > bottom[-1] - bottom[0] + 1):
        raise ScaleNotFoundError(f"{what}: no consistent hopper rim found above the pile "
                                 f"(rim {width:.1f} px, not wider than its outlet or off its axis)")
    return width

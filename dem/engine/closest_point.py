"""Closest points and signed distances of a point to the wall / tool primitives (SI units: m).

Numba kernels (``@njit(cache=True)``, no allocation per query) inlined into the contact
kernels; row layouts and codes in :mod:`dem.engine.primitive_codes`.

Distance convention (``primitive_distance``)
--------------------------------------------
Returns ``(dist, nx, ny, nz, feature)`` where ``n`` is the unit vector from the
closest surface point towards the query point x (the direction the wall pushes
a particle) and the closest surface point is ``x - dist * n``.  For a solid
(cylinder, capsule, box) a point *inside* gets ``dist = -(depth to the nearest
surface)`` and ``n`` is the outward normal of that nearest surface, so
``x - dist * n`` is again the nearest surface point.  A sphere of radius r
overlaps a primitive when ``dist < r``; the overlap is ``r - dist``.

``feature`` is ``FEATURE_FACE`` / ``FEATURE_EDGE`` / ``FEATURE_VERTEX``:
triangle face interior / edge / vertex region; plane, cylinder side wall, flat
cap, capsule surface and box faces are FACE; the cylinder rim and box edges are
EDGE; box corners are VERTEX.  Inside points always report FACE.  A point lying
on a triangle (distance below ``TRI_ON_SURFACE_TOL`` = 1e-15 m) gets the
triangle normal ``(v1 - v0) x (v2 - v0)`` normalised.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from dem.engine.primitive_codes import (BOX, CYLINDER, FEATURE_EDGE, FEATURE_FACE, FEATURE_VERTEX,
                                        PLANE, TRI_ON_SURFACE_TOL, TRIANGLE)

_INF = np.inf


# ---------------------------------------------------------------------------
# small scalar helpers
# ---------------------------------------------------------------------------
@njit(cache=True)
def _perp_unit(ux, uy, uz):
    """A unit vector perpendicular to unit vector u (deterministic)."""
    if abs(ux) < 0.9:
        # u x e_x = (0, uz, -uy)
        px, py, pz = 0.0, uz, -uy
    else:
        # u x e_y = (-uz, 0, ux)
        px, py, pz = -uz, 0.0, ux
    s = np.sqrt(px * px + py * py + pz * pz)
    return px / s, py / s, pz / s


@njit(cache=True)
def _closest_on_segment(ax, ay, az, bx, by, bz, px, py, pz):
    """Closest point on segment ab to p and its squared distance."""
    ex, ey, ez = bx - ax, by - ay, bz - az
    ee = ex * ex + ey * ey + ez * ez
    s = 0.0
    if ee > 0.0:
        s = ((px - ax) * ex + (py - ay) * ey + (pz - az) * ez) / ee
        if s < 0.0:
            s = 0.0
        elif s > 1.0:
            s = 1.0
    qx, qy, qz = ax + s * ex, ay + s * ey, az + s * ez
    dx, dy, dz = px - qx, py - qy, pz - qz
    return qx, qy, qz, dx * dx + dy * dy + dz * dz


@njit(cache=True)
def closest_point_triangle(p, x0, x1, x2):
    """Closest point of triangle row ``p`` (v0,v1,v2 in p[0:9]) to x.

    Returns ``(cx, cy, cz, feature)``; feature classifies the Voronoi region
    of x (face interior, edge, vertex).  Zero-area triangles are treated as
    their three edges.
    """
    ax, ay, az = p[0], p[1], p[2]
    bx, by, bz = p[3], p[4], p[5]
    cx, cy, cz = p[6], p[7], p[8]
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az

    # region of vertex a
    apx, apy, apz = x0 - ax, x1 - ay, x2 - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az, FEATURE_VERTEX
    # region of vertex b
    bpx, bpy, bpz = x0 - bx, x1 - by, x2 - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bx, by, bz, FEATURE_VERTEX
    # edge ab
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        s = d1 / (d1 - d3)
        return ax + s * abx, ay + s * aby, az + s * abz, FEATURE_EDGE
    # region of vertex c
    cpx, cpy, cpz = x0 - cx, x1 - cy, x2 - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cx, cy, cz, FEATURE_VERTEX
    # edge ac
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        s = d2 / (d2 - d6)
        return ax + s * acx, ay + s * acy, az + s * acz, FEATURE_EDGE
    # edge bc
    va = d3 * d6 - d5 * d4
    e1 = d4 - d3
    e2 = d5 - d6
    if va <= 0.0 and e1 >= 0.0 and e2 >= 0.0:
        s = e1 / (e1 + e2)
        return (bx + s * (cx - bx), by + s * (cy - by), bz + s * (cz - bz),
                FEATURE_EDGE)
    den = va + vb + vc
    if den <= 0.0:
        # degenerate (zero-area) triangle: closest of its three edges
        qx, qy, qz, dd = _closest_on_segment(ax, ay, az, bx, by, bz, x0, x1, x2)
        rx, ry, rz, de = _closest_on_segment(bx, by, bz, cx, cy, cz, x0, x1, x2)
        if de < dd:
            qx, qy, qz, dd = rx, ry, rz, de
        rx, ry, rz, de = _closest_on_segment(cx, cy, cz, ax, ay, az, x0, x1, x2)
        if de < dd:
            qx, qy, qz, dd = rx, ry, rz, de
        return qx, qy, qz, FEATURE_EDGE
    v = vb / den
    w = vc / den
    return (ax + v * abx + w * acx, ay + v * aby + w * acy,
            az + v * abz + w * acz, FEATURE_FACE)


# ---------------------------------------------------------------------------
# per-type distance kernels
# ---------------------------------------------------------------------------
@njit(cache=True)
def _plane_distance(p, x0, x1, x2):
    nx, ny, nz = p[3], p[4], p[5]
    d = (x0 - p[0]) * nx + (x1 - p[1]) * ny + (x2 - p[2]) * nz
    return d, nx, ny, nz, FEATURE_FACE


@njit(cache=True)
def triangle_distance(p, x0, x1, x2):
    """Distance (m) from x to the closed triangle row ``p``: ``(dist >= 0, nx, ny, nz,
    feature)``; a point on the triangle gets its normal (v1 - v0) x (v2 - v0) normalised."""
    qx, qy, qz, feat = closest_point_triangle(p, x0, x1, x2)
    dx, dy, dz = x0 - qx, x1 - qy, x2 - qz
    d = np.sqrt(dx * dx + dy * dy + dz * dz)
    if d > TRI_ON_SURFACE_TOL:
        return d, dx / d, dy / d, dz / d, feat
    e1x, e1y, e1z = p[3] - p[0], p[4] - p[1], p[5] - p[2]
    e2x, e2y, e2z = p[6] - p[0], p[7] - p[1], p[8] - p[2]
    nx = e1y * e2z - e1z * e2y
    ny = e1z * e2x - e1x * e2z
    nz = e1x * e2y - e1y * e2x
    s = np.sqrt(nx * nx + ny * ny + nz * nz)
    if s > 0.0:
        return d, nx / s, ny / s, nz / s, feat
    return d, 0.0, 0.0, 1.0, feat


@njit(cache=True)
def _cylinder_distance(p, x0, x1, x2):
    ax, ay, az = p[0], p[1], p[2]
    ux, uy, uz = p[3], p[4], p[5]
    L = p[6]
    rc = p[7]
    rx, ry, rz = x0 - ax, x1 - ay, x2 - az
    h = rx * ux + ry * uy + rz * uz
    if p[8] >= 0.5:
        # capsule: distance to the axis segment minus the radius
        s = h
        if s < 0.0:
            s = 0.0
        elif s > L:
            s = L
        dx, dy, dz = rx - s * ux, ry - s * uy, rz - s * uz
        q = np.sqrt(dx * dx + dy * dy + dz * dz)
        if q > 0.0:
            return q - rc, dx / q, dy / q, dz / q, FEATURE_FACE
        px, py, pz = _perp_unit(ux, uy, uz)
        return -rc, px, py, pz, FEATURE_FACE
    # flat caps: radial part
    wx, wy, wz = rx - h * ux, ry - h * uy, rz - h * uz
    rho = np.sqrt(wx * wx + wy * wy + wz * wz)
    if rho > 0.0:
        ex, ey, ez = wx / rho, wy / rho, wz / rho
    else:
        ex, ey, ez = _perp_unit(ux, uy, uz)
    if h < 0.0:
        dh = -h
        sg = -1.0
    elif h > L:
        dh = h - L
        sg = 1.0
    else:
        dh = 0.0
        sg = 0.0
    dr = rho - rc
    if dh > 0.0:
        if dr > 0.0:
            # rim edge
            d = np.sqrt(dh * dh + dr * dr)
            return (d, (dr * ex + dh * sg * ux) / d, (dr * ey + dh * sg * uy) / d,
                    (dr * ez + dh * sg * uz) / d, FEATURE_EDGE)
        # flat cap
        return dh, sg * ux, sg * uy, sg * uz, FEATURE_FACE
    if dr > 0.0:
        # side wall
        return dr, ex, ey, ez, FEATURE_FACE
    # inside: nearest of side wall, bottom cap, top cap
    d_side = rc - rho
    d_bot = h
    d_top = L - h
    if d_side <= d_bot and d_side <= d_top:
        return -d_side, ex, ey, ez, FEATURE_FACE
    if d_bot <= d_top:
        return -d_bot, -ux, -uy, -uz, FEATURE_FACE
    return -d_top, ux, uy, uz, FEATURE_FACE


@njit(cache=True)
def _box_distance(p, x0, x1, x2):
    rx, ry, rz = x0 - p[0], x1 - p[1], x2 - p[2]
    # local coordinates and clamped offsets
    l0 = p[3] * rx + p[4] * ry + p[5] * rz
    l1 = p[6] * rx + p[7] * ry + p[8] * rz
    l2 = p[9] * rx + p[10] * ry + p[11] * rz
    h0, h1, h2 = p[12], p[13], p[14]
    o0 = 0.0
    if l0 > h0:
        o0 = l0 - h0
    elif l0 < -h0:
        o0 = l0 + h0
    o1 = 0.0
    if l1 > h1:
        o1 = l1 - h1
    elif l1 < -h1:
        o1 = l1 + h1
    o2 = 0.0
    if l2 > h2:
        o2 = l2 - h2
    elif l2 < -h2:
        o2 = l2 + h2
    nout = 0
    if o0 != 0.0:
        nout += 1
    if o1 != 0.0:
        nout += 1
    if o2 != 0.0:
        nout += 1
    if nout > 0:
        d = np.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
        nx = (o0 * p[3] + o1 * p[6] + o2 * p[9]) / d
        ny = (o0 * p[4] + o1 * p[7] + o2 * p[10]) / d
        nz = (o0 * p[5] + o1 * p[8] + o2 * p[11]) / d
        if nout == 1:
            feat = FEATURE_FACE
        elif nout == 2:
            feat = FEATURE_EDGE
        else:
            feat = FEATURE_VERTEX
        return d, nx, ny, nz, feat
    # inside: nearest face
    g0 = h0 - abs(l0)
    g1 = h1 - abs(l1)
    g2 = h2 - abs(l2)
    if g0 <= g1 and g0 <= g2:
        s = 1.0 if l0 >= 0.0 else -1.0
        return -g0, s * p[3], s * p[4], s * p[5], FEATURE_FACE
    if g1 <= g2:
        s = 1.0 if l1 >= 0.0 else -1.0
        return -g1, s * p[6], s * p[7], s * p[8], FEATURE_FACE
    s = 1.0 if l2 >= 0.0 else -1.0
    return -g2, s * p[9], s * p[10], s * p[11], FEATURE_FACE


@njit(cache=True)
def primitive_distance(ptype, params_row, x0, x1, x2):
    """Distance (m) from point x to a primitive's surface.

    Returns ``(dist, nx, ny, nz, feature)``; see the module docstring for the
    sign convention (negative inside solids / behind a plane), the unit normal
    (closest surface point -> x) and the feature codes.  Unknown type codes
    return ``(inf, 0, 0, 1, FEATURE_FACE)``.
    """
    if ptype == PLANE:
        return _plane_distance(params_row, x0, x1, x2)
    if ptype == TRIANGLE:
        return triangle_distance(params_row, x0, x1, x2)
    if ptype == CYLINDER:
        return _cylinder_distance(params_row, x0, x1, x2)
    if ptype == BOX:
        return _box_distance(params_row, x0, x1, x2)
    return _INF, 0.0, 0.0, 1.0, FEATURE_FACE

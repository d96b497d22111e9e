"""Analytic wall / tool primitives for the DEM engine (SI units: metres).

Primitive table
---------------
Every primitive is one float64 row of width ``PARAM_WIDTH`` plus an int type
code.  Unused slots are zero.

``PLANE = 0``
    ``[0:3]`` point p0, ``[3:6]`` unit normal n.  Infinite and one-sided: the
    signed distance is ``d = (x - p0) . n`` (negative behind the plane) and the
    contact normal is always ``n``.
``TRIANGLE = 1``
    ``[0:3]`` v0, ``[3:6]`` v1, ``[6:9]`` v2.  Two-sided; the distance is to the
    closest point of the closed triangle (face, edge or vertex) and is >= 0.
``CYLINDER = 2``
    ``[0:3]`` base centre a, ``[3:6]`` unit axis u, ``[6]`` length L, ``[7]``
    radius Rc, ``[8]`` cap type: ``CAP_FLAT = 0`` (solid finite cylinder between
    a and a + L u) or ``CAP_ROUND = 1`` (capsule: hemispheres of radius Rc
    centred at a and a + L u, total length L + 2 Rc).  Solid; particles live
    outside.
``BOX = 3``
    ``[0:3]`` centre c, ``[3:12]`` the three unit box axes e0, e1, e2 as rows
    of a rotation matrix (row-major), ``[12:15]`` half extents h0, h1, h2.
    Solid; particles live outside.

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

Mesh duplicate-contact rule
---------------------------
Triangles belonging to one mesh (a *group*) must not give a sphere several
contacts where it touches one point of the mesh surface that is shared by
several triangles (a shared edge or vertex).  Two helpers, both applied per
particle to the list of that group's triangles currently in contact:

* ``dedupe_mesh_contacts(cp, tri_index, tol)``: contacts whose closest points
  coincide within ``tol`` are merged, keeping the lowest triangle index
  (greedy in ascending triangle index).  Use ``tol = 1e-6 * radius`` (or
  1e-9 m).  This is exact for a sphere *resting* on a shared edge/vertex.
* ``filter_mesh_contacts(cp, dist, rows, tri_index, tol)``: stronger rule that
  also removes the spurious edge/vertex contacts that appear once the sphere
  *overlaps* a flat or convex part of the mesh near a shared edge (the contact
  disc crosses the edge).  Contact j is dropped when its closest point lies
  (within tol) on another contacting triangle i of the group with
  ``dist_i < dist_j - tol``, or with ``|dist_i - dist_j| <= tol`` and a lower
  triangle index.  Reason: the distance to x is convex along triangle i, so if
  triangle i holds cp_j and a closer point, cp_j is not a local minimum of the
  distance over the mesh surface and is no separate contact.  Genuine distinct
  contacts (concave corners, a step edge next to a floor) are kept.  It
  contains the first rule (coincident points) as a special case.

All kernels are plain ``@njit(cache=True)`` functions that do not allocate in
the per-query path (``primitive_distance``, ``primitive_aabb``).
"""
from __future__ import annotations

import numpy as np
from numba import njit

PARAM_WIDTH = 16

PLANE = 0
TRIANGLE = 1
CYLINDER = 2
BOX = 3

CAP_FLAT = 0
CAP_ROUND = 1

FEATURE_FACE = 0
FEATURE_EDGE = 1
FEATURE_VERTEX = 2

TRI_ON_SURFACE_TOL = 1e-15  # m; below this a point counts as lying on a triangle

#: relative tolerance for convex_polygon_triangles planarity / convexity checks
POLYGON_REL_TOL = 1e-9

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
def _triangle_distance(p, x0, x1, x2):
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
        return _triangle_distance(params_row, x0, x1, x2)
    if ptype == CYLINDER:
        return _cylinder_distance(params_row, x0, x1, x2)
    if ptype == BOX:
        return _box_distance(params_row, x0, x1, x2)
    return _INF, 0.0, 0.0, 1.0, FEATURE_FACE


@njit(cache=True)
def primitive_aabb(ptype, params_row):
    """Axis-aligned bounding box ``(xmin, ymin, zmin, xmax, ymax, zmax)`` in m.

    A PLANE whose normal lies along an axis is bounded on that axis (its offset); every other
    plane (and an unknown type) returns -inf/+inf on all axes.
    """
    p = params_row
    if ptype == PLANE:
        lo = [-_INF, -_INF, -_INF]
        hi = [_INF, _INF, _INF]
        for a in range(3):
            if p[3 + (a + 1) % 3] == 0.0 and p[3 + (a + 2) % 3] == 0.0:
                lo[a] = p[a]
                hi[a] = p[a]
        return lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]
    if ptype == TRIANGLE:
        return (min(p[0], p[3], p[6]), min(p[1], p[4], p[7]),
                min(p[2], p[5], p[8]), max(p[0], p[3], p[6]),
                max(p[1], p[4], p[7]), max(p[2], p[5], p[8]))
    if ptype == CYLINDER:
        ax, ay, az = p[0], p[1], p[2]
        L, rc = p[6], p[7]
        bx, by, bz = ax + L * p[3], ay + L * p[4], az + L * p[5]
        if p[8] >= 0.5:
            ex = ey = ez = rc
        else:
            # half extent of a disc of radius rc with unit normal u along axis i
            ex = rc * np.sqrt(max(0.0, 1.0 - p[3] * p[3]))
            ey = rc * np.sqrt(max(0.0, 1.0 - p[4] * p[4]))
            ez = rc * np.sqrt(max(0.0, 1.0 - p[5] * p[5]))
        return (min(ax, bx) - ex, min(ay, by) - ey, min(az, bz) - ez,
                max(ax, bx) + ex, max(ay, by) + ey, max(az, bz) + ez)
    if ptype == BOX:
        h0, h1, h2 = p[12], p[13], p[14]
        ex = abs(p[3]) * h0 + abs(p[6]) * h1 + abs(p[9]) * h2
        ey = abs(p[4]) * h0 + abs(p[7]) * h1 + abs(p[10]) * h2
        ez = abs(p[5]) * h0 + abs(p[8]) * h1 + abs(p[11]) * h2
        return (p[0] - ex, p[1] - ey, p[2] - ez, p[0] + ex, p[1] + ey, p[2] + ez)
    return -_INF, -_INF, -_INF, _INF, _INF, _INF


@njit(cache=True)
def _xf_point(b, o, R, t, i):
    x, y, z = b[i], b[i + 1], b[i + 2]
    o[i] = R[0, 0] * x + R[0, 1] * y + R[0, 2] * z + t[0]
    o[i + 1] = R[1, 0] * x + R[1, 1] * y + R[1, 2] * z + t[1]
    o[i + 2] = R[2, 0] * x + R[2, 1] * y + R[2, 2] * z + t[2]


@njit(cache=True)
def _xf_dir(b, o, R, i):
    x, y, z = b[i], b[i + 1], b[i + 2]
    o[i] = R[0, 0] * x + R[0, 1] * y + R[0, 2] * z
    o[i + 1] = R[1, 0] * x + R[1, 1] * y + R[1, 2] * z
    o[i + 2] = R[2, 0] * x + R[2, 1] * y + R[2, 2] * z


@njit(cache=True)
def transform_primitive(ptype, body_row, R, t, out_row):
    """Write world-frame params of a body-frame primitive into ``out_row``.

    ``x_world = R @ x_body + t`` (R proper rotation 3x3, t in m).  Points are
    mapped with R and t, directions (normal, axis, box axes) with R only,
    scalars are copied.  ``out_row`` must not alias ``body_row``.
    """
    for k in range(body_row.shape[0]):
        out_row[k] = body_row[k]
    if ptype == PLANE:
        _xf_point(body_row, out_row, R, t, 0)
        _xf_dir(body_row, out_row, R, 3)
    elif ptype == TRIANGLE:
        _xf_point(body_row, out_row, R, t, 0)
        _xf_point(body_row, out_row, R, t, 3)
        _xf_point(body_row, out_row, R, t, 6)
    elif ptype == CYLINDER:
        _xf_point(body_row, out_row, R, t, 0)
        _xf_dir(body_row, out_row, R, 3)
    elif ptype == BOX:
        _xf_point(body_row, out_row, R, t, 0)
        # box axes are the rows e_j; world axis = R @ e_j
        _xf_dir(body_row, out_row, R, 3)
        _xf_dir(body_row, out_row, R, 6)
        _xf_dir(body_row, out_row, R, 9)


@njit(cache=True)
def transform_primitives(ptypes, body_params, R, t, out_params):
    """Vectorised ``transform_primitive`` over rows (n,) / (n, PARAM_WIDTH)."""
    for i in range(ptypes.shape[0]):
        transform_primitive(ptypes[i], body_params[i], R, t, out_params[i])


# ---------------------------------------------------------------------------
# mesh duplicate-contact rules
# ---------------------------------------------------------------------------
@njit(cache=True)
def same_contact_point(ax, ay, az, bx, by, bz, tol):
    """True when points a and b coincide within ``tol`` (m, Euclidean)."""
    dx, dy, dz = ax - bx, ay - by, az - bz
    return dx * dx + dy * dy + dz * dz <= tol * tol


@njit(cache=True)
def dedupe_mesh_contacts(cp, tri_index, tol):
    """Keep mask for one particle's contacts with triangles of one mesh.

    ``cp`` (k,3) closest points (m), ``tri_index`` (k,) triangle indices.
    Greedy in ascending triangle index: a contact is kept unless its closest
    point coincides within ``tol`` with an already kept contact.
    """
    k = cp.shape[0]
    keep = np.zeros(k, dtype=np.bool_)
    order = np.argsort(tri_index, kind="mergesort")
    for a in range(k):
        i = order[a]
        dup = False
        for b in range(a):
            j = order[b]
            if keep[j] and same_contact_point(cp[i, 0], cp[i, 1], cp[i, 2],
                                              cp[j, 0], cp[j, 1], cp[j, 2], tol):
                dup = True
                break
        keep[i] = not dup
    return keep


@njit(cache=True)
def filter_mesh_contacts(cp, dist, rows, tri_index, tol):
    """Keep mask with the stronger mesh rule (see module docstring).

    ``cp`` (k,3) closest points, ``dist`` (k,) distances (m), ``rows`` (k,16)
    TRIANGLE param rows of the contacting triangles, ``tri_index`` (k,) their
    indices.  Contact j is dropped when cp_j lies within ``tol`` on triangle
    i != j and i is closer (``dist_i < dist_j - tol``) or equally close with a
    lower index.
    """
    k = cp.shape[0]
    keep = np.ones(k, dtype=np.bool_)
    for j in range(k):
        for i in range(k):
            if i == j:
                continue
            di = dist[i]
            dj = dist[j]
            closer = di < dj - tol
            tie = abs(di - dj) <= tol and (
                tri_index[i] < tri_index[j]
                or (tri_index[i] == tri_index[j] and i < j))
            if not (closer or tie):
                continue
            d, _, _, _, _ = _triangle_distance(rows[i], cp[j, 0], cp[j, 1],
                                               cp[j, 2])
            if d <= tol:
                keep[j] = False
                break
    return keep


# ---------------------------------------------------------------------------
# Python row builders (validated)
# ---------------------------------------------------------------------------
def _vec3(name, v):
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,):
        raise ValueError(f"{name} must be a length-3 vector, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    return a


def _unit(name, v):
    a = _vec3(name, v)
    n = np.linalg.norm(a)
    if not n > 0.0:
        raise ValueError(f"{name} must be a non-zero vector, got {a.tolist()}")
    return a / n


def _positive(name, value, unit="m"):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number > 0 {unit}, got {value!r}")
    if not (np.isfinite(x) and x > 0.0):
        raise ValueError(f"{name} must be > 0 {unit}, got {value!r}")
    return x


def plane_row(point, normal):
    """PLANE row through ``point`` (m) with ``normal`` (normalised here)."""
    row = np.zeros(PARAM_WIDTH)
    row[0:3] = _vec3("plane point", point)
    row[3:6] = _unit("plane normal", normal)
    return row


def triangle_rows(vertices):
    """TRIANGLE rows (n, PARAM_WIDTH) from vertices (n,3,3) in m.

    Rejects non-finite vertices and zero-area triangles (area <= 1e-12 times
    the squared longest edge).
    """
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim == 2 and v.shape == (3, 3):
        v = v[None]
    if v.ndim != 3 or v.shape[1:] != (3, 3):
        raise ValueError(f"triangle vertices must have shape (n,3,3), got {v.shape}")
    if v.shape[0] == 0:
        raise ValueError("triangle vertices must contain at least 1 triangle, got 0")
    if not np.all(np.isfinite(v)):
        raise ValueError("triangle vertices must be finite")
    cr = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    area2 = np.linalg.norm(cr, axis=1)
    edges = np.stack([v[:, 1] - v[:, 0], v[:, 2] - v[:, 1], v[:, 0] - v[:, 2]], 1)
    lmax2 = np.max(np.sum(edges ** 2, axis=2), axis=1)
    bad = np.nonzero(~(area2 > 1e-12 * lmax2))[0]
    if bad.size:
        raise ValueError(
            f"triangle area must be > 0 m^2 (non-degenerate), triangle(s) "
            f"{bad[:10].tolist()} are degenerate")
    rows = np.zeros((v.shape[0], PARAM_WIDTH))
    rows[:, 0:9] = v.reshape(-1, 9)
    return rows


def cylinder_row(base, axis, length, radius, caps="flat"):
    """CYLINDER row: base centre (m), axis (normalised), length L > 0 m,
    radius > 0 m, ``caps='flat'`` (solid cylinder) or ``'round'`` (capsule
    with hemispheres centred at both axis ends)."""
    row = np.zeros(PARAM_WIDTH)
    row[0:3] = _vec3("cylinder base", base)
    row[3:6] = _unit("cylinder axis", axis)
    if caps == "flat":
        row[6] = _positive("cylinder length", length)
        row[8] = CAP_FLAT
    elif caps == "round":
        L = float(length)
        if not (np.isfinite(L) and L >= 0.0):
            raise ValueError(f"cylinder length must be >= 0 m for round caps, got {length!r}")
        row[6] = L
        row[8] = CAP_ROUND
    else:
        raise ValueError(f"cylinder caps must be 'flat' or 'round', got {caps!r}")
    row[7] = _positive("cylinder radius", radius)
    return row


def box_row(centre, half_extents, rotation=None):
    """BOX row: centre (m), half extents (3,) > 0 m, optional rotation matrix
    whose *columns* are the box axes in world coordinates (body->world, so
    ``rotation @ local = world``); identity by default.  Stored as rows."""
    row = np.zeros(PARAM_WIDTH)
    row[0:3] = _vec3("box centre", centre)
    h = _vec3("box half_extents", half_extents)
    if not np.all(h > 0.0):
        raise ValueError(f"box half_extents must be > 0 m, got {h.tolist()}")
    if rotation is None:
        Rm = np.eye(3)
    else:
        Rm = np.asarray(rotation, dtype=np.float64)
        if Rm.shape != (3, 3) or not np.all(np.isfinite(Rm)):
            raise ValueError(f"box rotation must be a finite 3x3 matrix, got shape {Rm.shape}")
        if (np.max(np.abs(Rm.T @ Rm - np.eye(3))) > 1e-9
                or np.linalg.det(Rm) < 0.0):
            raise ValueError("box rotation must be a proper rotation matrix "
                             "(orthonormal within 1e-9, det = +1)")
    row[3:12] = Rm.T.reshape(-1)  # rows = axes e0, e1, e2
    row[12:15] = h
    return row


def convex_polygon_triangles(vertices):
    """Fan triangulation (k-2,3,3) of a planar convex polygon (k,3) in m.

    Vertices in order (either orientation); triangle normals follow the
    vertex order by the right-hand rule.  Planar: every vertex within
    ``POLYGON_REL_TOL`` (1e-9) times the polygon diameter of the mean plane.
    Convex: every turn has the same sign as the polygon normal and exceeds
    1e-9 of the squared diameter (no collinear vertices).
    """
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 3:
        raise ValueError(f"polygon vertices must have shape (k>=3, 3), got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError("polygon vertices must be finite")
    k = v.shape[0]
    diam = max(np.max(np.linalg.norm(v[:, None] - v[None], axis=2)), 0.0)
    if not diam > 0.0:
        raise ValueError("polygon vertices must not all coincide")
    c = v.mean(axis=0)
    # Newell normal
    nrm = np.zeros(3)
    for i in range(k):
        nrm += np.cross(v[i] - c, v[(i + 1) % k] - c)
    nn = np.linalg.norm(nrm)
    if not nn > 0.0:
        raise ValueError("polygon vertices must span a non-zero area")
    nrm /= nn
    off = np.abs((v - c) @ nrm)
    if np.max(off) > POLYGON_REL_TOL * diam:
        raise ValueError(
            f"polygon must be planar within {POLYGON_REL_TOL:g} x diameter "
            f"({POLYGON_REL_TOL * diam:.3g} m), max deviation {np.max(off):.3g} m")
    for i in range(k):
        a, b, d = v[i - 1], v[i], v[(i + 1) % k]
        turn = np.dot(np.cross(b - a, d - b), nrm)
        if not turn > POLYGON_REL_TOL * diam * diam:
            raise ValueError(f"polygon must be strictly convex; vertex {i} is "
                             f"reflex or collinear")
    tris = np.empty((k - 2, 3, 3))
    for i in range(k - 2):
        tris[i, 0] = v[0]
        tris[i, 1] = v[i + 1]
        tris[i, 2] = v[i + 2]
    return tris


def rectangle_triangles(centre, u_vector, v_vector):
    """Two triangles (2,3,3) of the rectangle with corners centre +/- u +/- v.

    ``u_vector``, ``v_vector`` are half-edge vectors (m), non-zero and
    perpendicular (|cos| <= 1e-9); triangle normals are along u x v.
    """
    c = _vec3("rectangle centre", centre)
    u = _vec3("rectangle u_vector", u_vector)
    w = _vec3("rectangle v_vector", v_vector)
    lu, lw = np.linalg.norm(u), np.linalg.norm(w)
    if not lu > 0.0:
        raise ValueError("rectangle u_vector must have length > 0 m, got 0")
    if not lw > 0.0:
        raise ValueError("rectangle v_vector must have length > 0 m, got 0")
    if abs(np.dot(u, w)) > 1e-9 * lu * lw:
        raise ValueError("rectangle u_vector and v_vector must be perpendicular")
    p00, p10, p11, p01 = c - u - w, c + u - w, c + u + w, c - u + w
    return np.array([[p00, p10, p11], [p00, p11, p01]])

"""Wall / tool primitives for the DEM engine (SI units: metres): the public ``dem.geometry``.

Validated Python builders of primitive rows (:func:`plane_row`, :func:`triangle_rows`,
:func:`cylinder_row`, :func:`box_row`, :func:`convex_polygon_triangles`,
:func:`rectangle_triangles`), and, re-exported here so ``dem.geometry.X`` names all of it:

- :mod:`dem.engine.primitive_codes`     row width, type / cap / feature codes, tolerances and
                                         the row layout of each type;
- :mod:`dem.engine.closest_point`       ``primitive_distance`` (signed distance, normal,
                                         feature), ``closest_point_triangle``;
- :mod:`dem.engine.primitive_placement` ``primitive_aabb``, ``transform_primitive(s)``;
- :mod:`dem.engine.mesh_contact_rules`  ``dedupe_mesh_contacts``, ``filter_mesh_contacts``.
"""
from __future__ import annotations

import numpy as np

from dem.engine.closest_point import closest_point_triangle, primitive_distance
from dem.engine.mesh_contact_rules import (dedupe_mesh_contacts, filter_mesh_contacts,
                                           same_contact_point)
from dem.engine.primitive_codes import (BOX, CAP_FLAT, CAP_ROUND, CYLINDER,
                                        FEATURE_EDGE, FEATURE_FACE, FEATURE_VERTEX, PARAM_WIDTH,
                                        PLANE, POLYGON_REL_TOL, TRI_ON_SURFACE_TOL, TRIANGLE)
from dem.engine.primitive_placement import (primitive_aabb, transform_primitive,
                                            transform_primitives)

__all__ = [  # row builders (here), codes, and the Numba kernels re-exported from their modules
    "plane_row", "triangle_rows", "cylinder_row", "box_row", "convex_polygon_triangles",
    "rectangle_triangles",
    "PARAM_WIDTH", "PLANE", "TRIANGLE", "CYLINDER", "BOX", "CAP_FLAT", "CAP_ROUND", "FEATURE_FACE",
    "FEATURE_EDGE", "FEATURE_VERTEX", "TRI_ON_SURFACE_TOL", "POLYGON_REL_TOL",
    "primitive_distance", "closest_point_triangle", "primitive_aabb", "transform_primitive",
    "transform_primitives", "same_contact_point", "dedupe_mesh_contacts", "filter_mesh_contacts"]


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


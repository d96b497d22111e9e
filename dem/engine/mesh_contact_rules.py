"""Mesh duplicate-contact rules: one contact per touching point of a triangle mesh (SI units: m).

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
"""
from __future__ import annotations

import numpy as np
from numba import njit

from dem.engine.closest_point import triangle_distance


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
            d, _, _, _, _ = triangle_distance(rows[i], cp[j, 0], cp[j, 1],
                                              cp[j, 2])
            if d <= tol:
                keep[j] = False
                break
    return keep


"""Wall and tool primitives of a simulation, and the search for particle-wall contact candidates.

Static walls and tool primitives share one table (type, body-frame params, world-frame params,
material id, owner tool or -1, mesh group or -1, active flag). A candidate is a (particle,
primitive) couple whose surface gap is below the skin; candidates are sorted by particle then
primitive so each particle loops its own walls in a fixed order.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from dem.engine.closest_point import primitive_distance
from dem.engine.geometry import convex_polygon_triangles, triangle_rows
from dem.engine.primitive_codes import PARAM_WIDTH, TRIANGLE
from dem.engine.primitive_placement import primitive_aabb
from dem.engine.stl import read_stl


class PrimitiveTable:
    """Growing table of primitives (see :mod:`dem.engine.primitive_codes` for the row layouts)."""

    def __init__(self):
        self.ptypes = np.zeros(0, dtype=np.int64)
        self.body = np.zeros((0, PARAM_WIDTH))
        self.world = np.zeros((0, PARAM_WIDTH))
        self.material = np.zeros(0, dtype=np.int64)
        self.owner = np.zeros(0, dtype=np.int64)
        self.group = np.zeros(0, dtype=np.int64)
        self.active = np.zeros(0, dtype=np.int64)
        self.n_groups = 0

    def __len__(self) -> int:
        return int(self.ptypes.shape[0])

    def add(self, ptype: int, rows: np.ndarray, material: int, owner: int = -1,
            group: int = -1) -> np.ndarray:
        rows = np.atleast_2d(np.asarray(rows, dtype=np.float64))
        k = rows.shape[0]
        first = len(self)
        self.ptypes = np.concatenate([self.ptypes, np.full(k, ptype, dtype=np.int64)])
        self.body = np.concatenate([self.body, rows])
        self.world = np.concatenate([self.world, rows])
        self.material = np.concatenate([self.material, np.full(k, material, dtype=np.int64)])
        self.owner = np.concatenate([self.owner, np.full(k, owner, dtype=np.int64)])
        self.group = np.concatenate([self.group, np.full(k, group, dtype=np.int64)])
        self.active = np.concatenate([self.active, np.ones(k, dtype=np.int64)])
        return np.arange(first, first + k)

    def new_group(self) -> int:
        self.n_groups += 1
        return self.n_groups - 1

    def add_mesh(self, triangles: np.ndarray, material: int, owner: int = -1) -> np.ndarray:
        """Triangles (n,3,3) in m forming one mesh: shared edges/vertices give one contact."""
        rows = triangle_rows(triangles)
        return self.add(TRIANGLE, rows, material, owner, self.new_group())

    def add_stl(self, path: str, material: int, owner: int = -1, scale: float = 1.0) -> np.ndarray:
        return self.add_mesh(read_stl(path) * scale, material, owner)

    def add_polygon(self, vertices, material: int, owner: int = -1) -> np.ndarray:
        """A finite convex planar polygon (k,3) in m, stored as one mesh of fan triangles."""
        return self.add_mesh(convex_polygon_triangles(vertices), material, owner)


@njit(cache=True)
def _count_or_fill(k, ptype, row, pos, rad, skin, reach, lo, cell_size, dims, stride, cell_start,
                   order, out_p, write):
    """Visit the particles near primitive k; count them, or write them from ``write`` on.
    ``lo``, ``cell_size``, ``dims`` are per world axis; cell (x, y, z) has the id
    ``x stride[0] + y stride[1] + z stride[2]`` (:func:`neighbors.cell_strides`)."""
    n = pos.shape[0]
    xmin, ymin, zmin, xmax, ymax, zmax = primitive_aabb(ptype, row)
    box_lo = np.array([xmin, ymin, zmin]) - reach
    box_hi = np.array([xmax, ymax, zmax]) + reach
    c_lo = np.zeros(3, dtype=np.int64)
    c_hi = np.zeros(3, dtype=np.int64)
    n_cells = 1
    for a in range(3):
        lo_a = box_lo[a]
        hi_a = box_hi[a]
        if not math.isfinite(lo_a):
            c_lo[a] = 0
        else:
            c_lo[a] = min(max(int(math.floor((lo_a - lo[a]) / cell_size[a])), 0), dims[a] - 1)
        if not math.isfinite(hi_a):
            c_hi[a] = dims[a] - 1
        else:
            c_hi[a] = min(max(int(math.floor((hi_a - lo[a]) / cell_size[a])), 0), dims[a] - 1)
        n_cells *= c_hi[a] - c_lo[a] + 1
    found = 0
    if n_cells > n:
        for i in range(n):
            d, _, _, _, _ = primitive_distance(ptype, row, pos[i, 0], pos[i, 1], pos[i, 2])
            if d < rad[i] + skin and d > -rad[i]:
                if write >= 0:
                    out_p[write + found] = i
                found += 1
        return found
    for z in range(c_lo[2], c_hi[2] + 1):
        for y in range(c_lo[1], c_hi[1] + 1):
            for x in range(c_lo[0], c_hi[0] + 1):
                c = x * stride[0] + y * stride[1] + z * stride[2]
                for q in range(cell_start[c], cell_start[c + 1]):
                    i = order[q]
                    d, _, _, _, _ = primitive_distance(ptype, row, pos[i, 0], pos[i, 1],
                                                       pos[i, 2])
                    if d < rad[i] + skin and d > -rad[i]:
                        if write >= 0:
                            out_p[write + found] = i
                        found += 1
    return found


@njit(cache=True, parallel=True)
def wall_candidates(pos, rad, skin, ptypes, world, active, lo, cell_size, dims, stride, cell_start,
                    order):
    """All (particle, primitive) couples with gap < skin; returns (particles, primitives).
    The cells are those of the pair search, numbered with ``stride`` per world axis; cell c holds
    the particles ``order[cell_start[c]:cell_start[c + 1]]``."""
    nprim = ptypes.shape[0]
    reach = (rad.max() if rad.shape[0] > 0 else 0.0) + skin
    counts = np.zeros(nprim + 1, dtype=np.int64)
    dummy = np.zeros(0, dtype=np.int64)
    for k in prange(nprim):
        if active[k] != 0:
            counts[k + 1] = _count_or_fill(k, ptypes[k], world[k], pos, rad, skin, reach, lo,
                                           cell_size, dims, stride, cell_start, order, dummy, -1)
    for k in range(nprim):
        counts[k + 1] += counts[k]
    cand_p = np.empty(counts[nprim], dtype=np.int64)
    cand_k = np.empty(counts[nprim], dtype=np.int64)
    for k in prange(nprim):
        if active[k] != 0:
            _count_or_fill(k, ptypes[k], world[k], pos, rad, skin, reach, lo, cell_size, dims,
                           stride, cell_start, order, cand_p, counts[k])
            for q in range(counts[k], counts[k + 1]):
                cand_k[q] = k
    return cand_p, cand_k

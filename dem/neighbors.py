"""Cell lists and Verlet half pair lists (compiled), plus the carry-over of contact histories.

The domain box [lo, hi] is cut into cubic cells at least as wide as the largest pair cutoff
(2 r_max + skin). Particles are binned with a counting sort (stable, so the order is deterministic)
and that order is also used to sort particles spatially. The half list holds each pair once with
i < j, ordered by i then j, so pair keys ``i * n + j`` come out sorted; histories are carried from
the old list to the new one by matching keys (:func:`match_sorted_keys`).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


class CellGrid:
    """Geometry of the cell grid: origin ``lo`` (m), cell size (m), cells per axis."""

    def __init__(self, lo, hi, min_cell_size: float, max_cells: int = 4_000_000):
        self.lo = np.asarray(lo, dtype=np.float64)
        self.hi = np.asarray(hi, dtype=np.float64)
        extent = self.hi - self.lo
        size = float(min_cell_size)
        dims = np.maximum(1, np.floor(extent / size)).astype(np.int64)
        while int(np.prod(dims)) > max_cells:
            size *= 1.25
            dims = np.maximum(1, np.floor(extent / size)).astype(np.int64)
        self.dims = dims
        self.cell_size = extent / dims  # >= min_cell_size on every axis
        self.n_cells = int(np.prod(dims))


@njit(cache=True)
def bin_particles(pos, lo, cell_size, dims):
    """Counting sort of particles into cells. Returns (cell_of, cell_start, order)."""
    n = pos.shape[0]
    ncell = dims[0] * dims[1] * dims[2]
    cell_of = np.empty(n, dtype=np.int64)
    counts = np.zeros(ncell + 1, dtype=np.int64)
    for i in range(n):
        c = 0
        stride = 1
        for a in range(3):
            k = int(math.floor((pos[i, a] - lo[a]) / cell_size[a]))
            if k < 0:
                k = 0
            elif k >= dims[a]:
                k = dims[a] - 1
            c += k * stride
            stride *= dims[a]
        cell_of[i] = c
        counts[c + 1] += 1
    for c in range(ncell):
        counts[c + 1] += counts[c]
    cell_start = counts.copy()
    fill = counts[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cell_of[i]
        order[fill[c]] = i
        fill[c] += 1
    return cell_of, cell_start, order


@njit(cache=True)
def _cell_coords(c, dims):
    cx = c % dims[0]
    cy = (c // dims[0]) % dims[1]
    cz = c // (dims[0] * dims[1])
    return cx, cy, cz


@njit(cache=True, parallel=True)
def half_pair_list(pos, rad, skin, cell_of, cell_start, order, dims):
    """Pairs i < j with |x_i - x_j| < r_i + r_j + skin. Returns (start (n+1), pair_j)."""
    n = pos.shape[0]
    counts = np.zeros(n + 1, dtype=np.int64)
    for sweep in range(2):
        if sweep == 1:
            for i in range(n):
                counts[i + 1] += counts[i]
            pair_j = np.empty(counts[n], dtype=np.int32)
        else:
            pair_j = np.empty(0, dtype=np.int32)
        for i in prange(n):
            cx, cy, cz = _cell_coords(cell_of[i], dims)
            write = counts[i] if sweep == 1 else 0
            found = 0
            for dz in range(-1, 2):
                z = cz + dz
                if z < 0 or z >= dims[2]:
                    continue
                for dy in range(-1, 2):
                    y = cy + dy
                    if y < 0 or y >= dims[1]:
                        continue
                    for dx in range(-1, 2):
                        x = cx + dx
                        if x < 0 or x >= dims[0]:
                            continue
                        c = x + dims[0] * (y + dims[1] * z)
                        for q in range(cell_start[c], cell_start[c + 1]):
                            j = order[q]
                            if j <= i:
                                continue
                            ddx = pos[i, 0] - pos[j, 0]
                            ddy = pos[i, 1] - pos[j, 1]
                            ddz = pos[i, 2] - pos[j, 2]
                            cut = rad[i] + rad[j] + skin
                            if ddx * ddx + ddy * ddy + ddz * ddz < cut * cut:
                                if sweep == 1:
                                    pair_j[write + found] = j
                                found += 1
            if sweep == 0:
                counts[i + 1] = found
            else:
                # insertion sort of this particle's partners so keys are globally sorted
                a = counts[i]
                b = counts[i + 1]
                for u in range(a + 1, b):
                    v = pair_j[u]
                    w = u - 1
                    while w >= a and pair_j[w] > v:
                        pair_j[w + 1] = pair_j[w]
                        w -= 1
                    pair_j[w + 1] = v
    return counts, pair_j


@njit(cache=True)
def transpose_pairs(n, pair_j):
    """CSR of pair indices by their j particle, in increasing pair order (deterministic gather)."""
    counts = np.zeros(n + 1, dtype=np.int64)
    for p in range(pair_j.shape[0]):
        counts[pair_j[p] + 1] += 1
    for i in range(n):
        counts[i + 1] += counts[i]
    fill = counts[:-1].copy()
    jlist = np.empty(pair_j.shape[0], dtype=np.int32)
    for p in range(pair_j.shape[0]):
        j = pair_j[p]
        jlist[fill[j]] = p
        fill[j] += 1
    return counts, jlist


def match_sorted_keys(old_keys: np.ndarray, new_keys: np.ndarray):
    """For each new key, the index of the equal old key or -1. ``new_keys`` need not be sorted."""
    if old_keys.size == 0 or new_keys.size == 0:
        return np.full(new_keys.shape, -1, dtype=np.int64)
    order = np.argsort(old_keys, kind="stable")
    sorted_old = old_keys[order]
    pos = np.searchsorted(sorted_old, new_keys)
    pos_clipped = np.minimum(pos, sorted_old.size - 1)
    hit = sorted_old[pos_clipped] == new_keys
    return np.where(hit, order[pos_clipped], -1)

"""Cell lists and Verlet half pair lists (compiled), plus the carry-over of contact histories.

The domain box [lo, hi] is cut into cubic cells at least as wide as the largest pair cutoff
(2 r_max + skin). Particles are binned with a counting sort (stable, so the order is deterministic)
and that order is also used to sort particles spatially. The half list holds each pair once with
i < j, ordered by i then j (CSR by i, partners sorted); histories and bonds are carried from
the old list to the new one by looking each old pair up in its new row
(:func:`carry_pair_state`).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from dem.engine.recycle import Recycled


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
def outside_domain(pos, lo, hi):
    """Particles to drop at a rebuild: ``(first_nonfinite, outside)`` where ``first_nonfinite``
    is the lowest index whose position is not finite (-1 if none) and ``outside[i]`` is 1 when
    particle i lies beyond the box [lo, hi] (m) on some axis."""
    n = pos.shape[0]
    outside = np.zeros(n, dtype=np.int8)
    first = -1
    for i in range(n):
        for a in range(3):
            x = pos[i, a]
            if not math.isfinite(x):
                if first < 0:
                    first = i
            elif x < lo[a] or x > hi[a]:
                outside[i] = 1
    return first, outside


def cell_axes(pos) -> np.ndarray:
    """The axes of the cell numbering, fastest-varying first: by increasing extent of the
    particles (ties by axis index). Particles are sorted by cell and the pair blocks are
    consecutive index ranges, so the blocks become slabs across the slowest axis; across the
    longest extent the slabs are thickest and the fewest pairs cross from one block to the next
    (the settled 20k bed, 10 x 10 x 1.4 cm: slabs across x instead of z, and 2,983 of its 87,333
    listed pairs cross, 3.4 %, instead of 21,383, 24.5 %: their reactions the gather adds
    afterwards)."""
    if pos.shape[0] == 0:
        return np.arange(3)
    return np.argsort(axis_extents(pos), kind="stable")


@njit(cache=True)
def axis_extents(pos):
    """max - min of the positions (n, 3) per axis (m), in one pass (numpy's reduction along
    axis 0 of an (n, 3) array took 2 ms per call at 100k)."""
    lo = pos[0].copy()
    hi = pos[0].copy()
    for i in range(1, pos.shape[0]):
        for a in range(3):
            x = pos[i, a]
            if x < lo[a]:
                lo[a] = x
            if x > hi[a]:
                hi[a] = x
    return hi - lo


def cell_strides(dims, axes) -> np.ndarray:
    """Per world axis, the step of the cell id for one cell along that axis, when the cells are
    numbered along ``axes`` (fastest first, :func:`cell_axes`) on a grid of ``dims`` cells per
    world axis."""
    stride = np.empty(3, dtype=np.int64)
    step = 1
    for a in axes:
        stride[a] = step
        step *= int(dims[a])
    return stride


@njit(cache=True)
def _cell_coords(c, dims):
    cx = c % dims[0]
    cy = (c // dims[0]) % dims[1]
    cz = c // (dims[0] * dims[1])
    return cx, cy, cz


def drop_fixed_pairs(start, pair_i, pair_j, fixed):
    """The half pair list (start, pair_i, pair_j) without the pairs of two fixed particles
    (which never move, so their contact is never needed). Rows stay sorted."""
    n = start.size - 1
    keep = ~(fixed[pair_i] & fixed[pair_j])
    counts = np.bincount(pair_i[keep], minlength=n)
    new_start = np.zeros(n + 1, dtype=start.dtype)
    np.cumsum(counts, out=new_start[1:])
    return new_start, pair_i[keep], pair_j[keep]


#: index blocks of the pair search (each fills its own segment of a scratch list, in parallel)
SEARCH_BLOCKS = 64
#: a block's segment holds this many times the expected pairs (plus SEARCH_SPARE slots); a block
#: that needs more is searched again, straight into the list (results are the same either way)
SEARCH_HEADROOM = 1.25
SEARCH_SPARE = 64


@njit(cache=True, inline="always")
def _scan_row(i, pos, rad, skin, cell_of, cell_start, dims, out, write, limit, stop):
    """The partners j > i of particle i with |x_i - x_j| < r_i + r_j + skin, in increasing j,
    into ``out[write]``, ``out[write + 1]``, ... Returns their number.

    The particles must be sorted by cell (cell c holds indices ``cell_start[c]`` to
    ``cell_start[c + 1] - 1``). Then every partner lies in i's own cell or in one of the 13
    neighbour cells of higher index (the half stencil), visited in increasing cell index, so the
    row comes out sorted. Every candidate is stored at the next free slot, which advances only
    on a hit (no branch on the distance test, which a packed bed makes unpredictable); the slot
    is clamped to ``limit - 1`` (hits beyond ``limit`` are counted, not stored) and the search
    stops at the ``stop``-th hit."""
    cx, cy, cz = _cell_coords(cell_of[i], dims)
    found = 0
    last = limit - 1
    xi = pos[i, 0]
    yi = pos[i, 1]
    zi = pos[i, 2]
    reach = rad[i] + skin
    for dz in range(0, 2):
        z = cz + dz
        if z >= dims[2] or found == stop:
            continue
        for dy in range(-1 if dz == 1 else 0, 2):
            y = cy + dy
            if y < 0 or y >= dims[1] or found == stop:
                continue
            for dx in range(-1 if (dz == 1 or dy == 1) else 0, 2):
                x = cx + dx
                if x < 0 or x >= dims[0] or found == stop:
                    continue
                c = x + dims[0] * (y + dims[1] * z)
                first = cell_start[c]
                if first <= i:
                    first = i + 1  # own cell: only the particles after i
                # unsigned j: no negative-index wraparound on its loads
                for j in range(np.uint64(first), np.uint64(cell_start[c + 1])):
                    ddx = xi - pos[j, 0]
                    ddy = yi - pos[j, 1]
                    ddz = zi - pos[j, 2]
                    cut = reach + rad[j]
                    slot = min(write + found, last)
                    out[slot] = j
                    found += np.int64(ddx * ddx + ddy * ddy + ddz * ddz < cut * cut)
                    if found == stop:
                        break
    return found


@njit(cache=True)
def _block_range(b, nblocks, n):
    return b * n // nblocks, (b + 1) * n // nblocks


@njit(cache=True, parallel=True)
def scan_pairs(pos, rad, skin, cell_of, cell_start, dims, scratch, seg_start, start):
    """First pass of the pair search: ``start[i + 1]`` = the row length of particle i, and the
    rows of index block b stored one after another from ``scratch[seg_start[b]]``. Returns,
    per block, the slots its rows need (more than its segment holds: not all stored)."""
    n = pos.shape[0]
    nblocks = seg_start.shape[0] - 1
    used = np.zeros(nblocks, dtype=np.int64)
    for b in prange(nblocks):
        i0, i1 = _block_range(b, nblocks, n)
        write = seg_start[b]
        for i in range(i0, i1):
            found = _scan_row(i, pos, rad, skin, cell_of, cell_start, dims, scratch, write,
                              seg_start[b + 1], n)
            start[i + 1] = found
            write += found
        used[b] = write - seg_start[b]
    start[0] = 0
    for i in range(n):
        start[i + 1] += start[i]
    return used


@njit(cache=True, parallel=True)
def fill_pairs(pos, rad, skin, cell_of, cell_start, dims, scratch, seg_start, used, start,
               pair_i, pair_j):
    """Second pass: the rows into the list (CSR ``start``): copied from a block's segment, or
    searched again where the segment was too short; ``pair_i[p]`` = the row of pair p."""
    n = pos.shape[0]
    nblocks = seg_start.shape[0] - 1
    for b in prange(nblocks):
        i0, i1 = _block_range(b, nblocks, n)
        if used[b] <= seg_start[b + 1] - seg_start[b]:
            shift = seg_start[b] - start[i0]
            for p in range(start[i0], start[i1]):
                pair_j[p] = scratch[p + shift]
        else:
            for i in range(i0, i1):
                need = start[i + 1] - start[i]
                if need > 0:
                    _scan_row(i, pos, rad, skin, cell_of, cell_start, dims, pair_j, start[i],
                              start[i + 1], need)
        for i in range(i0, i1):
            for p in range(start[i], start[i + 1]):
                pair_i[p] = i


class PairSearch:
    """The Verlet half pair list: pairs i < j with |x_i - x_j| < r_i + r_j + skin, ordered by i
    then j (CSR by i), with the arrays it reuses from one search to the next (:mod:`recycle`).

    One pass over the candidates finds and stores the rows (each index block into its own
    segment of a scratch list, sized from the previous search's pairs per particle), a second
    copies them into place. The 100k bed's search (2 threads) took 16 ms with two passes of
    distance tests (count, then store)."""

    def __init__(self, pairs_per_particle: float = 8.0):
        self.pairs_per_particle = float(pairs_per_particle)
        self._scratch = Recycled((), np.int32)
        self._rows = Recycled((), np.int32)
        self._cols = Recycled((), np.int32)

    def __call__(self, pos, rad, skin, cell_of, cell_start, dims, replaced=(None, None)):
        """(start (n + 1), pair_i, pair_j) for particles sorted by cell (as after
        :func:`bin_particles` and a permutation by its order). ``replaced`` = the (pair_i,
        pair_j) being replaced, which stay readable until the next search. ``pair_i`` and
        ``pair_j`` are views of reused buffers, valid until the second search after this one."""
        n = pos.shape[0]
        nblocks = min(SEARCH_BLOCKS, max(n, 1))
        sizes = np.diff(np.arange(nblocks + 1, dtype=np.int64) * n // nblocks)
        seg = np.zeros(nblocks + 1, dtype=np.int64)
        np.cumsum(np.ceil(SEARCH_HEADROOM * self.pairs_per_particle * sizes).astype(np.int64)
                  + SEARCH_SPARE, out=seg[1:])
        scratch = self._scratch.take(seg[-1])
        start = np.zeros(n + 1, dtype=np.int64)
        used = scan_pairs(pos, rad, skin, cell_of, cell_start, dims, scratch, seg, start)
        m = int(start[-1])
        pair_i = self._rows.take(m, keep=replaced[0])
        pair_j = self._cols.take(m, keep=replaced[1])
        fill_pairs(pos, rad, skin, cell_of, cell_start, dims, scratch, seg, used, start, pair_i,
                   pair_j)
        if n > 0:
            self.pairs_per_particle = m / n
        return start, pair_i, pair_j

    def buffers(self) -> list:
        """The reused buffers allocated so far (for memory accounting)."""
        return self._scratch.buffers() + self._rows.buffers() + self._cols.buffers()


@njit(cache=True)
def transpose_cross_pairs(n, pair_start, pair_j, blocks):
    """CSR by j of the cross-block pairs (j in a later pair block than i, see
    :func:`dem.engine.pair_kernel.pair_forces`): ``jstart`` (n+1) and, per pair, its slot ``jslot[p]`` in that
    order, -1 for a pair within one block (pairs of one j in increasing pair order: a
    deterministic gather that reads the slots of particle j contiguously)."""
    m = pair_j.shape[0]
    end_of = np.empty(n, dtype=np.int64)  # end of the block of particle i
    for blk in range(blocks.shape[0] - 1):
        for i in range(blocks[blk], blocks[blk + 1]):
            end_of[i] = blocks[blk + 1]
    counts = np.zeros(n + 1, dtype=np.int64)
    jslot = np.full(m, -1, dtype=np.int32)
    for i in range(n):
        for p in range(pair_start[i], pair_start[i + 1]):
            if pair_j[p] >= end_of[i]:
                counts[pair_j[p] + 1] += 1
    for i in range(n):
        counts[i + 1] += counts[i]
    fill = counts[:-1].copy()
    for i in range(n):
        for p in range(pair_start[i], pair_start[i + 1]):
            j = pair_j[p]
            if j >= end_of[i]:
                jslot[p] = fill[j]
                fill[j] += 1
    return counts, jslot


@njit(cache=True)
def _find_in_row(start, cols, row, col):
    """Index of ``col`` in the sorted CSR row ``row`` or -1 (binary search)."""
    a = start[row]
    b = start[row + 1]
    while a < b:
        m = (a + b) >> 1
        c = cols[m]
        if c < col:
            a = m + 1
        elif c > col:
            b = m
        else:
            return m
    return -1


@njit(cache=True, parallel=True)
def carry_pair_state(old_to_new, old_i, old_j, old_hist, old_state, old_ref, start, pair_j,
                     hist, state, ref):
    """Copy each old pair's history (and bond) into its slot in the new half list.

    ``old_to_new`` maps old particle indices to new ones (-1: removed). A pair whose particles
    now come in the opposite order has its history vectors negated (they are stored as seen from
    i). New pairs keep the zeros they were allocated with. Every old pair owns at most one new
    slot, so the parallel writes never collide. Returns, per old pair, 1 when it carried an
    intact bond (``old_state == 1``) that found no slot (the pair left the list), else 0."""
    has_bonds = old_state.shape[0] > 0
    lost = np.zeros(old_i.shape[0], dtype=np.int8)
    for p in prange(old_i.shape[0]):
        if not (has_bonds and old_state[p] != 0):
            empty = True
            for k in range(6):
                if old_hist[p, k] != 0.0:
                    empty = False
            if empty:
                continue  # the new slot starts at zero anyway: no search
        a = old_to_new[old_i[p]]
        b = old_to_new[old_j[p]]
        q = -1
        sign = 1.0
        if a >= 0 and b >= 0:
            if a > b:
                a, b = b, a
                sign = -1.0
            q = _find_in_row(start, pair_j, a, b)
        if q < 0:
            if has_bonds and old_state[p] == 1:
                lost[p] = 1
            continue
        for k in range(6):
            hist[q, k] = sign * old_hist[p, k]
        if has_bonds:
            state[q] = old_state[p]
            ref[q] = old_ref[p]
    return lost


@njit(cache=True, parallel=True)
def carry_wall_state(old_to_new, old_p, old_k, old_hist, cand_start, cand_k, hist):
    """Copy each old (particle, primitive) candidate's history into its new slot (new candidates
    are sorted by particle, then primitive; ``cand_start`` is their CSR by particle)."""
    for c in prange(old_p.shape[0]):
        a = old_to_new[old_p[c]]
        if a < 0:
            continue
        q = _find_in_row(cand_start, cand_k, a, old_k[c])
        if q >= 0:
            for k in range(6):
                hist[q, k] = old_hist[c, k]


#: work blocks of the per-particle loops (gather). Threads take equal shares of whole blocks
#: (static schedule), so many blocks of equal cost balance any thread count; these blocks never
#: change a result (every particle's sums are independent of the others)
WORK_BLOCKS = 64
#: pair blocks of the pair kernel: reactions within a block are summed in place, so the blocks
#: fix the order of the sums and must not depend on the thread count. Few blocks keep most pairs
#: within one: 4 blocks leave 4 % of the pairs across on the 100k bed (25 % on the 20k bed, where
#: 64 blocks left 48 %; 3.4 % since the blocks are slabs across the longest extent, see
#: :func:`cell_axes`), and the 100k bed's pair kernel plus gather ran 1.07-1.39x faster than with
#: every reaction through the rows; 4 still feed up to 4 threads
PAIR_BLOCKS = 4
#: relative costs (one touching particle pair = 1), measured on the settled 20k bed
COST_PARTICLE = 0.1
COST_LISTED_PAIR = 0.3
COST_REACTION_ROW = 0.15
COST_WALL_CANDIDATE = 1.0


@njit(cache=True, parallel=True)
def touching_per_row(pos, rad, pair_start, pair_j):
    """Number of touching pairs in each half-list row (particle i)."""
    n = pair_start.shape[0] - 1
    out = np.zeros(n, dtype=np.int64)
    for i in prange(n):
        for p in range(pair_start[i], pair_start[i + 1]):
            j = pair_j[p]
            d2 = 0.0
            for a in range(3):
                d = pos[i, a] - pos[j, a]
                d2 += d * d
            rs = rad[i] + rad[j]
            if d2 < rs * rs:
                out[i] += 1
    return out


def balanced_blocks(cost, nblocks: int | None = None) -> np.ndarray:
    """Boundaries (nblocks + 1, first 0, last n) cutting particles 0..n-1 into consecutive blocks
    of about equal summed ``cost``. A settled bed sorted bottom-up has twice as many contacts per
    particle at the bottom as near the surface: an even split of the indices left one thread
    idle a quarter of the time. ``nblocks`` defaults to :data:`WORK_BLOCKS`."""
    nblocks = WORK_BLOCKS if nblocks is None else int(nblocks)
    n = cost.shape[0]
    cum = np.concatenate(([0.0], np.cumsum(cost, dtype=np.float64)))
    cuts = np.searchsorted(cum, np.linspace(0.0, cum[-1], min(nblocks, max(n, 1)) + 1), side="left")
    cuts = np.clip(cuts, 0, n).astype(np.int64)  # non-decreasing: searchsorted of rising values
    cuts[0], cuts[-1] = 0, n
    return cuts


def pair_blocks(pos, rad, pair_start, pair_j):
    """Boundaries of the :data:`PAIR_BLOCKS` pair blocks (cost: listed and touching pairs of row
    i at the positions ``pos``)."""
    listed = np.diff(pair_start)
    cost = COST_PARTICLE + COST_LISTED_PAIR * listed + touching_per_row(pos, rad, pair_start, pair_j)
    return balanced_blocks(cost, PAIR_BLOCKS)


def gather_blocks(jstart, cand_start):
    """Work blocks of the gather (cross-block reaction rows and wall candidates of particle i)."""
    cost = (COST_PARTICLE + COST_REACTION_ROW * np.diff(jstart)
            + COST_WALL_CANDIDATE * np.diff(cand_start))
    return balanced_blocks(cost)

"""The pair kernel: gravity and every listed pair's contact forces, block by block, in chunks.

See :mod:`dem.engine.kernels` for the pair blocks and why every sum has one fixed order.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from dem.engine.contact import BOND_BROKEN, BOND_INTACT, LAW_SIZE, contact_law, law_row

#: pair_out rows: one per cross-block pair, ordered by j (``jslot``; -1 for pairs within a block);
#: columns: force on i (0:3; j receives minus this), torque on j (3:6)
PAIR_OUT_COLS = 6
#: cand_out columns: force on the wall (0:3), torque on the wall's tool about its reference (3:6)

#: LLVM fast-math flags of the two force kernels (pair forces, gather with the walls): fused
#: multiply-add, reciprocals, approximate functions, reassociation, no signed zeros. They change
#: the rounding, not the determinism (each kernel is one compiled code whatever the thread count).
#: Never "nnan"/"ninf": the engine's NaN checks must stay (``kick_drift`` has no fast math)
FORCE_FASTMATH = {"contract", "arcp", "afn", "reassoc", "nsz"}


#: listed pairs per chunk of the pair kernel (its per-contact buffers stay in the L2 cache; 256
#: was 1-2 % faster than 512 on the 20k bed)
PAIR_CHUNK = 256
#: The chunk's work buffer, one row per block: quantity k of the chunk's touching pair t lies at
#: ``work[blk, k * W_STRIDE + t]`` (:func:`_w`). All quantities in one array, at offsets the compiler knows
#: apart, so the law loop needs no run-time overlap checks between arrays and compiles to
#: vector instructions. Quantities: the geometry from ``W_GEO`` (unit normal n, 0:3, from j to
#: i; overlap, 3; relative velocity of the contact points, 4:7; omega_i - omega_j, 7:10; R*, 10;
#: m*, 11; lever arms li, lj from the centres to the contact point, 12 and 13), the bond state
#: ``W_BOND`` and its installation overlap ``W_REF``, the law (:data:`contact.LAW_COLS`) from
#: ``W_LAW``, the history from ``W_HIST`` (6, in and out) and the results from ``W_RES`` (force on
#: i, 0:3, j receives minus it; torque on i, 3:6; torque on j, 6:9)
W_GEO = 0
W_BOND = W_GEO + 14
W_REF = W_BOND + 1
W_LAW = W_REF + 1
W_HIST = W_LAW + LAW_SIZE
W_RES = W_HIST + 6
W_COLS = W_RES + 9
#: offset (elements) from one quantity to the next in the work buffer: one cache line more than
#: a chunk, so that the quantities of one contact do not all fall into one set of the cache
W_STRIDE = PAIR_CHUNK + 8


@njit(cache=True, inline="always")
def _w(k, t):
    """Offset of quantity k of contact t in a block's work buffer."""
    return k * W_STRIDE + t


@njit(cache=True, inline="always")
def _pair_geometry(i, j, pos, vel, omg, rad, mass, work, blk, t):
    """Geometry and kinematics of the touching pair (i, j) into the work buffer (quantities
    ``W_GEO`` to ``W_GEO + 13`` of contact t)."""
    dx = pos[i, 0] - pos[j, 0]
    dy = pos[i, 1] - pos[j, 1]
    dz = pos[i, 2] - pos[j, 2]
    d2 = dx * dx + dy * dy + dz * dz
    ri = rad[i]
    rj = rad[j]
    rsum = ri + rj
    d = math.sqrt(d2)
    inv_d = 1.0 / d
    nx = dx * inv_d
    ny = dy * inv_d
    nz = dz * inv_d
    delta = rsum - d
    li = ri - 0.5 * delta
    lj = rj - 0.5 * delta
    wix = omg[i, 0]
    wiy = omg[i, 1]
    wiz = omg[i, 2]
    wjx = omg[j, 0]
    wjy = omg[j, 1]
    wjz = omg[j, 2]
    # omega x n for both particles; contact point is x_i - li n and x_j + lj n
    cix = wiy * nz - wiz * ny
    ciy = wiz * nx - wix * nz
    ciz = wix * ny - wiy * nx
    cjx = wjy * nz - wjz * ny
    cjy = wjz * nx - wjx * nz
    cjz = wjx * ny - wjy * nx
    mi = mass[i]
    mj = mass[j]
    g = W_GEO
    work[blk, _w(g, t)] = nx
    work[blk, _w(g + 1, t)] = ny
    work[blk, _w(g + 2, t)] = nz
    work[blk, _w(g + 3, t)] = delta
    work[blk, _w(g + 4, t)] = vel[i, 0] - li * cix - vel[j, 0] - lj * cjx
    work[blk, _w(g + 5, t)] = vel[i, 1] - li * ciy - vel[j, 1] - lj * cjy
    work[blk, _w(g + 6, t)] = vel[i, 2] - li * ciz - vel[j, 2] - lj * cjz
    work[blk, _w(g + 7, t)] = wix - wjx
    work[blk, _w(g + 8, t)] = wiy - wjy
    work[blk, _w(g + 9, t)] = wiz - wjz
    work[blk, _w(g + 10, t)] = ri * rj / rsum
    work[blk, _w(g + 11, t)] = mi * mj / (mi + mj)
    work[blk, _w(g + 12, t)] = li
    work[blk, _w(g + 13, t)] = lj


@njit(cache=True, inline="always")
def _pair_laws(blk, count, work, dt):
    """The contact law of the chunk's touching pairs 0..count-1 of block ``blk``, all inputs and
    outputs in the work buffer: geometry, law, bond and history in; forces and torques, new
    history and bond state out. One loop over independent contacts without branches
    (:func:`contact.contact_law`): it compiles to vector instructions."""
    g = W_GEO
    lw = W_LAW
    h = W_HIST
    r = W_RES
    for t in range(count):
        nx = work[blk, _w(g, t)]
        ny = work[blk, _w(g + 1, t)]
        nz = work[blk, _w(g + 2, t)]
        li = work[blk, _w(g + 12, t)]
        delta = work[blk, _w(g + 3, t)]
        inv_rsum = 1.0 / (li + work[blk, _w(g + 13, t)] + delta)  # li + lj = Ri + Rj - delta
        law = (work[blk, _w(lw, t)], work[blk, _w(lw + 1, t)], work[blk, _w(lw + 2, t)],
               work[blk, _w(lw + 3, t)], work[blk, _w(lw + 4, t)], work[blk, _w(lw + 5, t)],
               work[blk, _w(lw + 6, t)], work[blk, _w(lw + 7, t)], work[blk, _w(lw + 8, t)],
               work[blk, _w(lw + 9, t)], work[blk, _w(lw + 10, t)], work[blk, _w(lw + 11, t)])
        fn, ftx, fty, ftz, mrx, mry, mrz, sx, sy, sz, rx, ry, rz, bond = contact_law(
            law, delta, nx, ny, nz, work[blk, _w(g + 4, t)],
            work[blk, _w(g + 5, t)], work[blk, _w(g + 6, t)], work[blk, _w(g + 7, t)],
            work[blk, _w(g + 8, t)], work[blk, _w(g + 9, t)], work[blk, _w(g + 10, t)], inv_rsum,
            work[blk, _w(g + 11, t)], dt, work[blk, _w(h, t)], work[blk, _w(h + 1, t)],
            work[blk, _w(h + 2, t)], work[blk, _w(h + 3, t)], work[blk, _w(h + 4, t)],
            work[blk, _w(h + 5, t)], work[blk, _w(W_BOND, t)], work[blk, _w(W_REF, t)])
        work[blk, _w(h, t)] = sx
        work[blk, _w(h + 1, t)] = sy
        work[blk, _w(h + 2, t)] = sz
        work[blk, _w(h + 3, t)] = rx
        work[blk, _w(h + 4, t)] = ry
        work[blk, _w(h + 5, t)] = rz
        work[blk, _w(W_BOND, t)] = bond
        # torque on i from the tangential force at -li n: (-li n) x Ft; j's lever is lj
        tix = -li * (ny * ftz - nz * fty)
        tiy = -li * (nz * ftx - nx * ftz)
        tiz = -li * (nx * fty - ny * ftx)
        ratio = work[blk, _w(g + 13, t)] / li
        work[blk, _w(r, t)] = fn * nx + ftx
        work[blk, _w(r + 1, t)] = fn * ny + fty
        work[blk, _w(r + 2, t)] = fn * nz + ftz
        work[blk, _w(r + 3, t)] = tix + mrx
        work[blk, _w(r + 4, t)] = tiy + mry
        work[blk, _w(r + 5, t)] = tiz + mrz
        work[blk, _w(r + 6, t)] = ratio * tix - mrx
        work[blk, _w(r + 7, t)] = ratio * tiy - mry
        work[blk, _w(r + 8, t)] = ratio * tiz - mrz


@njit(cache=True, parallel=True, fastmath=FORCE_FASTMATH, error_model="numpy")
def pair_forces(pos, vel, omg, rad, mass, mat, pair_start, pair_i, pair_j, hist, bond_state,
                bond_ref, table, dt, out, jslot, active, gravity, force, torque, blocks):
    """Gravity and every listed pair's forces into ``force``/``torque``: i's side and the
    reactions on partners j of the same pair block; the reactions on partners of a later block
    into ``out[jslot[p]]`` (see the module docstring). Returns the number of bonds that broke.

    ``blocks`` holds the pair-block boundaries (:func:`neighbors.pair_blocks`); each block is one
    prange iteration. ``pair_i[p]`` is the row (particle i) of pair p. ``active[p]`` = 1 when the
    pair interacted at the last step; pairs that are apart skip all writes except, when they
    separate, the ones that clear their history and zero their row.

    A block's pairs (a contiguous range of the half list) go in chunks of :data:`PAIR_CHUNK`
    listed pairs, in passes:

    1. the distance test of every pair of the chunk, coded per pair (bit 0: touching or bonded,
       bit 1: separated at this step) in a loop with no branch on the data (about a third of the
       listed pairs touch, in no pattern: a branch on it was mispredicted often); then the
       touching and the separated pairs are noted in pair order;
    2. the geometry, law and state (history, bond) of every touching pair into the block's
       work buffer, one row per quantity (a slot's law only when its material pair changed);
       then the contact law of them all in one loop without branches, which compiles to vector
       instructions (:func:`_pair_laws`);
    3. the new histories and bond states back into the pair arrays, and the sums into the
       particles, in pair order: the same sums, in the same order, as a walk of the half list
       row by row.
    """
    has_bonds = bond_state.shape[0] > 0
    nbroken = 0
    nblocks = blocks.shape[0] - 1
    # each block's chunk buffers (allocated here: an allocation inside the parallel loop would
    # make Numba count references in it, at every contact)
    code = np.empty((nblocks, PAIR_CHUNK), dtype=np.int8)
    noted_p = np.empty((nblocks, PAIR_CHUNK), dtype=np.uint64)
    separated = np.empty((nblocks, PAIR_CHUNK), dtype=np.uint64)
    work = np.empty((nblocks, W_COLS * W_STRIDE))
    slot_law = np.full((nblocks, PAIR_CHUNK), -1, dtype=np.int64)
    nmat = np.uint64(table.shape[0])
    for blk in prange(nblocks):
        first = blocks[blk]
        end = blocks[blk + 1]
        for i in range(first, end):
            for a in range(3):
                force[i, a] = mass[i] * gravity[a]
                torque[i, a] = 0.0
        if not has_bonds:
            for t in range(PAIR_CHUNK):
                work[blk, _w(W_BOND, t)] = 0.0
                work[blk, _w(W_REF, t)] = 0.0
        block_end = np.uint64(pair_start[end])
        for chunk_start in range(np.uint64(pair_start[first]), block_end, np.uint64(PAIR_CHUNK)):
            chunk_end = min(chunk_start + np.uint64(PAIR_CHUNK), block_end)
            # pass 1: distance tests, then the noted pairs
            for p in range(chunk_start, chunk_end):
                i = np.uint64(pair_i[p])
                j = np.uint64(pair_j[p])
                dx = pos[i, 0] - pos[j, 0]
                dy = pos[i, 1] - pos[j, 1]
                dz = pos[i, 2] - pos[j, 2]
                rsum = rad[i] + rad[j]
                touch = np.int8(dx * dx + dy * dy + dz * dz < rsum * rsum)
                if has_bonds:
                    touch |= np.int8(bond_state[p] == 1)
                code[blk, p - chunk_start] = touch | ((active[p] & (1 - touch)) << 1)
                active[p] = touch
            count = 0
            nsep = 0
            for p in range(chunk_start, chunk_end):
                c = code[blk, p - chunk_start]
                noted_p[blk, count] = p
                count += c & 1
                separated[blk, nsep] = p
                nsep += c >> 1
            # a pair that separated clears its history and its reaction row once
            for s in range(nsep):
                p = separated[blk, s]
                for k in range(6):
                    hist[p, k] = 0.0
                q = jslot[p]
                if q >= 0:
                    for k in range(6):
                        out[np.uint64(q), k] = 0.0
            # pass 2: the contacts' geometry, law and state into the work buffer, then their
            # law, all in one loop
            for t in range(count):
                p = noted_p[blk, t]
                i = np.uint64(pair_i[p])
                j = np.uint64(pair_j[p])
                _pair_geometry(i, j, pos, vel, omg, rad, mass, work, blk, t)
                # the slot's law columns are written only when its material pair changes
                # (a system of one material writes them once per block and call)
                mi = np.uint64(mat[i])
                mj = np.uint64(mat[j])
                law_id = np.int64(mi * nmat + mj)
                if slot_law[blk, t] != law_id:
                    slot_law[blk, t] = law_id
                    law = law_row(table, mi, mj)
                    for k in range(LAW_SIZE):
                        work[blk, _w(W_LAW + k, t)] = law[k]
                for k in range(6):
                    work[blk, _w(W_HIST + k, t)] = hist[p, k]
                if has_bonds:
                    work[blk, _w(W_BOND, t)] = bond_state[p]
                    work[blk, _w(W_REF, t)] = bond_ref[p]
            _pair_laws(blk, count, work, dt)
            # pass 3: the sums, in pair order
            for t in range(count):
                p = noted_p[blk, t]
                i = np.uint64(pair_i[p])
                j_signed = pair_j[p]
                j = np.uint64(j_signed)
                for k in range(6):
                    hist[p, k] = work[blk, _w(W_HIST + k, t)]
                if has_bonds:
                    bond = np.int8(work[blk, _w(W_BOND, t)])
                    nbroken += np.int64((bond_state[p] == BOND_INTACT) & (bond == BOND_BROKEN))
                    bond_state[p] = bond
                force[i, 0] += work[blk, _w(W_RES, t)]
                force[i, 1] += work[blk, _w(W_RES + 1, t)]
                force[i, 2] += work[blk, _w(W_RES + 2, t)]
                torque[i, 0] += work[blk, _w(W_RES + 3, t)]
                torque[i, 1] += work[blk, _w(W_RES + 4, t)]
                torque[i, 2] += work[blk, _w(W_RES + 5, t)]
                if j_signed < end:
                    force[j, 0] -= work[blk, _w(W_RES, t)]
                    force[j, 1] -= work[blk, _w(W_RES + 1, t)]
                    force[j, 2] -= work[blk, _w(W_RES + 2, t)]
                    torque[j, 0] += work[blk, _w(W_RES + 6, t)]
                    torque[j, 1] += work[blk, _w(W_RES + 7, t)]
                    torque[j, 2] += work[blk, _w(W_RES + 8, t)]
                else:
                    q = np.uint64(jslot[p])
                    out[q, 0] = work[blk, _w(W_RES, t)]
                    out[q, 1] = work[blk, _w(W_RES + 1, t)]
                    out[q, 2] = work[blk, _w(W_RES + 2, t)]
                    out[q, 3] = work[blk, _w(W_RES + 6, t)]
                    out[q, 4] = work[blk, _w(W_RES + 7, t)]
                    out[q, 5] = work[blk, _w(W_RES + 8, t)]
    return nbroken

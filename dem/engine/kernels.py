"""The compiled time-step loop: pair forces, per-particle gather with walls, velocity Verlet.

Determinism: the particles are cut into a fixed number of pair blocks (consecutive index ranges
of about equal cost, :data:`neighbors.PAIR_BLOCKS`, never the thread count). The pair kernel
takes each block's pairs in half-list order (row i, partners j > i in increasing order): i's side
of a pair is added to ``force[i]`` / ``torque[i]``, and the reaction goes straight into
``force[j]`` / ``torque[j]`` when j lies in the same block, else into the pair's own row
``jslot[p]`` of ``pair_out`` (rows ordered by j, so each particle's cross-block reactions are
contiguous; a pair that stops touching zeroes its row once). A block is done by one thread, in
pair order, and no two blocks write the same particle, so each particle's in-block sum has one
fixed order (the kernel computes the contacts of a chunk of pairs before it adds them, in that
order: see :func:`pair_forces`). The
gather then adds, per particle, its cross-block rows in order and its wall contacts (candidate
order). Results are bitwise identical for any thread count; they depend on the pair blocks, which
follow from the positions at the last list rebuild (saved in checkpoints).

Indices: the hot loops index with unsigned integers (``np.uint64``) where the value cannot be
negative (pair rows p, partners j, cross-block rows q in the pair kernel, wall candidates c,
material ids). Numba then emits no negative-index wraparound for each array access; the
arithmetic is unchanged and so are the results, bit for bit. Never mix such an index with a
signed one in arithmetic or a comparison (Numba makes that float64): compare the signed copy
(``j_signed < end``). The gather's sum over cross rows keeps its signed loop: with reassociation
allowed, LLVM orders that sum differently in the unsigned form, which changes the rounding.

Integration (velocity Verlet, as LIGGGHTS ``nve/sphere``): half kick v += F dt/(2m), drift
x += v dt, forces at the new positions from the half-step velocities, half kick.
"""
from __future__ import annotations

import math

from numba import njit, prange

from dem.engine.gather_kernel import gather_forces
from dem.engine.pair_kernel import FORCE_FASTMATH, PAIR_CHUNK, PAIR_OUT_COLS, pair_forces
from dem.engine.primitive_placement import transform_primitive

__all__ = ["STATUS_DONE", "STATUS_REBUILD", "STATUS_NONFINITE", "PAIR_OUT_COLS", "PAIR_CHUNK",
           "FORCE_FASTMATH", "pair_forces", "gather_forces", "kick_drift", "prime_forces", "advance"]

STATUS_DONE = 0
STATUS_REBUILD = 1
STATUS_NONFINITE = 2


@njit(cache=True, parallel=True)
def kick_drift(pos, vel, omg, force, torque, inv_mass, inv_inertia, dt, pos_ref, disp2, limit2):
    """Opening half kick, then x += v dt; disp2[i] = squared displacement since the rebuild.
    Returns how many particles moved more than sqrt(limit2) or are not finite."""
    exceeding = 0
    for i in prange(pos.shape[0]):
        a = 0.5 * dt * inv_mass[i]
        b = 0.5 * dt * inv_inertia[i]
        s = 0.0
        for k in range(3):
            vel[i, k] += a * force[i, k]
            omg[i, k] += b * torque[i, k]
            pos[i, k] += vel[i, k] * dt
            d = pos[i, k] - pos_ref[i, k]
            s += d * d
        disp2[i] = s
        if not (s <= limit2):
            exceeding += 1
    return exceeding


@njit(cache=True)
def first_exceeding(disp2, limit2):
    """Index of the first particle whose displacement exceeds the limit or is not finite, or -1."""
    for i in range(disp2.shape[0]):
        if not (disp2[i] <= limit2):
            return i
    return -1


@njit(cache=True)
def update_tool_primitives(ptypes, body, world, prim_owner, tool_R, tool_x):
    for k in range(ptypes.shape[0]):
        t = prim_owner[k]
        if t >= 0:
            transform_primitive(ptypes[k], body[k], tool_R[t], tool_x[t], world[k])


@njit(cache=True)
def accumulate_tool_loads(tool_cands, cand_prim, prim_owner, cand_out, last, total):
    """Sum wall-contact loads per tool in candidate order; ``last`` (T,6) is overwritten."""
    last[:, :] = 0.0
    for q in range(tool_cands.shape[0]):
        c = tool_cands[q]
        t = prim_owner[cand_prim[c]]
        for a in range(6):
            last[t, a] += cand_out[c, a]
    for t in range(last.shape[0]):
        for a in range(6):
            total[t, a] += last[t, a]


@njit(cache=True)
def prime_forces(state, pairs, cands, prims, tools, table, params, counters):
    """Forces and torques at the current positions without a step (dt = 0: no history change)."""
    pos, vel, omg, force, torque, rad, mass, inv_mass, inv_inertia, mat, pos_ref, disp2 = state
    pair_start, pair_i, pair_j, jstart, jslot, hist, bond_state, bond_ref, pair_out, active, \
        pair_blocks = pairs
    cand_start, cand_prim, cand_hist, cand_out, tool_cands, gather_blocks = cands
    ptypes, body, world, prim_mat, prim_owner, prim_group, prim_active = prims
    tool_R, tool_x, tool_v, tool_w, tool_disp, tool_last, tool_total = tools
    update_tool_primitives(ptypes, body, world, prim_owner, tool_R[0], tool_x[0])
    counters[0] += pair_forces(pos, vel, omg, rad, mass, mat, pair_start, pair_i, pair_j, hist,
                               bond_state, bond_ref, table, 0.0, pair_out, jslot, active,
                               params[0:3], force, torque, pair_blocks)
    gather_forces(pos, vel, omg, rad, mass, mat, force, torque, params[3], jstart, pair_out,
                  cand_start, cand_prim, cand_hist, cand_out, ptypes, world, prim_mat,
                  prim_owner, prim_group, prim_active, tool_x[0], tool_v[0], tool_w[0], table, 0.0,
                  inv_mass, inv_inertia, gather_blocks)


@njit(cache=True)
def advance(nsteps, resume_after_rebuild, dt, state, pairs, cands, prims, tools, table, params,
            counters):
    """Run up to ``nsteps`` steps; stop early when the neighbour lists must be rebuilt.

    Returns (steps_completed, status, particle). After STATUS_REBUILD the current step has
    already drifted; rebuild, then call again with ``resume_after_rebuild=True``.
    """
    pos, vel, omg, force, torque, rad, mass, inv_mass, inv_inertia, mat, pos_ref, disp2 = state
    pair_start, pair_i, pair_j, jstart, jslot, hist, bond_state, bond_ref, pair_out, active, \
        pair_blocks = pairs
    cand_start, cand_prim, cand_hist, cand_out, tool_cands, gather_blocks = cands
    ptypes, body, world, prim_mat, prim_owner, prim_group, prim_active = prims
    tool_R, tool_x, tool_v, tool_w, tool_disp, tool_last, tool_total = tools
    gravity = params[0:3]
    local_damping = params[3]
    half_skin2 = params[4]
    half_skin = math.sqrt(half_skin2)
    for s in range(nsteps):
        if not (s == 0 and resume_after_rebuild):
            if kick_drift(pos, vel, omg, force, torque, inv_mass, inv_inertia, dt, pos_ref,
                          disp2, half_skin2) > 0:
                bad = first_exceeding(disp2, half_skin2)
                if not math.isfinite(disp2[bad]):
                    return s, STATUS_NONFINITE, bad
                return s, STATUS_REBUILD, bad
            if tool_disp[s] > half_skin:
                return s, STATUS_REBUILD, -1
        update_tool_primitives(ptypes, body, world, prim_owner, tool_R[s], tool_x[s])
        counters[0] += pair_forces(pos, vel, omg, rad, mass, mat, pair_start, pair_i, pair_j, hist,
                                   bond_state, bond_ref, table, dt, pair_out, jslot, active,
                                   gravity, force, torque, pair_blocks)
        gather_forces(pos, vel, omg, rad, mass, mat, force, torque, local_damping, jstart,
                      pair_out, cand_start, cand_prim, cand_hist, cand_out, ptypes, world,
                      prim_mat, prim_owner, prim_group, prim_active, tool_x[s], tool_v[s],
                      tool_w[s], table, dt, inv_mass, inv_inertia, gather_blocks)
        if tool_cands.shape[0] > 0 or tool_last.shape[0] > 0:
            accumulate_tool_loads(tool_cands, cand_prim, prim_owner, cand_out, tool_last, tool_total)
    return nsteps, STATUS_DONE, -1

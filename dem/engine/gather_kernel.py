"""The gather: per particle, its cross-block pair reactions and its wall contacts (candidate
order), with local damping. See :mod:`dem.engine.kernels` for the order of the sums."""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from dem.engine.closest_point import primitive_distance
from dem.engine.contact import contact_law, law_row
from dem.engine.pair_kernel import FORCE_FASTMATH
from dem.engine.primitive_codes import TRIANGLE

@njit(cache=True)
def _mesh_duplicate(i, c, cand_start, cand_prim, ptypes, world, prim_group, prim_active, rad,
                    pos, cpx, cpy, cpz, dist_c, tol):
    """True when candidate c's contact point lies on a closer (or equally close, lower index)
    triangle of the same mesh already touching particle i: one contact per touched point."""
    k = cand_prim[c]
    g = prim_group[k]
    for c2 in range(cand_start[i], cand_start[i + 1]):
        if c2 == c:
            continue
        k2 = cand_prim[c2]
        if prim_group[k2] != g or prim_active[k2] == 0:
            continue
        d2, _, _, _, _ = primitive_distance(ptypes[k2], world[k2], pos[i, 0], pos[i, 1], pos[i, 2])
        if d2 >= rad[i]:
            continue
        if not (d2 < dist_c - tol or (abs(d2 - dist_c) <= tol and k2 < k)):
            continue
        dcp, _, _, _, _ = primitive_distance(TRIANGLE, world[k2], cpx, cpy, cpz)
        if dcp <= tol:
            return True
    return False


@njit(cache=True, parallel=True, fastmath=FORCE_FASTMATH)
def gather_forces(pos, vel, omg, rad, mass, mat, force, torque, local_damping, jstart,
                  pair_out, cand_start, cand_prim, cand_hist, cand_out, ptypes, world, prim_mat,
                  prim_owner, prim_group, prim_active, tool_x, tool_v, tool_w, table, dt,
                  inv_mass, inv_inertia, blocks):
    """Total force and torque on every particle: ``force``/``torque`` hold gravity and the pairs
    of its own pair block (from :func:`pair_forces`); add the reactions from pairs of earlier
    blocks (rows ``jstart[i]`` to ``jstart[i + 1]`` of ``pair_out``), the walls and optional local
    damping, then the closing half kick v += F dt / (2 m) (none when
    dt = 0). Threads share the particles as whole work ``blocks``."""
    for blk in prange(blocks.shape[0] - 1):
        for i in range(blocks[blk], blocks[blk + 1]):
            fx = force[i, 0]
            fy = force[i, 1]
            fz = force[i, 2]
            tx = torque[i, 0]
            ty = torque[i, 1]
            tz = torque[i, 2]
            for q in range(jstart[i], jstart[i + 1]):
                fx -= pair_out[q, 0]
                fy -= pair_out[q, 1]
                fz -= pair_out[q, 2]
                tx += pair_out[q, 3]
                ty += pair_out[q, 4]
                tz += pair_out[q, 5]
            mati = np.uint64(mat[i])
            for c_signed in range(cand_start[i], cand_start[i + 1]):
                c = np.uint64(c_signed)
                k = np.uint64(cand_prim[c])
                for a in range(6):
                    cand_out[c, a] = 0.0
                if prim_active[k] == 0:
                    for a in range(6):
                        cand_hist[c, a] = 0.0
                    continue
                dist, nx, ny, nz, feature = primitive_distance(ptypes[k], world[k],
                                                               pos[i, 0], pos[i, 1], pos[i, 2])
                delta = rad[i] - dist
                if delta <= 0.0 or delta >= 2.0 * rad[i]:
                    for a in range(6):
                        cand_hist[c, a] = 0.0
                    continue
                cpx = pos[i, 0] - dist * nx
                cpy = pos[i, 1] - dist * ny
                cpz = pos[i, 2] - dist * nz
                if prim_group[k] >= 0:
                    if _mesh_duplicate(i, c_signed, cand_start, cand_prim, ptypes, world,
                                       prim_group, prim_active, rad, pos, cpx, cpy, cpz, dist,
                                       1e-9 + 1e-6 * rad[i]):
                        for a in range(6):
                            cand_hist[c, a] = 0.0
                        continue
                li = dist
                t = prim_owner[k]
                wvx = 0.0
                wvy = 0.0
                wvz = 0.0
                wwx = 0.0
                wwy = 0.0
                wwz = 0.0
                rx = 0.0
                ry = 0.0
                rz = 0.0
                if t >= 0:
                    rx = cpx - tool_x[t, 0]
                    ry = cpy - tool_x[t, 1]
                    rz = cpz - tool_x[t, 2]
                    wwx = tool_w[t, 0]
                    wwy = tool_w[t, 1]
                    wwz = tool_w[t, 2]
                    wvx = tool_v[t, 0] + wwy * rz - wwz * ry
                    wvy = tool_v[t, 1] + wwz * rx - wwx * rz
                    wvz = tool_v[t, 2] + wwx * ry - wwy * rx
                cix = omg[i, 1] * nz - omg[i, 2] * ny
                ciy = omg[i, 2] * nx - omg[i, 0] * nz
                ciz = omg[i, 0] * ny - omg[i, 1] * nx
                vx = vel[i, 0] - li * cix - wvx
                vy = vel[i, 1] - li * ciy - wvy
                vz = vel[i, 2] - li * ciz - wvz
                fn, ftx, fty, ftz, mrx, mry, mrz, sx, sy, sz, hx, hy, hz, _b = contact_law(
                    law_row(table, mati, np.uint64(prim_mat[k])), delta, nx, ny, nz, vx, vy, vz,
                    omg[i, 0] - wwx, omg[i, 1] - wwy, omg[i, 2] - wwz, rad[i], 0.0, mass[i], dt,
                    cand_hist[c, 0], cand_hist[c, 1], cand_hist[c, 2], cand_hist[c, 3],
                    cand_hist[c, 4], cand_hist[c, 5], 0, 0.0)
                cand_hist[c, 0] = sx
                cand_hist[c, 1] = sy
                cand_hist[c, 2] = sz
                cand_hist[c, 3] = hx
                cand_hist[c, 4] = hy
                cand_hist[c, 5] = hz
                cfx = fn * nx + ftx
                cfy = fn * ny + fty
                cfz = fn * nz + ftz
                fx += cfx
                fy += cfy
                fz += cfz
                tx += -li * (ny * ftz - nz * fty) + mrx
                ty += -li * (nz * ftx - nx * ftz) + mry
                tz += -li * (nx * fty - ny * ftx) + mrz
                cand_out[c, 0] = -cfx
                cand_out[c, 1] = -cfy
                cand_out[c, 2] = -cfz
                # torque on the tool about its reference point: r x (-F) - M_r
                cand_out[c, 3] = -(ry * cfz - rz * cfy) - mrx
                cand_out[c, 4] = -(rz * cfx - rx * cfz) - mry
                cand_out[c, 5] = -(rx * cfy - ry * cfx) - mrz
            if local_damping > 0.0:
                fx -= local_damping * abs(fx) * np.sign(vel[i, 0])
                fy -= local_damping * abs(fy) * np.sign(vel[i, 1])
                fz -= local_damping * abs(fz) * np.sign(vel[i, 2])
                tx -= local_damping * abs(tx) * np.sign(omg[i, 0])
                ty -= local_damping * abs(ty) * np.sign(omg[i, 1])
                tz -= local_damping * abs(tz) * np.sign(omg[i, 2])
            force[i, 0] = fx
            force[i, 1] = fy
            force[i, 2] = fz
            torque[i, 0] = tx
            torque[i, 1] = ty
            torque[i, 2] = tz
            a = 0.5 * dt * inv_mass[i]
            b = 0.5 * dt * inv_inertia[i]
            vel[i, 0] += a * fx
            vel[i, 1] += a * fy
            vel[i, 2] += a * fz
            omg[i, 0] += b * tx
            omg[i, 1] += b * ty
            omg[i, 2] += b * tz

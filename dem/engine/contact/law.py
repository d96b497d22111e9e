"""One contact's law, composed of the sub-models, and the pair table's law columns."""
from __future__ import annotations

from numba import njit

from dem.engine.contact.bond import BOND_BROKEN, BOND_INTACT, bond_breaks
from dem.engine.contact.cohesion import sjkr_force
from dem.engine.contact.normal import contact_radius, dashpot_coefficient, elastic_force, hertz_elastic
from dem.engine.contact.rolling import rolling_moment
from dem.engine.contact.tangential import coulomb_cap, spring_force, tangential_stiffness
from dem.engine.materials import (CAPS_LIGGGHTS, COL_BOND_SHEAR, COL_BOND_TENSILE, COL_CAPS,
                                  COL_COHESION, COL_DAMP, COL_KN, COL_KS, COL_MODEL, COL_MU,
                                  COL_MU_ROLL, COL_ROLL_MODEL, COL_TANGENTIAL_DAMP_RATIO,
                                  MODEL_LINEAR, ROLL_CONSTANT)

#: the columns of the pair table that make up one material pair's law, in the order of the
#: tuple :func:`contact_law` takes (:func:`law_row`)
LAW_COLS = (COL_MODEL, COL_KN, COL_KS, COL_DAMP, COL_TANGENTIAL_DAMP_RATIO, COL_BOND_TENSILE,
            COL_BOND_SHEAR, COL_MU, COL_COHESION, COL_MU_ROLL, COL_ROLL_MODEL, COL_CAPS)
LAW_SIZE = len(LAW_COLS)


@njit(cache=True, inline="always")
def law_row(table, mi, mj):
    """The law of materials mi, mj (row ``table[mi, mj]`` of the pair table) as the tuple
    :func:`contact_law` takes (columns :data:`LAW_COLS`)."""
    return (table[mi, mj, COL_MODEL], table[mi, mj, COL_KN], table[mi, mj, COL_KS],
            table[mi, mj, COL_DAMP], table[mi, mj, COL_TANGENTIAL_DAMP_RATIO],
            table[mi, mj, COL_BOND_TENSILE], table[mi, mj, COL_BOND_SHEAR],
            table[mi, mj, COL_MU], table[mi, mj, COL_COHESION], table[mi, mj, COL_MU_ROLL],
            table[mi, mj, COL_ROLL_MODEL], table[mi, mj, COL_CAPS])


@njit(cache=True, inline="always")
def contact_law(law, delta, nx, ny, nz, vx, vy, vz, wx, wy, wz, r_eff, inv_rsum, m_eff, dt,
                sx, sy, sz, rx, ry, rz, bond, ref):
    """One contact's forces and its new state (the sub-models: :mod:`dem.engine.contact`).

    ``law`` is the material pair's law (:func:`law_row`). ``inv_rsum`` is 1 / (Ri + Rj) (1/m),
    0 for a wall (cohesion area, :func:`sjkr_area`). ``(sx, sy, sz)`` is the tangential
    spring displacement (m) and ``(rx, ry, rz)`` the rolling moment (N m) of the last step,
    ``bond`` the bond state (BOND_NONE, BOND_INTACT, BOND_BROKEN, as a number) and ``ref`` an
    intact bond's installation overlap (m). Returns ``(fn, ftx, fty, ftz, mrx, mry, mrz, sx, sy,
    sz, rx, ry, rz, bond)``: the normal force on i along n, the tangential force and rolling
    moment on i, the new history and bond state (float64). A contact that is apart (delta <= 0)
    and not held by an intact bond gets zeros, its history too.

    Written without branches (every case is computed, then selected), so that a loop over many
    contacts whose inputs lie in one buffer compiles to vector instructions (the pair kernel's
    law pass, :func:`dem.engine.pair_kernel._pair_laws`; compile the caller with ``error_model="numpy"``: a
    division that may raise is an exit that keeps the loop scalar)."""
    (model, k_normal, k_shear, damp, tangential_damp_ratio, tensile, shear, mu, cohesion,
     mu_r, roll_model, caps) = law
    # k_normal: linear kn (N/m), hertz E* (Pa); k_shear: linear ks (N/m), hertz G* (Pa)
    linear = model == MODEL_LINEAR
    constant = roll_model == ROLL_CONSTANT
    peer_caps = caps == CAPS_LIGGGHTS
    intact = bond == BOND_INTACT
    ref = ref if intact else 0.0
    dpos = delta if delta > 0.0 else 0.0

    vn = vx * nx + vy * ny + vz * nz
    vtx = vx - vn * nx
    vty = vy - vn * ny
    vtz = vz - vn * nz

    sq = contact_radius(r_eff, dpos)
    hertz_fn = hertz_elastic(k_normal, sq, dpos)
    cn = dashpot_coefficient(linear, damp, m_eff, k_normal, sq)
    kt = tangential_stiffness(linear, k_shear, sq)
    ct = 0.0 if linear else cn * tangential_damp_ratio      # ct/cn = sqrt(kt / (2 E* a))
    fn_el = elastic_force(linear, k_normal, delta, ref, hertz_fn)

    ftx, fty, ftz, sx, sy, sz = spring_force(kt, ct, sx, sy, sz, nx, ny, nz, vtx, vty, vtz, dt)

    breaks, bonded = bond_breaks(intact, fn_el, kt, sx, sy, sz, tensile, shear)
    fn_el = (k_normal * delta if linear else hertz_fn) if breaks else fn_el
    bond = BOND_BROKEN if breaks else bond

    fn = fn_el - cn * vn
    ftx, fty, ftz, sx, sy, sz = coulomb_cap(mu, fn, kt, bonded, ftx, fty, ftz, sx, sy, sz, peer_caps)
    # the rolling cap's normal force: the elastic part (ours) or |Fn| with its dashpot (LIGGGHTS)
    fn_roll = abs(fn) if peer_caps else fn_el
    fn -= sjkr_force(cohesion, dpos, r_eff, inv_rsum)
    mrx, mry, mrz, rx, ry, rz = rolling_moment(mu_r, constant, r_eff, fn_roll, kt, dt, wx, wy, wz,
                                               nx, ny, nz, rx, ry, rz)

    # apart and not held by a bond: no force, no history
    on = (delta > 0.0) | bonded
    z = 1.0 if on else 0.0
    return (fn * z, ftx * z, fty * z, ftz * z, mrx * z, mry * z, mrz * z,
            sx * z, sy * z, sz * z, rx * z, ry * z, rz * z, bond)

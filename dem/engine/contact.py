"""Contact force laws as compiled kernels, shared by particle-particle and particle-wall contacts.

Conventions (all SI): ``n`` is the unit normal pointing from the partner (particle j or wall)
towards particle i; ``delta`` is the overlap (m, > 0 when touching); ``v`` is the velocity of
i's contact point relative to the partner's (m/s); ``w`` is omega_i - omega_partner (rad/s).
The kernel returns the normal force on i along n (positive = repulsive), the tangential force on i
and the rolling moment on i; the caller applies the reactions to the partner.

Sub-models, each a few lines below:
* normal elastic: linear ``kn delta`` or Hertz ``4/3 E* sqrt(R*) delta^(3/2)``;
* normal dashpot: linear ``2 zeta sqrt(m* kn) v_n``, Hertz ``alpha sqrt(m* K) delta^(1/4) v_n``;
  the dashpot is not clipped (the total normal force may pull slightly at the end of a contact,
  which is what the closed-form restitution assumes);
* tangential: spring history xi kept in the current tangent plane (projected and rescaled to its
  old length each step), ``Ft = -kt xi - ct v_t`` with kt = ks (linear) or 8 G* sqrt(R* delta)
  (Mindlin no-slip); Coulomb cap |Ft| <= mu * max(Fn, 0), on which xi is rescaled (slip);
* rolling resistance, elastic-plastic spring (PFC rrlinear / LIGGGHTS epsd2): moment history
  M_r += -k_r w_t dt with k_r = kt R*^2, capped at mu_r R* Fn_elastic; or constant directional
  torque (LIGGGHTS cdt): M_r = -mu_r R* Fn_elastic w_t / |w_t|, no history;
* SJKR cohesion (LIGGGHTS ``cohesion sjkr``): an attraction ``k_coh A`` while touching (re-forms
  on every contact), A the area of the circle where the two surfaces cut: with d = Ri + Rj - delta,
  ``A = pi/(4 d^2) (d+Ri+Rj)(d+Ri-Rj)(d-Ri+Rj)(Ri+Rj-d)``, computed as :func:`sjkr_area` from
  R* and u = 1/(Ri + Rj); a wall is u = 0 (Rj infinite): ``A = pi delta (2 R - delta)``;
  small overlaps give ``2 pi R* delta``;
* contact bond (linear model): while intact the normal spring also carries tension about the
  installation overlap ``ref`` (<= 0 for bonds installed across a small gap), the shear spring has
  no slip; the bond breaks for good when the tension exceeds ``bond_tensile_N`` or the shear force
  exceeds ``bond_shear_N``; the contact then continues as an ordinary frictional one.
"""
from __future__ import annotations

import math

from numba import njit

from dem.engine.materials import (COL_BOND_SHEAR, COL_BOND_TENSILE, COL_COHESION, COL_DAMP, COL_KN, COL_KS,
                        COL_MODEL, COL_MU, COL_MU_ROLL, COL_ROLL_MODEL, COL_TANGENTIAL_DAMP_RATIO,
                        MODEL_LINEAR, ROLL_CONSTANT)

BOND_NONE = 0
BOND_INTACT = 1
BOND_BROKEN = 2


@njit(cache=True, inline="always")
def _project(sx, sy, sz, nx, ny, nz):
    """The history vector s rotated into the plane normal to n, keeping its length (zero stays
    zero; a vector along n becomes zero)."""
    old2 = sx * sx + sy * sy + sz * sz
    sn = sx * nx + sy * ny + sz * nz
    sx -= sn * nx
    sy -= sn * ny
    sz -= sn * nz
    new2 = sx * sx + sy * sy + sz * sz
    f = math.sqrt(old2 / new2) if new2 > 0.0 else 1.0
    return sx * f, sy * f, sz * f


#: the columns of the pair table that make up one material pair's law, in the order of the
#: tuple :func:`contact_law` takes (:func:`law_row`)
LAW_COLS = (COL_MODEL, COL_KN, COL_KS, COL_DAMP, COL_TANGENTIAL_DAMP_RATIO, COL_BOND_TENSILE,
            COL_BOND_SHEAR, COL_MU, COL_COHESION, COL_MU_ROLL, COL_ROLL_MODEL)
LAW_SIZE = len(LAW_COLS)


@njit(cache=True, inline="always")
def law_row(table, mi, mj):
    """The law of materials mi, mj (row ``table[mi, mj]`` of the pair table) as the tuple
    :func:`contact_law` takes (columns :data:`LAW_COLS`)."""
    return (table[mi, mj, COL_MODEL], table[mi, mj, COL_KN], table[mi, mj, COL_KS],
            table[mi, mj, COL_DAMP], table[mi, mj, COL_TANGENTIAL_DAMP_RATIO],
            table[mi, mj, COL_BOND_TENSILE], table[mi, mj, COL_BOND_SHEAR],
            table[mi, mj, COL_MU], table[mi, mj, COL_COHESION], table[mi, mj, COL_MU_ROLL],
            table[mi, mj, COL_ROLL_MODEL])


@njit(cache=True, inline="always")
def sjkr_area(delta, r_eff, inv_rsum):
    """Area (m2) of the circle where two spheres overlapping by ``delta`` (m) intersect, from
    R* = Ri Rj / (Ri + Rj) and ``inv_rsum`` = 1 / (Ri + Rj) (1/m); ``inv_rsum = 0`` is a sphere of
    radius R* cut by a plane. Equal to LIGGGHTS' ``-pi/4 (d-Ri-Rj)(d+Ri-Rj)(d-Ri+Rj)(d+Ri+Rj) / d^2`` (with
    d = Ri + Rj - delta, Ri Rj = R* (Ri + Rj)) and, at u = 0, to its wall's ``pi (R^2 - d^2)``."""
    e = delta * inv_rsum
    return math.pi * delta * (4.0 * r_eff - 2.0 * delta + delta * e) * (2.0 - e) / (
        4.0 * (1.0 - e) * (1.0 - e))


@njit(cache=True, inline="always")
def contact_law(law, delta, nx, ny, nz, vx, vy, vz, wx, wy, wz, r_eff, inv_rsum, m_eff, dt,
                sx, sy, sz, rx, ry, rz, bond, ref):
    """One contact's forces and its new state (see the module docstring for the laws).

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
    law pass, :func:`kernels._pair_laws`; compile the caller with ``error_model="numpy"``: a
    division that may raise is an exit that keeps the loop scalar)."""
    (model, k_normal, k_shear, damp, tangential_damp_ratio, tensile, shear, mu, cohesion,
     mu_r, roll_model) = law
    # k_normal: linear kn (N/m), hertz E* (Pa); k_shear: linear ks (N/m), hertz G* (Pa)
    linear = model == MODEL_LINEAR
    constant = roll_model == ROLL_CONSTANT
    intact = bond == BOND_INTACT
    ref = ref if intact else 0.0
    dpos = delta if delta > 0.0 else 0.0

    vn = vx * nx + vy * ny + vz * nz
    vtx = vx - vn * nx
    vty = vy - vn * ny
    vtz = vz - vn * nz

    # Hertz: sq = contact radius a = sqrt(R* delta); alpha sqrt(m* K) delta^(1/4) with
    # K = 4/3 E* sqrt(R*) equals alpha sqrt(4/3 E* m*) sqrt(a); ct/cn = sqrt(kt / (2 E* a))
    sq = math.sqrt(r_eff * dpos)
    hertz_fn = 4.0 / 3.0 * k_normal * sq * dpos
    cn = 2.0 * damp * math.sqrt(m_eff * k_normal) if linear else \
        damp * math.sqrt(4.0 / 3.0 * k_normal * m_eff * sq)
    kt = k_shear if linear else 8.0 * k_shear * sq
    ct = 0.0 if linear else cn * tangential_damp_ratio
    fn_el = k_normal * (delta - ref) if linear else hertz_fn

    sx, sy, sz = _project(sx, sy, sz, nx, ny, nz)
    sx += vtx * dt
    sy += vty * dt
    sz += vtz * dt
    ftx = -kt * sx - ct * vtx
    fty = -kt * sy - ct * vty
    ftz = -kt * sz - ct * vtz

    # an intact bond breaks for good on tension above its tensile strength or shear above its
    # shear strength; the contact then goes on as an ordinary one (no tension, Coulomb)
    fs = kt * math.sqrt(sx * sx + sy * sy + sz * sz)
    # (& and | on the conditions, not "and"/"or": no short-circuit branches)
    breaks = intact & ((-fn_el > tensile) | (fs > shear))
    bonded = intact & (not breaks)
    fn_el = (k_normal * delta if linear else hertz_fn) if breaks else fn_el
    bond = BOND_BROKEN if breaks else bond

    fn = fn_el - cn * vn
    # Coulomb cap (not while bonded): the spring is rescaled onto the cap (slip)
    cap = mu * (fn if fn > 0.0 else 0.0)
    ft2 = ftx * ftx + fty * fty + ftz * ftz
    s2 = sx * sx + sy * sy + sz * sz
    slip = (not bonded) & (ft2 > cap * cap)
    spring_slip = slip & (s2 > 0.0) & (kt > 0.0)
    g = cap / (kt * math.sqrt(s2)) if spring_slip else 1.0
    sx *= g
    sy *= g
    sz *= g
    h = cap / math.sqrt(ft2) if slip & (not spring_slip) else 1.0
    ftx = -kt * sx if spring_slip else ftx * h
    fty = -kt * sy if spring_slip else fty * h
    ftz = -kt * sz if spring_slip else ftz * h

    fn -= cohesion * sjkr_area(dpos, r_eff, inv_rsum)

    # rolling resistance on the rolling part of the relative angular velocity (the twist
    # about n is left out): constant torque against it, or the elastic-plastic spring
    wn = wx * nx + wy * ny + wz * nz
    wtx = wx - wn * nx
    wty = wy - wn * ny
    wtz = wz - wn * nz
    mcap = mu_r * r_eff * (fn_el if fn_el > 0.0 else 0.0)
    wt = math.sqrt(wtx * wtx + wty * wty + wtz * wtz)
    c = -mcap / wt if wt > 0.0 else 0.0
    qx, qy, qz = _project(rx, ry, rz, nx, ny, nz)
    kr_dt = kt * r_eff * r_eff * dt
    qx -= kr_dt * wtx
    qy -= kr_dt * wty
    qz -= kr_dt * wtz
    m2 = qx * qx + qy * qy + qz * qz
    e = mcap / math.sqrt(m2) if m2 > mcap * mcap else 1.0
    qx *= e
    qy *= e
    qz *= e
    rolling = mu_r > 0.0
    spring = rolling & (not constant)
    mrx = (c * wtx if constant else qx) if rolling else 0.0
    mry = (c * wty if constant else qy) if rolling else 0.0
    mrz = (c * wtz if constant else qz) if rolling else 0.0
    rx = qx if spring else rx
    ry = qy if spring else ry
    rz = qz if spring else rz

    # apart and not held by a bond: no force, no history
    on = (delta > 0.0) | bonded
    z = 1.0 if on else 0.0
    return (fn * z, ftx * z, fty * z, ftz * z, mrx * z, mry * z, mrz * z,
            sx * z, sy * z, sz * z, rx * z, ry * z, rz * z, bond)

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
* SJKR cohesion: an attraction ``k_coh pi R* delta`` on every contact (re-forms on every contact);
* contact bond (linear model): while intact the normal spring also carries tension about the
  installation overlap ``ref`` (<= 0 for bonds installed across a small gap), the shear spring has
  no slip; the bond breaks for good when the tension exceeds ``bond_tensile_N`` or the shear force
  exceeds ``bond_shear_N``; the contact then continues as an ordinary frictional one.
"""
from __future__ import annotations

import math

from numba import njit

from .materials import (COL_BOND_SHEAR, COL_BOND_TENSILE, COL_COHESION, COL_DAMP, COL_KN, COL_KS,
                        COL_MODEL, COL_MU, COL_MU_ROLL, COL_ROLL_MODEL, COL_TANGENTIAL_DAMP_RATIO,
                        MODEL_LINEAR, ROLL_CONSTANT)

BOND_NONE = 0
BOND_INTACT = 1
BOND_BROKEN = 2


@njit(cache=True, inline="always")
def _project_history(hist, p, o, nx, ny, nz):
    """Rotate the history vector hist[p, o:o+3] into the plane normal to n, keeping its length."""
    sx = hist[p, o]
    sy = hist[p, o + 1]
    sz = hist[p, o + 2]
    old2 = sx * sx + sy * sy + sz * sz
    if old2 == 0.0:
        return 0.0, 0.0, 0.0
    sn = sx * nx + sy * ny + sz * nz
    sx -= sn * nx
    sy -= sn * ny
    sz -= sn * nz
    new2 = sx * sx + sy * sy + sz * sz
    if new2 > 0.0:
        f = math.sqrt(old2 / new2)
        sx *= f
        sy *= f
        sz *= f
    return sx, sy, sz


@njit(cache=True, inline="always")
def contact_force(table, mi, mj, delta, nx, ny, nz, vx, vy, vz, wx, wy, wz, r_eff, m_eff, dt,
                  hist, p, bond_state, bond_ref):
    """Return (fn, ftx, fty, ftz, mrx, mry, mrz, broke) for contact ``p`` (see module docstring).

    The law is row ``table[mi, mj]`` of the pair table (read in place: no array view is made in
    the inner loop).

    ``hist[p, 0:3]`` is the tangential spring displacement (m), ``hist[p, 3:6]`` the rolling
    moment (N m). ``bond_state``/``bond_ref`` may be empty arrays for contacts without bonds.
    """
    bonded = False
    ref = 0.0
    if bond_state.shape[0] > 0:
        if bond_state[p] == BOND_INTACT:
            bonded = True
            ref = bond_ref[p]
    if delta <= 0.0 and not bonded:
        for k in range(6):
            hist[p, k] = 0.0
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0

    vn = vx * nx + vy * ny + vz * nz
    vtx = vx - vn * nx
    vty = vy - vn * ny
    vtz = vz - vn * nz

    linear = table[mi, mj, COL_MODEL] == MODEL_LINEAR
    if linear:
        kn = table[mi, mj, COL_KN]
        kt = table[mi, mj, COL_KS]
        cn = 2.0 * table[mi, mj, COL_DAMP] * math.sqrt(m_eff * kn)
        ct = 0.0
        fn_el = kn * (delta - ref)
    else:
        # sq = contact radius a = sqrt(R* delta); alpha sqrt(m* K) delta^(1/4) with
        # K = 4/3 E* sqrt(R*) equals alpha sqrt(4/3 E* m*) sqrt(a); ct/cn = sqrt(kt / (2 E* a))
        dpos = delta if delta > 0.0 else 0.0
        sq = math.sqrt(r_eff * dpos)
        e_star = table[mi, mj, COL_KN]
        fn_el = 4.0 / 3.0 * e_star * sq * dpos
        cn = table[mi, mj, COL_DAMP] * math.sqrt(4.0 / 3.0 * e_star * m_eff * sq)
        kt = 8.0 * table[mi, mj, COL_KS] * sq
        ct = cn * table[mi, mj, COL_TANGENTIAL_DAMP_RATIO]
    fn_d = -cn * vn

    sx, sy, sz = _project_history(hist, p, 0, nx, ny, nz)
    sx += vtx * dt
    sy += vty * dt
    sz += vtz * dt
    ftx = -kt * sx - ct * vtx
    fty = -kt * sy - ct * vty
    ftz = -kt * sz - ct * vtz

    broke = 0
    if bonded:
        fs = kt * math.sqrt(sx * sx + sy * sy + sz * sz)
        if -fn_el > table[mi, mj, COL_BOND_TENSILE] or fs > table[mi, mj, COL_BOND_SHEAR]:
            bonded = False
            broke = 1
            bond_state[p] = BOND_BROKEN
            if delta <= 0.0:
                for k in range(6):
                    hist[p, k] = 0.0
                return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, broke
            fn_el = kn * delta

    fn = fn_el + fn_d
    if not bonded:
        cap = table[mi, mj, COL_MU] * (fn if fn > 0.0 else 0.0)
        ft2 = ftx * ftx + fty * fty + ftz * ftz
        if ft2 > cap * cap:
            s2 = sx * sx + sy * sy + sz * sz
            if s2 > 0.0 and kt > 0.0:
                f = cap / (kt * math.sqrt(s2))
                sx *= f
                sy *= f
                sz *= f
                ftx = -kt * sx
                fty = -kt * sy
                ftz = -kt * sz
            else:
                f = cap / math.sqrt(ft2)
                ftx *= f
                fty *= f
                ftz *= f
    hist[p, 0] = sx
    hist[p, 1] = sy
    hist[p, 2] = sz

    coh = table[mi, mj, COL_COHESION]
    if coh > 0.0 and delta > 0.0:
        fn -= coh * math.pi * r_eff * delta

    mrx = 0.0
    mry = 0.0
    mrz = 0.0
    mu_r = table[mi, mj, COL_MU_ROLL]
    if mu_r > 0.0:
        # rolling part of the relative angular velocity (the twist about n is left out)
        wn = wx * nx + wy * ny + wz * nz
        wtx = wx - wn * nx
        wty = wy - wn * ny
        wtz = wz - wn * nz
        mcap = mu_r * r_eff * (fn_el if fn_el > 0.0 else 0.0)
        if table[mi, mj, COL_ROLL_MODEL] == ROLL_CONSTANT:
            wt = math.sqrt(wtx * wtx + wty * wty + wtz * wtz)
            if wt > 0.0:
                mrx = -mcap / wt * wtx
                mry = -mcap / wt * wty
                mrz = -mcap / wt * wtz
        else:
            mrx, mry, mrz = _project_history(hist, p, 3, nx, ny, nz)
            kr = kt * r_eff * r_eff
            mrx -= kr * wtx * dt
            mry -= kr * wty * dt
            mrz -= kr * wtz * dt
            m2 = mrx * mrx + mry * mry + mrz * mrz
            if m2 > mcap * mcap:
                f = mcap / math.sqrt(m2)
                mrx *= f
                mry *= f
                mrz *= f
            hist[p, 3] = mrx
            hist[p, 4] = mry
            hist[p, 5] = mrz
    return fn, ftx, fty, ftz, mrx, mry, mrz, broke

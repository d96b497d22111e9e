"""Rolling resistance on the rolling part of the relative angular velocity (twist left out).

Elastic-plastic spring (PFC rrlinear / LIGGGHTS epsd2): moment history ``M_r += -k_r w_t dt``
with ``k_r = kt R*^2``, capped at ``mu_r R* Fn_elastic``; or constant directional torque
(LIGGGHTS cdt): ``M_r = -mu_r R* Fn_elastic w_t / |w_t|``, no history.
"""
from __future__ import annotations

import math

from numba import njit

from dem.engine.contact.history import project


@njit(cache=True, inline="always")
def rolling_moment(mu_r, constant, r_eff, fn_el, kt, dt, wx, wy, wz, nx, ny, nz, rx, ry, rz):
    """``(mrx, mry, mrz, rx, ry, rz)``: the rolling moment on i (N m) and the new moment
    history (unchanged with the constant-torque model or mu_r = 0)."""
    wn = wx * nx + wy * ny + wz * nz
    wtx = wx - wn * nx
    wty = wy - wn * ny
    wtz = wz - wn * nz
    mcap = mu_r * r_eff * (fn_el if fn_el > 0.0 else 0.0)
    wt = math.sqrt(wtx * wtx + wty * wty + wtz * wtz)
    c = -mcap / wt if wt > 0.0 else 0.0
    qx, qy, qz = project(rx, ry, rz, nx, ny, nz)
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
    return mrx, mry, mrz, rx, ry, rz

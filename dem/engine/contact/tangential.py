"""Tangential force: a spring history in the tangent plane, a dashpot, the Coulomb cap.

``Ft = -kt xi - ct v_t`` with kt = ks (linear) or 8 G* sqrt(R* delta) (Mindlin, no slip); the
history xi is kept in the current tangent plane (projected, its length kept) and grows by
v_t dt. On the cap |Ft| <= mu max(Fn, 0) the spring is rescaled onto the cap (slip).
"""
from __future__ import annotations

import math

from numba import njit

from dem.engine.contact.history import project


@njit(cache=True, inline="always")
def tangential_stiffness(linear, k_shear, sq):
    """kt (N/m): ks (linear, ``k_shear`` in N/m) or 8 G* a (Hertz, ``k_shear`` = G* in Pa)."""
    return k_shear if linear else 8.0 * k_shear * sq


@njit(cache=True, inline="always")
def spring_force(kt, ct, sx, sy, sz, nx, ny, nz, vtx, vty, vtz, dt):
    """The history advanced by one step and the tangential force before the cap:
    ``(ftx, fty, ftz, sx, sy, sz)``."""
    sx, sy, sz = project(sx, sy, sz, nx, ny, nz)
    sx += vtx * dt
    sy += vty * dt
    sz += vtz * dt
    ftx = -kt * sx - ct * vtx
    fty = -kt * sy - ct * vty
    ftz = -kt * sz - ct * vtz
    return ftx, fty, ftz, sx, sy, sz


@njit(cache=True, inline="always")
def coulomb_cap(mu, fn, kt, bonded, ftx, fty, ftz, sx, sy, sz, peer_caps):
    """The tangential force and history after the Coulomb cap (none while ``bonded``):
    ``(ftx, fty, ftz, sx, sy, sz)``. Ours: mu max(fn, 0), tested on the whole tangential force;
    ``peer_caps`` (LIGGGHTS 3.8): mu |fn|, tested on the spring force kt |xi| alone."""
    cap = mu * (abs(fn) if peer_caps else (fn if fn > 0.0 else 0.0))
    ft2 = ftx * ftx + fty * fty + ftz * ftz
    s2 = sx * sx + sy * sy + sz * sz
    tested = kt * kt * s2 if peer_caps else ft2
    slip = (not bonded) & (tested > cap * cap)
    spring_slip = slip & (s2 > 0.0) & (kt > 0.0)
    g = cap / (kt * math.sqrt(s2)) if spring_slip else 1.0
    sx *= g
    sy *= g
    sz *= g
    h = cap / math.sqrt(ft2) if slip & (not spring_slip) else 1.0
    ftx = -kt * sx if spring_slip else ftx * h
    fty = -kt * sy if spring_slip else fty * h
    ftz = -kt * sz if spring_slip else ftz * h
    return ftx, fty, ftz, sx, sy, sz

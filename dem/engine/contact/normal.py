"""Normal force: elastic part and dashpot (linear or Hertz; SI units).

Linear: ``kn delta`` and ``2 zeta sqrt(m* kn) v_n``; Hertz: ``4/3 E* sqrt(R*) delta^(3/2)`` and
``alpha sqrt(m* K) delta^(1/4) v_n`` with ``K = 4/3 E* sqrt(R*)`` (:mod:`dem.engine.damping` gives
zeta and alpha from the restitution). The dashpot is not clipped.
"""
from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def contact_radius(r_eff, dpos):
    """Hertz contact radius a = sqrt(R* delta) (m) of a non-negative overlap ``dpos`` (m)."""
    return math.sqrt(r_eff * dpos)


@njit(cache=True, inline="always")
def hertz_elastic(k_normal, sq, dpos):
    """Hertz elastic force (N): 4/3 E* a delta, with ``k_normal`` = E* (Pa) and ``sq`` = a (m)."""
    return 4.0 / 3.0 * k_normal * sq * dpos


@njit(cache=True, inline="always")
def dashpot_coefficient(linear, damp, m_eff, k_normal, sq):
    """Normal dashpot coefficient cn (N s/m): linear 2 zeta sqrt(m* kn); Hertz alpha sqrt(4/3 E*
    m* a), which equals alpha sqrt(m* K) delta^(1/4)."""
    return 2.0 * damp * math.sqrt(m_eff * k_normal) if linear else \
        damp * math.sqrt(4.0 / 3.0 * k_normal * m_eff * sq)


@njit(cache=True, inline="always")
def elastic_force(linear, k_normal, delta, ref, hertz_fn):
    """Elastic normal force (N): linear kn (delta - ref) (``ref`` an intact bond's installation
    overlap, else 0; may pull), Hertz ``hertz_fn``."""
    return k_normal * (delta - ref) if linear else hertz_fn

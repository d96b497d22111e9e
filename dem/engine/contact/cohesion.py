"""SJKR cohesion as LIGGGHTS 3.8 defines it (``cohesion sjkr``).

While touching, an attraction ``k A`` along the normal (re-formed on every contact), k the
cohesion energy density (J/m3) and A the area of the circle where the two surfaces cut: with
d = Ri + Rj - delta, ``A = pi/(4 d^2) (d+Ri+Rj)(d+Ri-Rj)(d-Ri+Rj)(Ri+Rj-d)``, about
``2 pi R* delta`` for small overlaps; a wall (Rj infinite): ``A = pi delta (2 R - delta)``.
"""
from __future__ import annotations

import math

from numba import njit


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
def sjkr_force(cohesion, dpos, r_eff, inv_rsum):
    """The SJKR attraction (N, >= 0; subtract it from the normal force) at overlap ``dpos`` (m)."""
    return cohesion * sjkr_area(dpos, r_eff, inv_rsum)

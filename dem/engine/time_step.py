"""The stability limit of the explicit (velocity Verlet) integration, from materials and laws."""
from __future__ import annotations

import math

import numpy as np

from dem.engine.materials import COL_DEFINED, COL_KN, COL_KS, COL_MODEL, MODEL_LINEAR, rayleigh_time

#: default fraction of the stability limit used when no time step is given
DEFAULT_SAFETY = 0.5
#: coordination number assumed by the linear stability limit (dense packing)
DESIGN_COORDINATION = 6.0
#: tangential spring against the reduced mass 2/7 m* of a rolling sphere pair: k_eff = 3.5 ks
TANGENTIAL_MASS_FACTOR = 3.5
#: a Hertz time step may not exceed this fraction of the Rayleigh time of the smallest particle
HERTZ_LIMIT_FRACTION_OF_RAYLEIGH = 0.3


def stable_time_step(materials, table: np.ndarray, mat: np.ndarray, mass: np.ndarray,
                     rad: np.ndarray) -> float:
    """Stability limit (s) for particles of materials ``mat`` (ids into ``materials``), masses
    ``mass`` (kg) and radii ``rad`` (m) under the pair ``table`` (:func:`materials.pair_table`).

    Linear contacts: ``sqrt(2 m_min / (Z k_eff))`` with ``k_eff = max(kn, 3.5 ks)`` and
    ``Z = 6``. A sphere in a packing with Z contacts has its highest vibration frequency below
    ``sqrt(2 Z k / m)`` (Gershgorin bound of the stiffness matrix), and the tangential spring acts
    on the reduced mass 2/7 m* once rotation is included (hence 3.5 ks); velocity Verlet is stable
    for ``dt < 2 / omega_max``. Z = 6 is a dense packing's mean coordination. For kn = ks this is
    0.31 sqrt(m_min / kn): dense damped packings were seen to gain energy at 0.4-0.5
    sqrt(m/kn). Hertz contacts: 0.3 x the Rayleigh time of the smallest particle.
    """
    limit = math.inf
    for mi in np.unique(mat):
        sel = mat == mi
        m_min = float(mass[sel].min())
        r_min = float(rad[sel].min())
        for mj in range(len(materials)):
            row = table[mi, mj]
            if row[COL_DEFINED] == 0:
                continue
            if row[COL_MODEL] == MODEL_LINEAR:
                k_eff = max(row[COL_KN], TANGENTIAL_MASS_FACTOR * row[COL_KS])
                limit = min(limit, math.sqrt(2.0 * m_min / (DESIGN_COORDINATION * k_eff)))
            else:
                limit = min(limit, HERTZ_LIMIT_FRACTION_OF_RAYLEIGH * rayleigh_time(materials[int(mi)], r_min))
    if not math.isfinite(limit):
        raise ValueError("no contact law defined for the particle materials")
    return limit

"""Map a coefficient of restitution to the viscous damping of the normal contact.

Linear spring-dashpot (F = kn d + c v, c = 2 zeta sqrt(m* kn)): the closed form
``e = exp(-zeta pi / sqrt(1 - zeta^2))`` inverts to ``zeta = -ln e / sqrt(pi^2 + ln^2 e)``.

Hertz with the Tsuji-type dashpot F = K d^(3/2) + alpha sqrt(m* K) d^(1/4) v (K = 4/3 E* sqrt(R*)):
scaling d and t by the impact velocity turns the equation of motion into
``y'' + alpha y^(1/4) y' + y^(3/2) = 0``, so the restitution depends on ``alpha`` alone. We solve
that ODE (contact ends when the overlap returns to zero; the dashpot may pull at the very end,
exactly as in the engine) and invert e(alpha) by root finding, so the engine reproduces the input
restitution instead of the approximate LIGGGHTS relation.
"""
from __future__ import annotations

import math
from functools import lru_cache

from scipy.integrate import solve_ivp
from scipy.optimize import brentq


def linear_damping_ratio(restitution: float) -> float:
    """Damping ratio zeta (dimensionless) giving restitution ``e`` for a linear spring-dashpot."""
    if restitution >= 1.0:
        return 0.0
    ln_e = math.log(restitution)
    return -ln_e / math.sqrt(math.pi**2 + ln_e**2)


def _hertz_restitution(alpha: float) -> float:
    def rhs(_t, s):
        y, yd = s
        yp = max(y, 0.0)
        return [yd, -alpha * yp**0.25 * yd - yp**1.5]

    def leave(t, s):
        return s[0] if t > 1e-6 else 1.0

    leave.terminal = True
    leave.direction = -1
    sol = solve_ivp(rhs, (0.0, 50.0), [0.0, 1.0], events=leave, method="DOP853", rtol=1e-10,
                    atol=1e-12)
    if sol.t_events[0].size == 0:
        return 0.0
    return -float(sol.y_events[0][0][1])


@lru_cache(maxsize=256)
def hertz_damping_alpha(restitution: float) -> float:
    """Dimensionless dashpot coefficient alpha giving restitution ``e`` for the Hertz contact."""
    if restitution >= 1.0:
        return 0.0
    return brentq(lambda a: _hertz_restitution(a) - restitution, 0.0, 20.0, xtol=1e-12, rtol=1e-10)

"""History vectors kept in the contact's tangent plane."""
from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def project(sx, sy, sz, nx, ny, nz):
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

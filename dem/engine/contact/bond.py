"""Contact bonds (linear model): tension and shear carried until a strength is exceeded.

While intact the normal spring also carries tension about the installation overlap ``ref``
(<= 0 for bonds installed across a small gap) and the shear spring has no slip; the bond breaks
for good when the tension exceeds ``bond_tensile_N`` or the shear force exceeds ``bond_shear_N``;
the contact then continues as an ordinary frictional one.
"""
from __future__ import annotations

import math

from numba import njit

BOND_NONE = 0
BOND_INTACT = 1
BOND_BROKEN = 2


@njit(cache=True, inline="always")
def bond_breaks(intact, fn_el, kt, sx, sy, sz, tensile, shear):
    """``(breaks, bonded)``: whether an intact bond breaks at this step (tension -fn_el above
    ``tensile`` N, or shear kt |xi| above ``shear`` N), and whether it still holds after it."""
    fs = kt * math.sqrt(sx * sx + sy * sy + sz * sz)
    # (& and | on the conditions, not "and"/"or": no short-circuit branches)
    breaks = intact & ((-fn_el > tensile) | (fs > shear))
    bonded = intact & (not breaks)
    return breaks, bonded

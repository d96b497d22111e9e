"""The search space: which card contact fields a calibration varies, and over what range.

Defaults (``DEFAULT_SPACE``): contact-bond tensile and shear strength (N, log), the
particle-particle friction coefficient (linear), the normal and shear stiffness (N/m, log).
Rolling resistance (``rolling_friction``, linear) joins when asked (``--rolling``).  Any
range is overridable with ``--param NAME=LO:HI[:log|:lin]``; ``--param NAME=fixed`` drops a
default parameter from the search (it keeps its card value).

Every name is a field of the card's ``contact`` object, so a trial's card is
``card_in.with_values(**params)``; particle sizes and density always come from the input card.
"""
from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass

from calib.fit.targets import TargetError

__all__ = ["Param", "DEFAULT_SPACE", "ROLLING", "build_space", "space_to_dict", "space_from_dict",
           "suggest"]


@dataclass(frozen=True)
class Param:
    name: str
    lo: float
    hi: float
    log: bool = False
    unit: str = ""

    def contains(self, v: float) -> bool:
        return self.lo <= v <= self.hi

    def normalised(self, v: float) -> float:
        """Position of v in [0, 1] over the range (log ranges in log space)."""
        if self.log:
            return (math.log(v) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (v - self.lo) / (self.hi - self.lo)


DEFAULT_SPACE = (
    Param("bond_tensile_N", 1e-5, 1e-1, True, "N"),
    Param("bond_shear_N", 1e-5, 1e-1, True, "N"),
    Param("friction", 0.1, 1.2, False, ""),
    Param("kn_N_per_m", 2e3, 5e4, True, "N/m"),
    Param("ks_N_per_m", 1e3, 5e4, True, "N/m"),
)
ROLLING = Param("rolling_friction", 0.0, 0.5, False, "")

_PARAM_RE = re.compile(r"^\s*([a-z_A-Z]+)\s*=\s*(?:(fixed)|([0-9.eE+-]+)\s*:\s*([0-9.eE+-]+)(?:\s*:\s*(log|lin))?)\s*$")
_CONTACT_FIELDS = {"bond_tensile_N", "bond_shear_N", "friction", "kn_N_per_m", "ks_N_per_m",
                   "rolling_friction", "restitution", "cohesion_energy_density_J_per_m3"}


def build_space(overrides=(), rolling: bool = False, card=None) -> list[Param]:
    """Default space (+ rolling), with ``NAME=LO:HI[:log|lin]`` / ``NAME=fixed`` overrides."""
    space = {p.name: p for p in DEFAULT_SPACE}
    if rolling:
        space[ROLLING.name] = ROLLING
    for text in overrides or ():
        m = _PARAM_RE.match(text)
        if not m:
            raise TargetError(f"bad --param {text!r}: expected NAME=LO:HI[:log|lin] or NAME=fixed")
        name = m.group(1)
        if name not in _CONTACT_FIELDS:
            raise TargetError(f"--param {name}: not a searchable contact field "
                              f"({', '.join(sorted(_CONTACT_FIELDS))})")
        if m.group(2):
            space.pop(name, None)
            continue
        try:
            lo, hi = float(m.group(3)), float(m.group(4))
        except ValueError:
            raise TargetError(f"bad number in --param {text!r}") from None
        base = space.get(name)
        log = (m.group(5) == "log") if m.group(5) else (base.log if base else False)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise TargetError(f"--param {name}: need LO < HI, got {lo:g}:{hi:g}")
        if log and lo <= 0:
            raise TargetError(f"--param {name}: a log range needs LO > 0, got {lo:g}")
        if lo < 0:
            raise TargetError(f"--param {name}: negative values are not allowed, got {lo:g}")
        space[name] = Param(name, lo, hi, log, base.unit if base else "")
    if card is not None and card.data["contact"]["model"] != "linear":
        for k in ("kn_N_per_m", "ks_N_per_m"):
            space.pop(k, None)
    if not space:
        raise TargetError("the search space is empty (every parameter fixed)")
    return list(space.values())


def space_to_dict(space) -> list[dict]:
    return [asdict(p) for p in space]


def space_from_dict(items) -> list[Param]:
    return [Param(**d) for d in items]


def suggest(trial, space) -> dict:
    return {p.name: trial.suggest_float(p.name, p.lo, p.hi, log=p.log) for p in space}

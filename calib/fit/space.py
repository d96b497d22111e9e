"""The search space: which card contact fields a calibration varies, and over what range.

Defaults (``DEFAULT_SPACE``): contact-bond tensile and shear strength (N, log), the
particle-particle friction coefficient (linear), the normal and shear stiffness (N/m, log).
Rolling resistance (``rolling_friction``, linear) joins when asked (``--rolling``).  Any
range is overridable with ``--param NAME=LO:HI[:log|:lin]``; ``--param NAME=fixed`` drops a
default parameter from the search (it keeps its card value).

Named model presets (``MODELS``, chosen with ``calib fit --model NAME``; default ``bonded``):

* ``bonded``: the seed's model, ``DEFAULT_SPACE`` above (contact bonds, friction, linear
  stiffness), the card's cohesion and rolling values unchanged (``--rolling`` adds rolling).
* ``cohesive``: re-forming SJKR cohesion and rolling resistance, no bonds.  Searches
  ``friction`` 0.2-1.0 (lin), ``rolling_friction`` 0.05-0.7 (lin) and
  ``cohesion_energy_density_J_per_m3`` 0-1e5 J/m3 (lin, LIGGGHTS' definition); fixes
  ``bond_tensile_N = bond_shear_N = 0``; stiffness stays the card's.  The ranges come from
  ``studies/hopper_reach/`` (issue 20): at the paper scale the 25-30 deg piles with a flowing
  3.2 cm outlet lie at cohesion 1.5e4-3e4 J/m3 and rolling 0.4-0.6 (friction 0.5), cohesion
  4.5e4-6e4 arches the outlet at rolling 0.4, and from 1e5 the quick scale arches at every
  rolling value, so 0-1e5 brackets the window with the jammed side included; rolling 0.05-0.7
  spans the study's 0.05-0.6 (0.05-0.1 is where the quick outlet empties for every seed);
  friction 0.2-1.0 is the physical range of dry mineral grains around the card's 0.5 (the study
  kept it at 0.5).  The range is linear so that 0 (no cohesion) is in it.

Every name is a field of the card's ``contact`` object, so a trial's card is
``card_in.with_values(**params)``; particle sizes and density always come from the input card.
"""
from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass

from calib.fit.targets import TargetError

__all__ = ["Param", "DEFAULT_SPACE", "ROLLING", "MODELS", "DEFAULT_MODEL", "ANGLE_RAISING",
           "model_fixed", "build_space", "space_to_dict", "space_from_dict",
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

    def at(self, t: float) -> float:
        """The value at position t in [0, 1] over the range (inverse of :meth:`normalised`)."""
        if self.log:
            return math.exp(math.log(self.lo) + t * (math.log(self.hi) - math.log(self.lo)))
        return self.lo + t * (self.hi - self.lo)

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

#: name -> {"space": searched params, "fixed": card contact values set before the search,
#: "rolling_flag": whether --rolling adds ROLLING}; ranges documented in the module docstring
MODELS = {
    "bonded": {"space": DEFAULT_SPACE, "fixed": {}, "rolling_flag": True},
    "cohesive": {"space": (Param("friction", 0.2, 1.0, False, ""),
                           Param("rolling_friction", 0.05, 0.7, False, ""),
                           Param("cohesion_energy_density_J_per_m3", 0.0, 1e5, False, "J/m3")),
                 "fixed": {"bond_tensile_N": 0.0, "bond_shear_N": 0.0}, "rolling_flag": False},
}
DEFAULT_MODEL = "bonded"
#: contact fields that raise the pile angle (more of each: steeper pile, and sooner a jam);
#: the reachability check (:mod:`calib.fit.reach`) takes its corners along these
ANGLE_RAISING = ("friction", "rolling_friction", "cohesion_energy_density_J_per_m3")

_PARAM_RE = re.compile(r"^\s*([a-z_A-Z][a-z_A-Z0-9]*)\s*=\s*(?:(fixed)|([0-9.eE+-]+)\s*:\s*([0-9.eE+-]+)(?:\s*:\s*(log|lin))?)\s*$")
_CONTACT_FIELDS = {"bond_tensile_N", "bond_shear_N", "friction", "kn_N_per_m", "ks_N_per_m",
                   "rolling_friction", "restitution", "cohesion_energy_density_J_per_m3"}


def _model(model: str) -> dict:
    if model not in MODELS:
        raise TargetError(f"--model must be one of {', '.join(MODELS)}, got {model!r}")
    return MODELS[model]


def model_fixed(model: str = DEFAULT_MODEL, overrides=()) -> dict:
    """Card contact values the preset sets before the search (those the user's ``--param``
    searches are left to the search)."""
    searched = {m.group(1) for m in map(_PARAM_RE.match, overrides or ()) if m and not m.group(2)}
    return {k: v for k, v in _model(model)["fixed"].items() if k not in searched}


def build_space(overrides=(), rolling: bool = False, card=None, model: str = DEFAULT_MODEL) -> list[Param]:
    """The preset's space (+ rolling for ``bonded``), with ``NAME=LO:HI[:log|lin]`` /
    ``NAME=fixed`` overrides."""
    preset = _model(model)
    space = {p.name: p for p in preset["space"]}
    if rolling and not preset["rolling_flag"]:
        raise TargetError(f"--rolling: --model {model} already searches rolling_friction")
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

"""Materials and per-material-pair contact laws, compiled into one dense lookup table.

A :class:`Material` holds per-body properties (density kg/m3; Young's modulus Pa and Poisson
ratio for Hertz; ``rigid=True`` for walls). A :class:`ContactLaw` holds per-pair properties and
chooses the model:

* ``model="linear"``: PFC-style linear spring-dashpot, ``kn``/``ks`` in N/m given on the law.
* ``model="hertz"``: Hertz normal / Mindlin no-slip tangential stiffness from the two materials:
  1/E* = (1-nu1^2)/E1 + (1-nu2^2)/E2, 1/G* = (2-nu1)/G1 + (2-nu2)/G2, G = E / (2 (1+nu));
  a rigid body contributes 0 to both sums.

Common to both: restitution e in (0, 1] (normal dashpot, see :mod:`dem.damping`), Coulomb friction
``friction`` >= 0, rolling resistance ``rolling_friction`` (mu_r >= 0) of one of two kinds
(``rolling_model``): ``"spring"`` (default; elastic-plastic spring, PFC rrlinear / LIGGGHTS epsd2,
k_r = k_s R*^2, moment capped at mu_r R* Fn) or ``"constant"`` (constant directional torque,
LIGGGHTS cdt: moment mu_r R* Fn against the relative rolling velocity, no history; it chatters
where the rolling velocity reverses, so a pile at rest is better served by the spring), SJKR cohesion ``cohesion_energy_density`` k (J/m3,
LIGGGHTS ``cohesion sjkr``: attraction k A while in contact, A the area of the circle where the
two surfaces cut, about 2 pi R* overlap; for a wall pi overlap (2 R - overlap); see
:func:`dem.engine.contact.sjkr_area`), and contact-bond strengths
``bond_tensile_N``/``bond_shear_N`` (N) used when bonds are installed (linear model only).

:func:`pair_table` turns materials and laws into a float64 array ``table[mi, mj, COL]`` read by
the compiled kernels; every pair of material ids that can meet must have a law.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dem.engine.damping import hertz_damping_alpha, linear_damping_ratio
from dem.util.errors import require_nonnegative, require_positive, require_range

MODEL_LINEAR = 0
MODEL_HERTZ = 1

# columns of the pair table
COL_MODEL = 0
COL_KN = 1          # linear: kn (N/m); hertz: E* (Pa)
COL_KS = 2          # linear: ks (N/m); hertz: G* (Pa)
COL_DAMP = 3        # linear: damping ratio zeta; hertz: alpha (dimensionless)
COL_MU = 4
COL_MU_ROLL = 5
COL_COHESION = 6    # J/m3
COL_BOND_TENSILE = 7  # N
COL_BOND_SHEAR = 8    # N
COL_DEFINED = 9     # 1 if a law was given
COL_TANGENTIAL_DAMP_RATIO = 10  # hertz: ct / cn = sqrt(8 G* / (2 E*))
COL_ROLL_MODEL = 11  # ROLL_SPRING or ROLL_CONSTANT
COL_CAPS = 12       # CAPS_ELASTIC or CAPS_LIGGGHTS
N_COLS = 13

ROLL_SPRING = 0
ROLL_CONSTANT = 1
ROLLING_MODELS = {"spring": ROLL_SPRING, "constant": ROLL_CONSTANT}
#: how the Coulomb and rolling caps are written (``ContactLaw.caps``): "elastic" (ours:
#: |Ft| <= mu max(Fn, 0) tested on the whole tangential force, rolling moment <= mu_r R* Fn_elastic)
#: or "liggghts" (LIGGGHTS 3.8: |Ft| <= mu |Fn| tested on the spring force alone, rolling moment
#: <= mu_r R* |Fn|, Fn with its dashpot; studies/liggghts_anchor/)
CAPS_ELASTIC = 0
CAPS_LIGGGHTS = 1
CAPS_MODELS = {"elastic": CAPS_ELASTIC, "liggghts": CAPS_LIGGGHTS}


@dataclass(frozen=True)
class Material:
    """Per-body properties. SI units: density kg/m3, youngs Pa."""

    name: str
    density: float = 2500.0
    youngs: float | None = None
    poisson: float = 0.3
    rigid: bool = False

    def __post_init__(self):
        if not self.rigid:
            require_positive("density", self.density, "kg/m3")
        if self.youngs is not None:
            require_positive("youngs", self.youngs, "Pa")
        require_range("poisson", self.poisson, -1.0, 0.5, True, True)

    @property
    def shear_modulus(self) -> float:
        return self.youngs / (2.0 * (1.0 + self.poisson))


@dataclass(frozen=True)
class ContactLaw:
    """Per-material-pair contact law; see module docstring for units and meaning."""

    model: str = "linear"
    kn: float | None = None
    ks: float | None = None
    restitution: float = 0.5
    friction: float = 0.5
    rolling_friction: float = 0.0
    rolling_model: str = "spring"
    cohesion_energy_density: float = 0.0
    bond_tensile_N: float = 0.0
    bond_shear_N: float = 0.0
    caps: str = "elastic"

    def __post_init__(self):
        if self.model not in ("linear", "hertz"):
            raise ValueError(f"model must be 'linear' or 'hertz', got {self.model!r}")
        if self.model == "linear":
            if self.kn is None or self.ks is None:
                raise ValueError("kn and ks (N/m) are required for the linear model")
            require_positive("kn", self.kn, "N/m")
            require_positive("ks", self.ks, "N/m")
        require_range("restitution", self.restitution, 0.0, 1.0, True, False)
        require_nonnegative("friction", self.friction)
        require_nonnegative("rolling_friction", self.rolling_friction)
        if self.rolling_model not in ROLLING_MODELS:
            raise ValueError(f"rolling_model must be 'spring' or 'constant', got {self.rolling_model!r}")
        require_nonnegative("cohesion_energy_density", self.cohesion_energy_density, "J/m3")
        require_nonnegative("bond_tensile_N", self.bond_tensile_N, "N")
        require_nonnegative("bond_shear_N", self.bond_shear_N, "N")
        if self.caps not in CAPS_MODELS:
            raise ValueError(f"caps must be one of {sorted(CAPS_MODELS)}, got {self.caps!r}")


def effective_moduli(a: Material, b: Material) -> tuple[float, float]:
    """Return (E*, G*) in Pa for two materials (rigid bodies contribute nothing)."""
    inv_e = 0.0
    inv_g = 0.0
    for m in (a, b):
        if m.rigid and m.youngs is None:
            continue
        if m.youngs is None:
            raise ValueError(f"material {m.name!r} needs youngs (Pa) for the hertz model")
        inv_e += (1.0 - m.poisson**2) / m.youngs
        inv_g += (2.0 - m.poisson) / m.shear_modulus
    if inv_e == 0.0:
        raise ValueError("hertz contact between two rigid materials is undefined")
    return 1.0 / inv_e, 1.0 / inv_g


def law_row(law: ContactLaw, a: Material, b: Material) -> np.ndarray:
    row = np.zeros(N_COLS)
    if law.model == "linear":
        row[COL_MODEL] = MODEL_LINEAR
        row[COL_KN] = law.kn
        row[COL_KS] = law.ks
        row[COL_DAMP] = linear_damping_ratio(law.restitution)
    else:
        row[COL_MODEL] = MODEL_HERTZ
        row[COL_KN], row[COL_KS] = effective_moduli(a, b)
        row[COL_DAMP] = hertz_damping_alpha(round(float(law.restitution), 12))
        row[COL_TANGENTIAL_DAMP_RATIO] = math.sqrt(4.0 * row[COL_KS] / row[COL_KN])
    row[COL_MU] = law.friction
    row[COL_MU_ROLL] = law.rolling_friction
    row[COL_ROLL_MODEL] = ROLLING_MODELS[law.rolling_model]
    row[COL_CAPS] = CAPS_MODELS[law.caps]
    row[COL_COHESION] = law.cohesion_energy_density
    row[COL_BOND_TENSILE] = law.bond_tensile_N
    row[COL_BOND_SHEAR] = law.bond_shear_N
    row[COL_DEFINED] = 1.0
    return row


def pair_table(materials: list[Material], laws: dict[tuple[int, int], ContactLaw]) -> np.ndarray:
    """Dense symmetric table ``[n_mat, n_mat, N_COLS]`` from laws keyed by material-id pairs."""
    n = len(materials)
    table = np.zeros((n, n, N_COLS))
    for (i, j), law in laws.items():
        row = law_row(law, materials[i], materials[j])
        table[i, j] = row
        table[j, i] = row
    return table


def law_classes(table: np.ndarray) -> np.ndarray:
    """Per material id, the lowest id whose laws with every material are the same bits (its
    rows of ``table`` equal): the kernels look laws up by these classes, so that a bed of two
    materials that differ only in size or density (the seed's fine and coarse classes) reads one
    law. The results are those of the material ids, bit for bit (the same table rows)."""
    n = table.shape[0]
    cls = np.arange(n, dtype=np.int64)
    for a in range(n):
        for b in range(a):
            if cls[b] == b and np.array_equal(table[a], table[b]):
                cls[a] = b
                break
    return cls


def rayleigh_time(material: Material, radius: float) -> float:
    """Rayleigh wave time (s) of a sphere: pi R sqrt(rho/G) / (0.1631 nu + 0.8766)."""
    return math.pi * radius * math.sqrt(material.density / material.shear_modulus) / (
        0.1631 * material.poisson + 0.8766)

"""Material cards: one JSON file with everything a run needs to know about the material.

Schema (version 1; SI units in every key name)::

    {"schema_version": 1, "name": str, "provenance": {...free text/values...},
     "classes": [{"name": str, "density_kg_per_m3": float,
                  "radius": {"kind": "uniform", "r_min_m", "r_max_m"}
                          | {"kind": "lognormal", "median_m", "sigma", "r_min_m", "r_max_m"}
                          | {"kind": "table", "radii_m": [...], "cumulative_mass_fraction": [...]},
                  "youngs_Pa": float (hertz only), "poisson": float (hertz only)}, ...],
     "contact": {"model": "linear"|"hertz", "kn_N_per_m", "ks_N_per_m" (linear only),
                 "restitution", "friction", "rolling_friction",
                 "cohesion_energy_density_J_per_m3", "bond_tensile_N", "bond_shear_N",
                 "bond_gap_tolerance_m", "caps": "elastic"|"liggghts" (optional, default elastic)},
     "wall": {"friction", "restitution", "rolling_friction",
              "cohesion_energy_density_J_per_m3" (optional, default 0)},
     "tool": {same as "wall"}}

One contact law serves every particle-particle pair (all classes); walls and tools use the
particle law's stiffness (linear) or are rigid (hertz) with their own friction, restitution,
rolling resistance and cohesion (none unless given), and never bond. Unknown, missing or
out-of-range fields raise ``ValueError`` naming the field.

Cohesion (``cohesion_energy_density_J_per_m3`` = k, J/m3 = N/m2) is LIGGGHTS 3.8's
``cohesion sjkr`` with ``cohesionEnergyDensity`` = k, so a LIGGGHTS value carries over as is: while
touching (overlap delta > 0), an attraction ``F = k A`` (N) along the normal, A (m2) the area of
the circle where the two surfaces cut (it does not enter the friction cap, LIGGGHTS'
``tangential_reduce off``):

* particle pair, radii Ri, Rj, centre distance d = Ri + Rj - delta:
  ``A = pi/(4 d^2) (Ri+Rj-d)(d+Ri-Rj)(d-Ri+Rj)(d+Ri+Rj)``, about ``2 pi R* delta`` for small
  overlaps (R* = Ri Rj / (Ri + Rj));
* particle on a wall or tool (any primitive, treated as the plane through the contact point), radius
  R, centre at d = R - delta from the surface: ``A = pi (R^2 - d^2) = pi delta (2 R - delta)``.

``contact.caps`` says how the Coulomb and rolling caps are written, for every law of the card:
"elastic" (the engine's: |Ft| <= mu max(Fn, 0) on the whole tangential force, rolling moment <=
mu_r R* Fn_elastic) or "liggghts" (LIGGGHTS 3.8's: |Ft| <= mu |Fn| tested on the spring alone,
rolling moment <= mu_r R* |Fn|, Fn with its dashpot), for a card carried over from LIGGGHTS
with rolling friction (``studies/liggghts_anchor/``).
(Before issue 20 the engine used ``pi R* delta``, half of it: a card made for that engine needs
its cohesion halved to keep its behaviour.)
"""
from __future__ import annotations

import copy
import json
import os
from dataclasses import dataclass, field

import numpy as np

from dem.util.errors import require_nonnegative, require_positive, require_range
from dem.util.files import write_text
from dem.engine.materials import ContactLaw, Material
from dem.engine.psd import LogNormalRadius, TabulatedMassFraction, UniformRadius

SCHEMA_VERSION = 1
DEFAULT_CARD_PATH = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "cards", "seed_table1.json")

_TOP = {"schema_version", "name", "provenance", "classes", "contact", "wall", "tool"}
_CLASS = {"name", "density_kg_per_m3", "radius"}
_CLASS_OPTIONAL = {"youngs_Pa", "poisson"}
_RADIUS = {"uniform": {"kind", "r_min_m", "r_max_m"},
           "lognormal": {"kind", "median_m", "sigma", "r_min_m", "r_max_m"},
           "table": {"kind", "radii_m", "cumulative_mass_fraction"}}
_CONTACT_COMMON = {"model", "restitution", "friction", "rolling_friction",
                   "cohesion_energy_density_J_per_m3", "bond_tensile_N", "bond_shear_N",
                   "bond_gap_tolerance_m"}
_CONTACT_LINEAR = {"kn_N_per_m", "ks_N_per_m"}
_CONTACT_OPTIONAL = {"caps"}
_CAPS = ("elastic", "liggghts")
_SURFACE = {"friction", "restitution", "rolling_friction"}
_SURFACE_OPTIONAL = {"cohesion_energy_density_J_per_m3"}


def _check_keys(where: str, d, required: set, optional: set = frozenset()) -> None:
    if not isinstance(d, dict):
        raise ValueError(f"card field {where} must be an object")
    unknown = sorted(set(d) - required - optional)
    if unknown:
        raise ValueError(f"card field {where}.{unknown[0]} is not a known field")
    missing = sorted(required - set(d))
    if missing:
        raise ValueError(f"card field {where}.{missing[0]} is missing")


def _number(where: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"card field {where} must be a number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class ParticleClass:
    name: str
    density: float
    radius: object
    youngs: float | None = None
    poisson: float = 0.3

    def material(self) -> Material:
        return Material(self.name, density=self.density, youngs=self.youngs, poisson=self.poisson)


@dataclass
class Card:
    """A validated material card (see module docstring). ``data`` is the JSON dict."""

    data: dict
    classes: list = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.data["name"]

    def particle_class(self, name: str) -> ParticleClass:
        for c in self.classes:
            if c.name == name:
                return c
        raise ValueError(f"card has no particle class {name!r}; classes: {[c.name for c in self.classes]}")

    def contact_law(self) -> ContactLaw:
        c = self.data["contact"]
        return ContactLaw(c["model"], kn=c.get("kn_N_per_m"), ks=c.get("ks_N_per_m"),
                          restitution=c["restitution"], friction=c["friction"],
                          rolling_friction=c["rolling_friction"],
                          cohesion_energy_density=c["cohesion_energy_density_J_per_m3"],
                          bond_tensile_N=c["bond_tensile_N"], bond_shear_N=c["bond_shear_N"],
                          caps=c.get("caps", "elastic"))

    def surface_law(self, which: str) -> ContactLaw:
        """Particle-wall (``which='wall'``) or particle-tool law."""
        c = self.data["contact"]
        s = self.data[which]
        return ContactLaw(c["model"], kn=c.get("kn_N_per_m"), ks=c.get("ks_N_per_m"),
                          restitution=s["restitution"], friction=s["friction"],
                          rolling_friction=s["rolling_friction"],
                          cohesion_energy_density=s.get("cohesion_energy_density_J_per_m3", 0.0),
                          caps=c.get("caps", "elastic"))

    @property
    def bond_gap_tolerance(self) -> float:
        return float(self.data["contact"]["bond_gap_tolerance_m"])

    def apply(self, sim) -> dict:
        """Add the card's materials and laws to ``sim``; returns {name: material id} including
        the rigid ``"wall"`` and ``"tool"`` materials."""
        ids = {c.name: sim.add_material(c.material()) for c in self.classes}
        ids["wall"] = sim.add_material(Material("wall", rigid=True))
        ids["tool"] = sim.add_material(Material("tool", rigid=True))
        law = self.contact_law()
        names = [c.name for c in self.classes]
        for i, a in enumerate(names):
            for b in names[i:]:
                sim.set_contact(ids[a], ids[b], law)
            sim.set_contact(ids[a], ids["wall"], self.surface_law("wall"))
            sim.set_contact(ids[a], ids["tool"], self.surface_law("tool"))
        return ids

    def with_values(self, **contact_values) -> "Card":
        """A copy with contact fields replaced, e.g. ``with_values(friction=0.4)``."""
        d = copy.deepcopy(self.data)
        for k, v in contact_values.items():
            if k not in d["contact"]:
                raise ValueError(f"card field contact.{k} is not a known field")
            d["contact"][k] = v
        return card_from_dict(d)

    def to_json(self) -> str:
        return json.dumps(self.data, indent=2) + "\n"

    def save(self, path: str) -> None:
        write_text(path, self.to_json())

    def particle_set_key(self) -> str:
        """Identifies what a fill depends on (classes: sizes, densities), not contact values."""
        return json.dumps(self.data["classes"], sort_keys=True)


def _radius_distribution(where: str, d):
    kind = d.get("kind") if isinstance(d, dict) else None
    if kind not in _RADIUS:
        raise ValueError(f"card field {where}.kind must be one of {sorted(_RADIUS)}, got {kind!r}")
    _check_keys(where, d, _RADIUS[kind])
    try:
        if kind == "uniform":
            return UniformRadius(_number(f"{where}.r_min_m", d["r_min_m"]), _number(f"{where}.r_max_m", d["r_max_m"]))
        if kind == "lognormal":
            return LogNormalRadius(_number(f"{where}.median_m", d["median_m"]), _number(f"{where}.sigma", d["sigma"]),
                                   _number(f"{where}.r_min_m", d["r_min_m"]), _number(f"{where}.r_max_m", d["r_max_m"]))
        return TabulatedMassFraction(tuple(d["radii_m"]), tuple(d["cumulative_mass_fraction"]))
    except ValueError as exc:
        raise ValueError(f"card field {where}: {exc}") from None


def card_from_dict(d: dict) -> Card:
    """Validate a card dict; raises ``ValueError`` naming the first bad field."""
    _check_keys("card", d, _TOP)
    if d["schema_version"] != SCHEMA_VERSION:
        raise ValueError(f"card field schema_version must be {SCHEMA_VERSION}, got {d['schema_version']!r}")
    if not isinstance(d["name"], str) or not d["name"]:
        raise ValueError("card field name must be a non-empty string")
    if not isinstance(d["provenance"], dict):
        raise ValueError("card field provenance must be an object")
    if not isinstance(d["classes"], list) or not d["classes"]:
        raise ValueError("card field classes must be a non-empty list")
    c = d["contact"]
    model = c.get("model") if isinstance(c, dict) else None
    if model not in ("linear", "hertz"):
        raise ValueError(f"card field contact.model must be 'linear' or 'hertz', got {model!r}")
    _check_keys("contact", c, _CONTACT_COMMON | (_CONTACT_LINEAR if model == "linear" else set()),
                _CONTACT_OPTIONAL)
    if c.get("caps", "elastic") not in _CAPS:
        raise ValueError(f"card field contact.caps must be one of {', '.join(_CAPS)}, got {c['caps']!r}")
    for key in sorted(_CONTACT_COMMON - {"model"}) + (sorted(_CONTACT_LINEAR) if model == "linear" else []):
        _number(f"contact.{key}", c[key])
    checks = [("restitution", lambda v: require_range("restitution", v, 0, 1, True, False)),
              ("friction", lambda v: require_nonnegative("friction", v)),
              ("rolling_friction", lambda v: require_nonnegative("rolling_friction", v)),
              ("cohesion_energy_density_J_per_m3", lambda v: require_nonnegative("value", v, "J/m3")),
              ("bond_tensile_N", lambda v: require_nonnegative("value", v, "N")),
              ("bond_shear_N", lambda v: require_nonnegative("value", v, "N")),
              ("bond_gap_tolerance_m", lambda v: require_nonnegative("value", v, "m"))]
    if model == "linear":
        checks += [("kn_N_per_m", lambda v: require_positive("value", v, "N/m")),
                   ("ks_N_per_m", lambda v: require_positive("value", v, "N/m"))]
    for key, check in checks:
        try:
            check(c[key])
        except ValueError as exc:
            raise ValueError(f"card field contact.{key}: {exc}") from None
    for which in ("wall", "tool"):
        _check_keys(which, d[which], _SURFACE, _SURFACE_OPTIONAL)
        for key, check in checks[:4]:
            if key not in d[which]:
                continue
            try:
                check(_number(f"{which}.{key}", d[which][key]))
            except ValueError as exc:
                raise ValueError(f"card field {which}.{key}: {exc}") from None
    classes = []
    names = set()
    for k, cl in enumerate(d["classes"]):
        where = f"classes[{k}]"
        _check_keys(where, cl, _CLASS, _CLASS_OPTIONAL)
        if not isinstance(cl["name"], str) or not cl["name"] or cl["name"] in names | {"wall", "tool"}:
            raise ValueError(f"card field {where}.name must be a unique non-empty string other than 'wall'/'tool'")
        names.add(cl["name"])
        try:
            density = require_positive("density_kg_per_m3", _number(f"{where}.density_kg_per_m3", cl["density_kg_per_m3"]), "kg/m3")
        except ValueError as exc:
            raise ValueError(f"card field {where}.{exc}") from None
        youngs = cl.get("youngs_Pa")
        if model == "hertz" and youngs is None:
            raise ValueError(f"card field {where}.youngs_Pa is missing (required by the hertz model)")
        try:
            pc = ParticleClass(cl["name"], density, _radius_distribution(f"{where}.radius", cl["radius"]),
                               None if youngs is None else _number(f"{where}.youngs_Pa", youngs),
                               _number(f"{where}.poisson", cl.get("poisson", 0.3)))
            pc.material()
        except ValueError as exc:
            msg = str(exc)
            raise ValueError(msg if msg.startswith("card field") else f"card field {where}: {msg}") from None
        classes.append(pc)
    return Card(copy.deepcopy(d), classes)


def load_card(path: str | None = None) -> Card:
    """Load and validate a card; ``None`` gives the default card (the seed's Table 1)."""
    path = DEFAULT_CARD_PATH if path is None else path
    if not os.path.exists(path):
        raise ValueError(f"card file {path!r} does not exist")
    if os.path.isdir(path):
        raise ValueError(f"card file {path!r} is a folder, not a JSON file")
    try:
        with open(path) as fh:
            d = json.load(fh)
    except UnicodeDecodeError:
        raise ValueError(f"card file {path!r} is not a text (JSON) file") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"card file {path!r} is not valid JSON ({exc.msg}, line {exc.lineno})") from None
    return card_from_dict(d)


def sample_radii(card: Card, class_name: str, n: int, rng: np.random.Generator) -> np.ndarray:
    return card.particle_class(class_name).radius.sample(n, rng)

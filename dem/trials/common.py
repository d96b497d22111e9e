"""What the trials share (SI units): choice checks and scales, contact laws from a card, the
"is it at rest" tests, settled-fill helpers and the on-disk cache of fills.

Rest tests: a packing is "at rest" when its kinetic energy is below a fraction of
``M g d_mean`` (J; M: the particles' total mass, g = 9.81 m/s2, d_mean: their mean diameter),
the energy a grain layer would gain falling by one mean diameter. The trials differ only in
the fraction, in which energy (total or translational) and in a minimum time before it counts.
"""
from __future__ import annotations

import hashlib
import json
import math
import os

import numpy as np

from dem.engine.materials import ContactLaw
from dem.io.checkpoint import load_checkpoint
from dem.util.files import write_text

G = 9.81                  #: gravity (m/s2) of the rest thresholds
SCALES = ("paper", "quick")
QUICK_RADIUS_FACTOR = 2.0  #: quick scale of the hopper trial: the card's radii x this factor


# ----------------------------------------------------------------------------- checks
def check_choice(name: str, value, allowed) -> None:
    """ValueError naming ``name`` and the allowed values unless ``value`` is one of them."""
    if value not in allowed:
        raise ValueError(f"{name} must be one of {list(allowed)}, got {value!r}")


def check_scale(scale: str, name: str = "scale") -> str:
    """``scale`` if it is ``"paper"`` or ``"quick"``, else ValueError."""
    check_choice(name, scale, SCALES)
    return scale


def radius_factor(scale: str) -> float:
    """Factor on the card's radii at ``scale``: 1 (paper) or :data:`QUICK_RADIUS_FACTOR` (quick)."""
    check_scale(scale)
    return 1.0 if scale == "paper" else QUICK_RADIUS_FACTOR


# ----------------------------------------------------------------------------- laws
def linear_laws(kn: float, restitution: float, friction: float, wall_friction: float,
                rolling_friction: float = 0.0) -> tuple[ContactLaw, ContactLaw]:
    """(particle law, wall law): linear springs kn = ks (N/m), the same restitution and
    rolling resistance, friction ``friction`` between particles and ``wall_friction`` on walls."""
    law = ContactLaw("linear", kn=kn, ks=kn, restitution=restitution, friction=friction,
                     rolling_friction=rolling_friction)
    wall = ContactLaw("linear", kn=kn, ks=kn, restitution=restitution, friction=wall_friction,
                      rolling_friction=rolling_friction)
    return law, wall


def set_class_laws(sim, ids: dict, class_names, particle_law: ContactLaw, wall_law: ContactLaw,
                   tool_law: ContactLaw) -> None:
    """Set the laws of every pair of particle classes (``particle_law``) and of each class with
    the ``"wall"`` and ``"tool"`` materials; ``ids``: material name -> material id."""
    names = list(class_names)
    for i, a in enumerate(names):
        for b in names[i:]:
            sim.set_contact(ids[a], ids[b], particle_law)
        sim.set_contact(ids[a], ids["wall"], wall_law)
        sim.set_contact(ids[a], ids["tool"], tool_law)


def material_ids(sim) -> dict:
    """Material name -> material id of ``sim``."""
    return {m.name: i for i, m in enumerate(sim.materials)}


def apply_card_laws(sim, card) -> None:
    """Give ``sim`` (made with ``card.apply`` from a card with the same classes, e.g. a reloaded
    fill) the card's materials and laws; material ids are kept."""
    ids = material_ids(sim)
    for c in card.classes:
        sim.materials[ids[c.name]] = c.material()
    set_class_laws(sim, ids, [c.name for c in card.classes], card.contact_law(),
                   card.surface_law("wall"), card.surface_law("tool"))


def install_card_bonds(sim, card) -> int:
    """Install contact bonds with the card's gap tolerance when its bonds have any strength;
    returns the number of bonds installed (0 without)."""
    c = card.data["contact"]
    if c["bond_tensile_N"] > 0 or c["bond_shear_N"] > 0:
        return sim.install_bonds(card.bond_gap_tolerance)
    return 0


def card_time_step(card, fraction: float) -> float | None:
    """``fraction`` x sqrt(m_min / k) (s) for a linear card (m_min: the mass of the smallest
    sphere of any class, k: the larger of kn and ks); None for a Hertz card (the engine's
    default applies)."""
    c = card.data["contact"]
    if c["model"] != "linear":
        return None
    m_min = min(p.density * 4.0 / 3.0 * math.pi * smallest_radius(p) ** 3 for p in card.classes)
    k = max(c["kn_N_per_m"], c["ks_N_per_m"])
    return fraction * math.sqrt(m_min / k)


def set_card_time_step(sim, card, fraction: float) -> None:
    """Ask ``sim`` for :func:`card_time_step` (s), fixed whatever the particles; a Hertz card
    keeps the engine's default."""
    dt = card_time_step(card, fraction)
    if dt is not None:
        sim.set_time_step(dt=dt)


def smallest_radius(pclass) -> float:
    """Smallest radius (m) of a card's particle class."""
    r = pclass.radius
    return float(getattr(r, "r_min", None) or r.radii[0])


# ----------------------------------------------------------------------------- rest tests
def weight_diameter(sim, fraction: float = 1.0) -> float:
    """``fraction`` x M g d_mean (J) of the particles now in ``sim``: the energy scale of the
    rest tests (a product taken left to right, so that every trial keeps its own bits)."""
    return fraction * float(sim.mass.sum()) * G * 2.0 * float(np.mean(sim.rad))


def translational_energy(sim) -> float:
    """Translational kinetic energy (J): a sphere spinning in place moves nothing."""
    return 0.5 * float(np.sum(sim.mass * np.sum(sim.vel ** 2, axis=1)))


def settled_test(sim, ke_fraction: float = 1e-4, after_s: float = 0.15):
    """Stop test for ``sim.run(callback=...)``: True once ``sim.time > after_s`` (s) and the
    total kinetic energy is below ``ke_fraction`` x M g d_mean, M g d_mean taken now."""
    threshold = ke_fraction * weight_diameter(sim)
    return lambda s: s.time > after_s and s.kinetic_energy() < threshold


# ----------------------------------------------------------------------------- fills
def mean_cube(r_lo: float, r_hi: float) -> float:
    """Mean of r^3 (m^3) for radii uniform in [r_lo, r_hi] (r_hi^3 when they are equal)."""
    return (r_hi ** 4 - r_lo ** 4) / (4 * (r_hi - r_lo)) if r_hi > r_lo else r_hi ** 3


def jittered_lattice(xs, zs, spacing: float, rng) -> np.ndarray:
    """Points (n, 3) of the cubic lattice xs x xs x zs (m, z slowest), each moved at random by
    up to 2 % of ``spacing`` along each axis."""
    gz, gy, gx = np.meshgrid(zs, xs, xs, indexing="ij")
    p = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
    p += rng.uniform(-0.02 * spacing, 0.02 * spacing, p.shape)
    return p


def particles_by_id(sim, keep=None) -> tuple[np.ndarray, np.ndarray]:
    """Copies of (positions m, radii m) of the particles ``keep`` (bool mask, default all),
    ordered by particle id: the same order whatever the engine's internal sort."""
    keep = np.ones(sim.n_particles, dtype=bool) if keep is None else keep
    order = np.argsort(sim.ids[keep], kind="stable")
    return sim.pos[keep][order].copy(), sim.rad[keep][order].copy()


# ----------------------------------------------------------------------------- fill cache
def cache_dir(kind: str) -> str:
    """Folder of cached fills of one kind: ``$REGOLITH_CACHE/kind``, else
    ``~/.cache/regolith-anchor/kind``."""
    base = os.environ.get("REGOLITH_CACHE") or os.path.join(os.path.expanduser("~"), ".cache",
                                                             "regolith-anchor")
    return os.path.join(base, kind)


def cache_key(what: dict, digits: int = 20) -> str:
    """Hex digest (``digits`` long) of ``what`` (JSON-able) with the engine's source digest: a
    fill made by another version of the engine is never reused."""
    from dem import SOURCE_DIGEST

    blob = json.dumps({**what, "engine": SOURCE_DIGEST}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:digits]


def load_cached_fill(folder: str, key: str):
    """(sim, info) of the fill ``key`` stored in ``folder``, or None when it is not there."""
    ck, meta = _cache_paths(folder, key)
    if not (os.path.exists(ck) and os.path.exists(meta)):
        return None
    with open(meta) as fh:
        info = json.load(fh)
    return load_checkpoint(ck), info


def store_cached_fill(folder: str, key: str, sim, info: dict) -> None:
    """Store the fill ``key`` (checkpoint of ``sim`` + its ``info`` as JSON) in ``folder``."""
    ck, meta = _cache_paths(folder, key)
    os.makedirs(folder, exist_ok=True)
    sim.save_checkpoint(ck)
    write_text(meta, json.dumps(info, indent=2) + "\n")


def _cache_paths(folder: str, key: str) -> tuple[str, str]:
    return os.path.join(folder, f"fill_{key}.ckpt"), os.path.join(folder, f"fill_{key}.json")

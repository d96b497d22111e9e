"""The hopper's settled fill, made once and cached (SI units; see :mod:`dem.trials.hopper`).

Particles are placed on a jittered cubic lattice (spacing 2.1 r_max) inside the hopper and in a
vertical square extension above its top, and settled under gravity with the outlet closed with
a canonical fill law that does not depend on the card's contact values (linear kn = ks = 1e4
N/m, friction 0.5, wall friction 0.3, restitution 0.3, local damping 0.3, no bonds, time step =
the stability limit) until the kinetic energy drops below 1e-4 M g d_mean (or ``fill_max_s``).
Particles above the top rim are dropped, the rest are re-created at rest in a fresh simulation
without the extension and settled for ``resettle_s``. The result is cached (checkpoint + JSON)
under ``$REGOLITH_CACHE/hopper``, keyed by the card's particle set, opening, scale, seed, the
fill parameters and the engine's source.
"""
from __future__ import annotations

import math
import time

import numpy as np

from dem.engine.simulation import Simulation
from dem.trials.common import (cache_dir, cache_key, jittered_lattice, linear_laws,
                               load_cached_fill, mean_cube, particles_by_id, radius_factor,
                               set_class_laws, settled_test, store_cached_fill)
from dem.trials.hopper_geometry import (OUTLET_Z_M, HopperGeometry, add_hopper_walls,
                                        check_opening, check_outlet_z)

FILL_KN = 1e4                #: fill law: linear springs kn = ks (N/m)
FILL_RESTITUTION = 0.3
FILL_FRICTION = 0.5          #: between particles
FILL_WALL_FRICTION = 0.3     #: on the hopper's walls
FILL_DAMPING = 0.3           #: local damping while filling
FILL_VERSION = 5             #: bump when the fill procedure changes (invalidates the cache)


def particle_class(card):
    """The card's class the hopper is filled with: ``fine``, else its first class."""
    names = [c.name for c in card.classes]
    return card.particle_class("fine" if "fine" in names else names[0])


def fill_key(card, opening_m: float, scale: str, seed: int, fill_params: dict) -> str:
    """Cache key of a hopper fill (20 hex digits)."""
    return cache_key({"particles": card.particle_set_key(), "opening_m": float(opening_m),
                      "scale": scale, "seed": int(seed), "fill": fill_params,
                      "version": FILL_VERSION})


def _new_sim(card, geom: HopperGeometry, floor_half: float, extension: float, seed: int, threads,
             record_every: int):
    """Empty simulation over the floor and hopper (+ extension), with the fill laws and
    ``FILL_DAMPING``; returns (sim, material ids)."""
    lo = (-floor_half, -floor_half, -0.01)
    hi = (floor_half, floor_half, geom.top_z_m + extension + 0.01)
    sim = Simulation(lo, hi, dt=None, local_damping=FILL_DAMPING, record_every=record_every,
                     seed=seed, threads=threads)
    ids = card.apply(sim)
    law, wall = linear_laws(FILL_KN, FILL_RESTITUTION, FILL_FRICTION, FILL_WALL_FRICTION)
    set_class_laws(sim, ids, [c.name for c in card.classes], law, wall, wall)
    return sim, ids


def _lattice_in_hopper(geom: HopperGeometry, r_max: float, z_hi: float, rng) -> np.ndarray:
    """Jittered lattice sites (m) inside the hopper (and its extension) up to ``z_hi``."""
    s = 2.1 * r_max
    b = geom.top_half_m - 1.05 * r_max
    xs = np.arange(-b, b + 1e-12, s)
    xs += 0.5 * (-b - xs[0] + b - xs[-1])  # centre the lattice
    zs = np.arange(geom.outlet_z_m + 1.05 * r_max, z_hi - r_max, s)
    p = jittered_lattice(xs, zs, s, rng)
    lim = geom.half_width(p[:, 2]) - 1.1 * r_max / math.sin(math.radians(geom.wall_angle_deg))
    inside = (np.abs(p[:, 0]) <= lim) & (np.abs(p[:, 1]) <= lim)
    inside &= p[:, 2] >= geom.outlet_z_m + 1.05 * r_max
    return p[inside]


def _extension_for(geom: HopperGeometry, pc, f: float, r_max: float, kept_extension_m: float) -> float:
    """Height (m) of the fill's extension holding enough lattice sites to fill the hopper (and
    the kept extension) at a solid fraction 0.6, plus 25 %."""
    b, a, H = geom.top_half_m, geom.a, geom.height_m
    v_hop = H / 3.0 * (4 * b * b + 4 * a * a + 4 * a * b) + 4 * b * b * kept_extension_m
    r_lo = float(np.min(pc.radius.sample(2000, np.random.default_rng(0)))) * f
    need = 1.25 * 0.6 * v_hop / (4.0 / 3.0 * math.pi * mean_cube(r_lo, r_max))
    extension_m = 0.5 * geom.height_m + kept_extension_m
    while _lattice_in_hopper(geom, r_max, geom.top_z_m + extension_m,
                             np.random.default_rng(0)).shape[0] < need:
        extension_m += 2.1 * r_max
    return extension_m


def fill_hopper(card, opening_m=0.032, scale="paper", seed=0, threads=None, progress=False,
                extension_m=None, fill_max_s=1.5, resettle_s=0.1, floor_half=0.15,
                fill_dt_fraction=1.0, outlet_z_m=OUTLET_Z_M,
                kept_extension_m=0.0) -> tuple[Simulation, dict]:
    """Fill and settle the hopper (outlet closed). Returns (sim, info).

    ``outlet_z_m``: outlet height above the floor (m; the seed's 0.16 by default).
    ``kept_extension_m``: a vertical square bin of this height (m) stays on top of the hopper
    and is filled too (a larger charge; the outlet and the hopper are unchanged)."""
    geom = HopperGeometry(check_opening(opening_m), outlet_z_m=check_outlet_z(outlet_z_m))
    kept_extension_m = float(kept_extension_m)
    if not (math.isfinite(kept_extension_m) and kept_extension_m >= 0.0):
        raise ValueError(f"kept_extension_m must be >= 0 m, got {kept_extension_m!r}")
    f = radius_factor(scale)
    pc = particle_class(card)
    rng = np.random.default_rng(seed)
    r_max = pc.radius.largest * f
    if extension_m is None:
        extension_m = _extension_for(geom, pc, f, r_max, kept_extension_m)
    sites = _lattice_in_hopper(geom, r_max, geom.top_z_m + extension_m, rng)
    radii = pc.radius.sample(sites.shape[0], rng) * f
    t0 = time.perf_counter()
    sim, ids = _new_sim(card, geom, floor_half, extension_m, seed, threads, record_every=500)
    add_hopper_walls(sim, geom, ids["wall"], 0.5 * r_max, extension_m)
    sim.add_particles(sites, radii, ids[pc.name])
    sim.set_time_step(fraction=fill_dt_fraction)
    sim.prepare()
    sim.run(duration=fill_max_s, progress=progress, callback=settled_test(sim, 1e-4, 0.15))
    fill_s = sim.time
    keep = (sim.pos[:, 2] <= geom.top_z_m + kept_extension_m) & (
        sim.pos[:, 2] > geom.outlet_z_m - r_max)
    pos, rad = particles_by_id(sim, keep)
    # fresh simulation without the extension, particles at rest
    sim2, ids2 = _new_sim(card, geom, floor_half, kept_extension_m, seed, threads, record_every=500)
    walls = add_hopper_walls(sim2, geom, ids2["wall"], 0.5 * r_max, kept_extension_m)
    sim2.add_particles(pos, rad, ids2[pc.name], check_overlap=False)
    sim2.set_time_step(fraction=fill_dt_fraction)
    sim2.prepare()
    sim2.run(duration=resettle_s)
    info = {"fill_simulated_s": fill_s + resettle_s, "fill_wall_s": time.perf_counter() - t0,
            "inserted": int(sites.shape[0]), "kept": int(pos.shape[0]),
            "plate": walls["plate"].tolist(), "faces": walls["faces"].tolist(),
            "floor_half_m": floor_half, "r_max_m": r_max, "particle_class": pc.name,
            "outlet_z_m": geom.outlet_z_m, "kept_extension_m": kept_extension_m}
    return sim2, info


def cached_fill(card, opening_m=0.032, scale="paper", seed=0, threads=None, progress=False,
                use_cache=True, cache=None, **fill_kw):
    """The settled fill from the cache folder ``cache`` (default ``$REGOLITH_CACHE/hopper``)
    or freshly made (:func:`fill_hopper` with ``fill_kw``) and stored. Returns (sim, info, hit)."""
    check_opening(opening_m)
    radius_factor(scale)
    folder = cache if cache is not None else cache_dir("hopper")
    key = fill_key(card, opening_m, scale, seed, {k: fill_kw[k] for k in sorted(fill_kw)})
    if use_cache:
        found = load_cached_fill(folder, key)
        if found is not None:
            sim, info = found
            sim.threads = threads
            return sim, info, True
    sim, info = fill_hopper(card, opening_m, scale, seed, threads, progress, **fill_kw)
    if use_cache:
        store_cached_fill(folder, key, sim, info)
    return sim, info, False

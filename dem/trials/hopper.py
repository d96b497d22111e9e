"""The hopper trial: the seed study's calibration experiment, and its geometric repose angle.

Geometry (SI units, z up, floor plane at z = 0, hopper axis on x = y = 0), as in the seed:
a square pyramidal hopper whose four faces (convex trapezoids, one polygon mesh each) stand at
``wall_angle_deg`` = 60 deg from the horizontal, with an 8 x 8 cm top and a square outlet of side
``opening_m`` (default 3.2 cm) at ``outlet_z`` = 16 cm above the floor. The hopper height is
(top_half - opening/2) tan(60 deg), so it depends on the opening. The outlet is closed by a
square plate (a polygon) that is switched off at t = 0.

Fill (cached): particles are placed on a jittered cubic lattice (spacing 2.1 r_max) inside the
hopper and in a vertical square extension above its top (4 vertical polygons), and settled under
gravity with the outlet closed, with a canonical fill law that does not depend on the card's
contact values (linear kn = ks = 1e4 N/m, friction 0.5, wall friction 0.3, restitution 0.3, local
damping 0.3 while filling, no bonds, time step = the stability limit), until the kinetic
energy drops below ``1e-4 M g d_mean`` (or ``fill_max_s``). Particles whose centre lies above the top rim are then
dropped, the extension is removed, the kept particles are re-created at rest in a fresh
simulation and settled for ``resettle_s`` with the outlet closed. That state is saved as a
checkpoint in the cache folder (``$REGOLITH_CACHE/hopper`` or ``~/.cache/regolith-anchor/hopper``)
keyed by the card's particle set, opening, scale, seed and the fill parameters; a later trial that
only changes contact values reloads it and replaces the contact laws.

Trial: the card's laws are applied, contact bonds are installed
(``sim.install_bonds(card.bond_gap_tolerance)``), the plate is removed at t = 0 and the run goes
on until one of:

* no flow: at ``t = noflow_check_s`` (0.4 s; the free fall from the outlet to the floor takes
  0.18 s) less than ``noflow_fraction`` (2 %) of the mass has left the hopper;
* rest: the hopper mass has not changed by more than 0.1 % of the total over the last
  ``rest_window_s`` (0.1 s) and the translational kinetic energy (a sphere spinning in place
  about the vertical, which no contact resists, moves nothing) is below ``rest_ke_fraction`` (1e-3) x
  M g d_mean (M: total mass, d_mean: mean diameter);
* ``max_s`` of simulated time.

``flowed`` is True when at least ``flow_fraction`` (10 %) of the mass left the hopper. A particle
"has left the hopper" (discharged) when its centre is below the outlet plane by more than r_max;
particles leaving the domain (rolling off the floor, |x|, |y| > floor_half) are "lost". Mass is
conserved exactly: in hopper + discharged + lost = total.

Mass-flow rate: a straight-line fit of the discharged mass against time over the records where
the discharged mass lies between 20 % and 80 % of its final value (the middle of the discharge).

Repose angle: :func:`dem.repose.geometric_repose_angle` on the particles on the floor (side-view
silhouette, flank window 20-70 % of the heap height, the vision pipeline's).

Variants (``run_hopper_trial`` arguments; the defaults are the seed's set-up): ``outlet_z_m``
(the drop height), ``floor="rough"`` (a layer of glued grains of the mean particle radius on the
floor, :func:`add_rough_floor`, contacting with the card's particle law instead of a smooth plane
with the wall law; the repose angle is then measured above the grains' tops) and
``kept_extension_m`` (a vertical bin on top of the hopper, filled too: a larger charge).
``studies/hopper_pile/`` (issue 3) measured them: on the smooth plane the 16 cm fall spreads the
base of these few-thousand-grain piles (paper scale about 9-12 deg); on the rough floor the same
card stands near its quasi-static lifted-cylinder angle (``studies/repose_static/``).

Scales: ``paper`` is the seed's (the card's fine class, radii 1-2.5 mm with the default card,
about three thousand particles for the 3.2 cm opening); ``quick`` (CI) is the same hopper with the
fine radii multiplied by ``QUICK_RADIUS_FACTOR`` = 2 (about 8x fewer particles and a 2.8x larger
stable time step).
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from dem.engine import geometry as geo
from dem.util.files import atomic_open, write_csv, write_text
from dem.io.checkpoint import load_checkpoint
from dem.io.snapshots import write_snapshot_npz
from dem.engine.materials import ContactLaw
from dem.trials.repose import geometric_repose_angle
from dem.engine.simulation import Simulation

TOP_HALF_M = 0.04           #: half side of the 8 x 8 cm top (m)
WALL_ANGLE_DEG = 60.0       #: hopper faces from the horizontal
OUTLET_Z_M = 0.16           #: outlet height above the floor (m)
QUICK_RADIUS_FACTOR = 2.0   #: quick scale: radii x this factor
SCALES = ("paper", "quick")
FILL_LAW = dict(kn=1e4, ks=1e4, restitution=0.3, friction=0.5)
FILL_WALL_FRICTION = 0.3
FILL_VERSION = 5            #: bump when the fill procedure changes (invalidates the cache)


# ----------------------------------------------------------------------------- geometry
@dataclass(frozen=True)
class HopperGeometry:
    opening_m: float = 0.032
    top_half_m: float = TOP_HALF_M
    wall_angle_deg: float = WALL_ANGLE_DEG
    outlet_z_m: float = OUTLET_Z_M

    @property
    def a(self) -> float:
        return 0.5 * self.opening_m

    @property
    def height_m(self) -> float:
        return (self.top_half_m - self.a) * math.tan(math.radians(self.wall_angle_deg))

    @property
    def top_z_m(self) -> float:
        return self.outlet_z_m + self.height_m

    def half_width(self, z):
        """Inner half width of the hopper at height z (m); the top half width above the rim."""
        z = np.asarray(z, dtype=float)
        w = self.a + (z - self.outlet_z_m) / math.tan(math.radians(self.wall_angle_deg))
        return np.clip(w, self.a, self.top_half_m)

    def faces(self) -> list[np.ndarray]:
        a, b, z0, zt = self.a, self.top_half_m, self.outlet_z_m, self.top_z_m
        out = []
        for s in (1.0, -1.0):
            out.append(np.array([[s * a, -a, z0], [s * a, a, z0], [s * b, b, zt], [s * b, -b, zt]]))
            out.append(np.array([[-a, s * a, z0], [a, s * a, z0], [b, s * b, zt], [-b, s * b, zt]]))
        return out


def check_opening(opening_m: float, top_half_m: float = TOP_HALF_M, name: str = "opening") -> float:
    o = float(opening_m)
    if not math.isfinite(o) or o <= 0.0 or o >= 2.0 * top_half_m:
        raise ValueError(f"{name} must be in (0, {2 * top_half_m:g}) m (the hopper top side), "
                         f"got {opening_m!r}")
    return o


def check_outlet_z(outlet_z_m: float, name: str = "outlet_z_m") -> float:
    """The outlet height above the floor (m), in (0, 1]."""
    try:
        z = float(outlet_z_m)
    except (TypeError, ValueError):
        z = float("nan")
    if not math.isfinite(z) or z <= 0.0 or z > 1.0:
        raise ValueError(f"{name} must be in (0, 1] m (outlet height above the floor), "
                         f"got {outlet_z_m!r}")
    return z


FLOORS = ("flat", "rough")


def add_rough_floor(sim: Simulation, material: int, radius_m: float, half_m: float,
                    rng: np.random.Generator) -> np.ndarray:
    """Glued-grain floor: fixed spheres of ``radius_m`` (m) over |x|, |y| <= ``half_m``, one per
    cell of a square grid of spacing 2 r, each moved at random (seeded ``rng``) by up to r/2 in
    x and y and sunk by up to r/2 below its centre height z = 0, so that no straight channel runs
    between rows (a regular grid lets a grain roll along a channel almost as on a plane). They
    contact the particles with the law of ``material`` (a particle class: the floor is made of
    the same grains) and are static primitives (zero-length capsules), so the contact uses the
    wall convention R* = r and m* = m of the moving sphere. The plane z = 0 stays below them.
    Returns the primitive indices."""
    r = float(radius_m)
    s = 2.0 * r
    xs = np.arange(-half_m + 0.5 * s, half_m, s)
    gx, gy = np.meshgrid(xs, xs, indexing="ij")
    gx = gx.ravel() + rng.uniform(-0.5 * r, 0.5 * r, gx.size)
    gy = gy.ravel() + rng.uniform(-0.5 * r, 0.5 * r, gy.size)
    gz = -rng.uniform(0.0, 0.5 * r, gx.size)
    rows = [geo.cylinder_row((x, y, z), (0.0, 0.0, 1.0), 0.0, r, caps="round")
            for x, y, z in zip(gx, gy, gz)]
    return sim.walls.add(geo.CYLINDER, np.array(rows), material)


def add_hopper_walls(sim: Simulation, geom: HopperGeometry, wall_mat: int, plate_margin: float,
                     extension_m: float = 0.0) -> dict:
    """Floor plane, 4 faces, outlet plate (and an optional vertical extension above the top)."""
    idx = {"floor": sim.walls.add(geo.PLANE, geo.plane_row((0, 0, 0), (0, 0, 1)), wall_mat)}
    idx["faces"] = np.concatenate([sim.walls.add_polygon(f, wall_mat) for f in geom.faces()])
    p = geom.a + plate_margin
    z0 = geom.outlet_z_m
    idx["plate"] = sim.walls.add_polygon(
        np.array([[-p, -p, z0], [p, -p, z0], [p, p, z0], [-p, p, z0]]), wall_mat)
    if extension_m > 0:
        b, zt, ze = geom.top_half_m, geom.top_z_m, geom.top_z_m + extension_m
        ext = []
        for s in (1.0, -1.0):
            ext.append(sim.walls.add_polygon(np.array([[s * b, -b, zt], [s * b, b, zt], [s * b, b, ze], [s * b, -b, ze]]), wall_mat))
            ext.append(sim.walls.add_polygon(np.array([[-b, s * b, zt], [b, s * b, zt], [b, s * b, ze], [-b, s * b, ze]]), wall_mat))
        idx["extension"] = np.concatenate(ext)
    return idx


# ----------------------------------------------------------------------------- repose angle
def flow_rate_fit(t, m, lo_frac: float = 0.2, hi_frac: float = 0.8) -> float:
    """Slope (kg/s) of a straight line through (t, m) where m lies in [lo, hi] x its final value."""
    t = np.asarray(t, float)
    m = np.asarray(m, float)
    if m.size < 2 or m[-1] <= 0:
        return 0.0
    sel = (m >= lo_frac * m[-1]) & (m <= hi_frac * m[-1])
    if sel.sum() < 3:
        return float("nan")
    return float(np.polyfit(t[sel], m[sel], 1)[0])


# ----------------------------------------------------------------------------- fill and cache
def _scale_factor(scale: str) -> float:
    if scale not in SCALES:
        raise ValueError(f"scale must be one of {list(SCALES)}, got {scale!r}")
    return 1.0 if scale == "paper" else QUICK_RADIUS_FACTOR


def _particle_class(card):
    names = [c.name for c in card.classes]
    return card.particle_class("fine" if "fine" in names else names[0])


def cache_dir() -> str:
    base = os.environ.get("REGOLITH_CACHE") or os.path.join(os.path.expanduser("~"), ".cache",
                                                             "regolith-anchor")
    return os.path.join(base, "hopper")


def _fill_key(card, opening_m, scale, seed, fill_params) -> str:
    from dem import SOURCE_DIGEST # a fill made by another engine version is not this one's fill

    blob = json.dumps({"particles": card.particle_set_key(), "opening_m": float(opening_m),
                       "scale": scale, "seed": int(seed), "fill": fill_params,
                       "version": FILL_VERSION, "engine": SOURCE_DIGEST}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def _domain(geom: HopperGeometry, floor_half: float, extension: float):
    return (-floor_half, -floor_half, -0.01), (floor_half, floor_half, geom.top_z_m + extension + 0.01)


def _fill_laws(sim, ids, card):
    """Canonical fill law (card-independent contact values)."""
    law = ContactLaw("linear", **FILL_LAW)
    wall = ContactLaw("linear", kn=FILL_LAW["kn"], ks=FILL_LAW["ks"],
                      restitution=FILL_LAW["restitution"], friction=FILL_WALL_FRICTION)
    names = [c.name for c in card.classes]
    for i, a in enumerate(names):
        for b in names[i:]:
            sim.set_contact(ids[a], ids[b], law)
        sim.set_contact(ids[a], ids["wall"], wall)
        sim.set_contact(ids[a], ids["tool"], wall)


def _lattice_in_hopper(geom: HopperGeometry, r_max: float, z_hi: float, rng) -> np.ndarray:
    s = 2.1 * r_max
    b = geom.top_half_m - 1.05 * r_max
    xs = np.arange(-b, b + 1e-12, s)
    xs += 0.5 * (-b - xs[0] + b - xs[-1])  # centre the lattice
    zs = np.arange(geom.outlet_z_m + 1.05 * r_max, z_hi - r_max, s)
    gz, gy, gx = np.meshgrid(zs, xs, xs, indexing="ij")
    p = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
    p += rng.uniform(-0.02 * s, 0.02 * s, p.shape)
    lim = geom.half_width(p[:, 2]) - 1.1 * r_max / math.sin(math.radians(geom.wall_angle_deg))
    inside = (np.abs(p[:, 0]) <= lim) & (np.abs(p[:, 1]) <= lim)
    inside &= p[:, 2] >= geom.outlet_z_m + 1.05 * r_max
    return p[inside]


def _new_sim(card, geom, floor_half, extension, seed, threads, dt=None, local_damping=0.0,
             record_every=200):
    lo, hi = _domain(geom, floor_half, extension)
    sim = Simulation(lo, hi, dt=dt, local_damping=local_damping, record_every=record_every,
                     seed=seed, threads=threads)
    ids = card.apply(sim)
    return sim, ids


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
    f = _scale_factor(scale)
    pc = _particle_class(card)
    rng = np.random.default_rng(seed)
    r_max = pc.radius.largest * f
    if extension_m is None:
        # enough lattice sites to fill the hopper at a solid fraction 0.6, plus 25 %
        b, a, H = geom.top_half_m, geom.a, geom.height_m
        v_hop = H / 3.0 * (4 * b * b + 4 * a * a + 4 * a * b) + 4 * b * b * kept_extension_m
        r_lo = float(np.min(pc.radius.sample(2000, np.random.default_rng(0)))) * f
        r_hi = r_max
        m3 = (r_hi ** 4 - r_lo ** 4) / (4 * (r_hi - r_lo)) if r_hi > r_lo else r_hi ** 3
        need = 1.25 * 0.6 * v_hop / (4.0 / 3.0 * math.pi * m3)
        extension_m = 0.5 * geom.height_m + kept_extension_m
        while _lattice_in_hopper(geom, r_max, geom.top_z_m + extension_m,
                                 np.random.default_rng(0)).shape[0] < need:
            extension_m += 2.1 * r_max
    sites = _lattice_in_hopper(geom, r_max, geom.top_z_m + extension_m, rng)
    radii = pc.radius.sample(sites.shape[0], rng) * f
    t0 = time.perf_counter()
    sim, ids = _new_sim(card, geom, floor_half, extension_m, seed, threads, local_damping=0.3,
                        record_every=500)
    _fill_laws(sim, ids, card)
    walls = add_hopper_walls(sim, geom, ids["wall"], 0.5 * r_max, extension_m)
    sim.add_particles(sites, radii, ids[pc.name])
    sim.set_time_step(fraction=fill_dt_fraction)
    sim.prepare()
    mg_d = float(sim.mass.sum()) * 9.81 * 2.0 * float(np.mean(sim.rad))

    def settled(s):
        return s.time > 0.15 and s.kinetic_energy() < 1e-4 * mg_d

    sim.run(duration=fill_max_s, progress=progress, callback=settled)
    fill_s = sim.time
    keep = (sim.pos[:, 2] <= geom.top_z_m + kept_extension_m) & (
        sim.pos[:, 2] > geom.outlet_z_m - r_max)
    pos, rad = sim.pos[keep].copy(), sim.rad[keep].copy()
    order = np.argsort(sim.ids[keep], kind="stable")
    pos, rad = pos[order], rad[order]
    # fresh simulation without the extension, particles at rest
    sim2, ids2 = _new_sim(card, geom, floor_half, kept_extension_m, seed, threads,
                          local_damping=0.3, record_every=500)
    _fill_laws(sim2, ids2, card)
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
    """The settled fill from the cache (checkpoint) or freshly made and stored. Returns
    (sim, info, hit)."""
    check_opening(opening_m)
    _scale_factor(scale)
    folder = cache if cache is not None else cache_dir()
    key = _fill_key(card, opening_m, scale, seed, {k: fill_kw[k] for k in sorted(fill_kw)})
    ck = os.path.join(folder, f"fill_{key}.ckpt")
    meta = os.path.join(folder, f"fill_{key}.json")
    if use_cache and os.path.exists(ck) and os.path.exists(meta):
        with open(meta) as fh:
            info = json.load(fh)
        sim = load_checkpoint(ck)
        sim.threads = threads
        return sim, info, True
    sim, info = fill_hopper(card, opening_m, scale, seed, threads, progress, **fill_kw)
    if use_cache:
        os.makedirs(folder, exist_ok=True)
        sim.save_checkpoint(ck)
        write_text(meta, json.dumps(info, indent=2) + "\n")
    return sim, info, False


# ----------------------------------------------------------------------------- trial
@dataclass
class HopperResult:
    flowed: bool
    opening_m: float
    scale: str
    seed: int
    discharged_mass_kg: float
    in_hopper_mass_kg: float
    lost_mass_kg: float
    total_mass_kg: float
    discharged_fraction: float
    mass_flow_rate_kg_s: float
    repose_angle_deg: float
    repose_angle_left_deg: float
    repose_angle_right_deg: float
    pile_height_m: float
    particles: int
    simulated_s: float
    wall_s: float
    fill_wall_s: float
    cache_hit: bool
    dt_s: float
    dt_limit_s: float
    bonds_installed: int
    bonds_broken: int
    lost_particles: int
    stop_reason: str
    card_name: str
    thresholds: dict = field(default_factory=dict)
    timeseries: object = field(default=None, repr=False)
    final_sim: object = field(default=None, repr=False)

    def to_dict(self) -> dict:
        d = {k: v for k, v in asdict(self).items() if k not in ("timeseries", "final_sim")}
        return d


def _apply_card_laws(sim, card) -> None:
    """Replace materials' laws by the card's (materials keep their ids: same card classes)."""
    law = card.contact_law()
    names = [c.name for c in card.classes]
    ids = {m.name: i for i, m in enumerate(sim.materials)}
    for c in card.classes:
        sim.materials[ids[c.name]] = c.material()
    for i, a in enumerate(names):
        for b in names[i:]:
            sim.set_contact(ids[a], ids[b], law)
        sim.set_contact(ids[a], ids["wall"], card.surface_law("wall"))
        sim.set_contact(ids[a], ids["tool"], card.surface_law("tool"))


def run_hopper_trial(card=None, opening_m: float = 0.032, scale: str = "paper", seed: int = 0,
                     out: str | None = None, video: bool = False, progress: bool = False,
                     threads: int | None = None, dt: float | None = None,
                     dt_fraction: float | None = 0.5, use_cache: bool = True,
                     cache: str | None = None, noflow_check_s: float = 0.4,
                     noflow_fraction: float = 0.02, flow_fraction: float = 0.10,
                     rest_ke_fraction: float = 1e-3, rest_window_s: float = 0.1,
                     max_s: float = 6.0, record_every_s: float = 0.005,
                     local_damping: float = 0.0, keep_sim: bool = False,
                     outlet_z_m: float = OUTLET_Z_M, floor: str = "flat",
                     kept_extension_m: float = 0.0) -> HopperResult:
    """One hopper trial (see the module docstring). ``dt`` (s) overrides ``dt_fraction`` (of the
    stability limit; None = the engine default 0.2).

    Variants (defaults = the seed's set-up): ``outlet_z_m``, the outlet height above the floor
    (m); ``floor``: ``"flat"`` (a plane with the card's wall law) or ``"rough"`` (a layer of
    glued grains, :func:`add_rough_floor`, radius = the mean particle radius, the card's
    particle law, placed at random seeded by ``seed``, on top of the plane; the repose angle's
    floor level is then the grains' mean top, 3/4 of their radius above the plane);
    ``kept_extension_m``: a vertical bin of that height (m)
    on top of the hopper, filled too (a larger charge)."""
    from dem.io.card import load_card
    t_start = time.perf_counter()
    card = load_card(None) if card is None else card
    opening_m = check_opening(opening_m)
    _scale_factor(scale)
    if video and out is None:
        raise ValueError("video needs an output folder (out)")
    if floor not in FLOORS:
        raise ValueError(f"floor must be one of {list(FLOORS)}, got {floor!r}")
    fill_kw = {}
    if float(outlet_z_m) != OUTLET_Z_M:
        fill_kw["outlet_z_m"] = check_outlet_z(outlet_z_m)
    if float(kept_extension_m) != 0.0:
        fill_kw["kept_extension_m"] = float(kept_extension_m)
    sim, info, hit = cached_fill(card, opening_m, scale, seed, threads, progress, use_cache, cache,
                                 **fill_kw)
    fill_wall = info["fill_wall_s"] if not hit else 0.0
    geom = HopperGeometry(opening_m, outlet_z_m=float(outlet_z_m))
    _apply_card_laws(sim, card)
    floor_z = 0.0
    if floor == "rough":
        r_floor = float(np.mean(sim.rad))
        mat_ids = {m.name: i for i, m in enumerate(sim.materials)}
        add_rough_floor(sim, mat_ids[info["particle_class"]], r_floor, info["floor_half_m"],
                        np.random.default_rng([int(seed), 7]))
        floor_z = 0.75 * r_floor  # the grains' mean top
    sim.local_damping = float(local_damping)
    if dt is not None:
        sim.set_time_step(dt=float(dt))
    elif dt_fraction is not None:
        sim.set_time_step(fraction=float(dt_fraction))
    else:
        sim.set_time_step()
    sim.prepare()
    limit = sim.dt_limit
    sim.record_every = max(1, int(round(record_every_s / sim.dt)))
    # trial clock starts at 0
    sim.reset_clock()
    bonds = sim.install_bonds(card.bond_gap_tolerance) if (
        card.data["contact"]["bond_tensile_N"] > 0 or card.data["contact"]["bond_shear_N"] > 0) else 0
    sim.set_walls_active(info["plate"], False)
    total = float(sim.mass.sum())
    n0 = int(sim.n_particles)
    r_max = info["r_max_m"]
    z_cut = geom.outlet_z_m - r_max
    mg_d = total * 9.81 * 2.0 * float(np.mean(sim.rad))
    rows = []
    state = {"reason": "max_time"}

    def watch(s):
        below = s.pos[:, 2] < z_cut
        dis = float(s.mass[below].sum())
        inh = float(s.mass[~below].sum())
        ke_t = 0.5 * float(np.sum(s.mass * np.sum(s.vel ** 2, axis=1)))
        rows.append((s.time, dis, inh, s.removed_mass, s.kinetic_energy(), ke_t, s.bonds_intact))
        left = total - inh
        if s.time >= noflow_check_s and len(rows) and left < noflow_fraction * total and \
                abs(s.time - noflow_check_s) < 1.5 * record_every_s:
            state["reason"] = "no_flow"
            return True
        nwin = int(round(rest_window_s / record_every_s))
        if len(rows) > nwin and s.time > noflow_check_s:
            if abs(rows[-1 - nwin][2] - inh) <= 1e-3 * total and rows[-1][5] < rest_ke_fraction * mg_d:
                state["reason"] = "rest"
                return True
        return False

    rec = None
    if video:
        os.makedirs(out, exist_ok=True)
        rec = make_recorder(out, geom, info["floor_half_m"])
        rec(sim)

    def callback(s):
        if rec is not None:
            rec(s)
        return watch(s)

    try:
        sim.run(duration=max_s, progress=progress, callback=callback)
    finally:
        if rec is not None:
            rec.close()
    import pandas as pd
    ts = pd.DataFrame(rows, columns=["t_s", "discharged_mass_kg", "in_hopper_mass_kg",
                                     "lost_mass_kg", "kinetic_J", "kinetic_translational_J",
                                     "bonds_intact"])
    below = sim.pos[:, 2] < z_cut
    dis = float(sim.mass[below].sum())
    inh = float(sim.mass[~below].sum())
    lost = float(sim.removed_mass)
    frac = (total - inh) / total
    flowed = bool(frac >= flow_fraction)
    rate = flow_rate_fit(ts.t_s, ts.discharged_mass_kg + ts.lost_mass_kg) if flowed else 0.0
    if flowed and below.sum() > 10:
        ang = geometric_repose_angle(sim.pos[below, 0], sim.pos[below, 2], sim.rad[below],
                                     floor_z=floor_z)
    else:
        ang = {"left_deg": float("nan"), "right_deg": float("nan"), "mean_deg": float("nan"),
               "height_m": 0.0}
    res = HopperResult(
        flowed=flowed, opening_m=opening_m, scale=scale, seed=int(seed), discharged_mass_kg=dis,
        in_hopper_mass_kg=inh, lost_mass_kg=lost, total_mass_kg=total, discharged_fraction=frac,
        mass_flow_rate_kg_s=rate, repose_angle_deg=ang["mean_deg"],
        repose_angle_left_deg=ang["left_deg"], repose_angle_right_deg=ang["right_deg"],
        pile_height_m=ang["height_m"], particles=n0,
        simulated_s=float(sim.time), wall_s=time.perf_counter() - t_start, fill_wall_s=fill_wall,
        cache_hit=hit, dt_s=float(sim.dt), dt_limit_s=float(limit), bonds_installed=int(bonds),
        bonds_broken=int(sim.bonds_broken + sim.bonds_lost_by_separation),
        lost_particles=int(sim.removed), stop_reason=state["reason"], card_name=card.name,
        thresholds={"noflow_check_s": noflow_check_s, "noflow_fraction": noflow_fraction,
                    "flow_fraction": flow_fraction, "rest_ke_fraction_of_Mgd": rest_ke_fraction,
                    "rest_window_s": rest_window_s, "max_s": max_s,
                    "discharged_below_z_m": z_cut, "rate_fit_fraction": [0.2, 0.8],
                    "outlet_z_m": geom.outlet_z_m, "floor": floor,
                    "kept_extension_m": float(kept_extension_m)},
        timeseries=ts, final_sim=sim if keep_sim else None)
    if out is not None:
        os.makedirs(out, exist_ok=True)
        write_csv(os.path.join(out, "discharge.csv"),
                  ts[["t_s", "discharged_mass_kg", "in_hopper_mass_kg", "kinetic_J", "bonds_intact",
                      "lost_mass_kg", "kinetic_translational_J"]])
        write_snapshot_npz(os.path.join(out, "final.npz"), sim)
        if video:
            from dem.render import render_simulation
            import cv2
            img = render_simulation(sim, rec.camera, floor_z=0.0)
            ok, buf = cv2.imencode(".png", img)
            if ok:
                with atomic_open(os.path.join(out, "final_side.png"), "wb") as fh:
                    fh.write(buf.tobytes())
        write_text(os.path.join(out, "result.json"), json.dumps(_jsonable(res.to_dict()), indent=2) + "\n")
    return res


def _jsonable(d):
    out = {}
    for k, v in d.items():
        if isinstance(v, float) and not math.isfinite(v):
            out[k] = None
        elif isinstance(v, dict):
            out[k] = _jsonable(v)
        else:
            out[k] = v
    return out


def make_recorder(out: str, geom: HopperGeometry, floor_half: float, fps: float = 30.0,
                  every_s: float | None = None, image_size=(960, 720)):
    """Side-view (x-z, looking along +y) film of the trial: ``out/hopper.mp4`` (+ sidecar JSON),
    real time by default (one frame every 1/fps s of simulated time)."""
    try:
        from dem.render import VideoRecorder, hopper_side_view
    except ImportError:
        raise ValueError("--video needs dem.render (the renderer), which is not available") from None
    cam = hopper_side_view(geom.top_z_m, floor_half, image_size=image_size)
    return VideoRecorder(os.path.join(out, "hopper.mp4"), cam, fps=fps,
                         every_s=every_s if every_s else 1.0 / fps, floor_z=0.0)

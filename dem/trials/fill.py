"""The seed's layered bin fill (``dem fill``) and the bed files anchor runs start from.

Bin: floor plane z = 0 and four side planes bounding [-L/2, L/2] x [-W/2, W/2]; open top at the rim
z = H. Paper scale (the seed): 50 x 25 x 10 cm, four layers settled one after another, from the
bottom: coarse (card class ``coarse``, radii 2.5-5 mm) 10,000, coarse 10,000, fine (radii 1-2.5
mm) 40,000, fine 40,000 (100,000 particles). Quick scale (CI / demonstrations): a 16 x 8 cm
section of the bin (wide enough for the three-rod anchor, 25 mm rod spacing), the same 10 cm
walls, 500 + 500 coarse and 2,000 + 2,000 fine (5,000 particles, ~1/10 of the paper's counts per
area, so the fill is ~4.6 cm deep instead of ~9 cm).

Each layer is generated at random non-overlapping sites (:func:`dem.packing.lattice_positions`)
in the generation band ``gen_lo_m``-``gen_hi_m`` above the floor (default 10-30 cm, the seed's
"10-30 cm above the bin"; raised if the previous layer reaches into it), at rest, and:

1. falls freely with no damping (PFC local damping also brakes free fall: with 0.7 a particle
   falls at 0.3 g) for the fall time of the highest particle onto the current surface;
2. settles with PFC-style local damping ``local_damping`` (default 0.7; only while settling,
   anchor runs use none) until the **rest criterion**: total kinetic energy (translational +
   rotational) below ``ke_tol`` x M g d_mean, with M the mass of all particles in the bin and
   d_mean their mean diameter (default ke_tol 1e-4: an rms speed of ~3 mm/s at paper scale),
   checked every ``check_every_s``, for at least ``min_settle_s``. While settling, all velocities
   and spins are zeroed every ``reset_every_s`` (default 0 = never; tried at 0.05 s it slowed the settling of a fresh layer), a PFC-style
   "freeze" that stops free rollers (the seed card has no rolling resistance) and rattlers; the
   criterion is only tested at least half a reset interval after a reset. A layer that has not met it by
   ``max_settle_s`` is accepted with a warning (reported in the summary);

then a checkpoint (``OUT.fill.ckpt``) is written. Rerunning the same command resumes from the
last finished layer (the checkpoint records the spec, seed and card key and is refused if they
differ). At the end particles whose centre lies above the rim are removed (counted in the
summary) and ``OUT`` (npz, written atomically) holds ``pos_m``, ``radius_m``, ``class_index``,
``class_names``, ``particle_set_key`` (the card's), ``bin_m`` (L, W, H), ``spec_json`` and
``summary_json``, and the settled bed's contact state (format ``dem-bed-2``): ``vel_m_s``,
``omega_rad_s``, and every contact with a non-zero history (tangential spring displacement in m,
rolling spring in its own units, as the engine keeps them): particle pairs ``contact_pairs`` (bed
indices a < b) with ``contact_hist``, particle-wall contacts ``wall_contacts`` (bed index, bin wall
index) with ``wall_hist``. A run that starts from the bed restores them, so its contacts carry the
settled friction forces at t = 0 (without them a reloaded bed first slips to rebuild its friction
forces, and bonds installed at t = 0 break in that slip: ``studies/anchor_bonds``). Beds of the
older format ``dem-bed-1`` (positions only) still load, without a contact state.

The time step is ``dt_fraction`` x the engine's stability limit sqrt(m_min / k_max) (default 0.25:
5.2e-6 s with the seed card; the engine's own default is 0.2). Measured: at 0.4-0.5 a settled
packing with the seed card's linear dashpot (e = 0.3) and local damping 0.7 gains energy (its
kinetic energy never falls below ~10x the rest threshold), at 0.2-0.3 it does not.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from dem.engine import geometry as geo
from dem.io.card import Card, load_card
from dem.util.files import atomic_open
from dem.io.checkpoint import load_checkpoint
from dem.engine.packing import lattice_positions
from dem.engine.neighbors import carry_pair_state, carry_wall_state
from dem.engine.simulation import Simulation

FILL_FORMAT = "dem-bed-2"
#: formats load_bed reads (dem-bed-1: positions only, no contact state)
READABLE_FORMATS = ("dem-bed-1", FILL_FORMAT)
G = 9.81


@dataclass
class FillSpec:
    """What a fill does (SI units). ``layers``: (card class name, count) from the bottom up."""

    length_m: float = 0.50
    width_m: float = 0.25
    height_m: float = 0.10
    layers: list = field(default_factory=lambda: [("coarse", 10000), ("coarse", 10000),
                                                  ("fine", 40000), ("fine", 40000)])
    gen_lo_m: float = 0.10
    gen_hi_m: float = 0.30
    dt_fraction: float = 0.25
    local_damping: float = 0.7
    ke_tol: float = 1e-4
    check_every_s: float = 0.005
    min_settle_s: float = 0.02
    max_settle_s: float = 1.0
    reset_every_s: float = 0.0
    scale: str = "custom"

    def validate(self, card: Card | None = None) -> None:
        for name in ("length_m", "width_m", "height_m", "gen_hi_m", "ke_tol", "check_every_s",
                     "max_settle_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"fill {name} must be a finite number > 0, got {v!r}")
        if not 0 <= self.gen_lo_m < self.gen_hi_m:
            raise ValueError(f"fill gen_lo_m must be in [0, gen_hi_m = {self.gen_hi_m}) m, got {self.gen_lo_m}")
        if not 0 < self.dt_fraction <= 1:
            raise ValueError(f"fill dt_fraction must be in (0, 1], got {self.dt_fraction}")
        if not 0 <= self.local_damping < 1:
            raise ValueError(f"fill local_damping must be in [0, 1), got {self.local_damping}")
        if not self.layers:
            raise ValueError("fill layers must be a non-empty list of (class, count)")
        for k, (cls, n) in enumerate(self.layers):
            if int(n) < 1:
                raise ValueError(f"fill layers[{k}] count must be >= 1, got {n}")
            if card is not None:
                card.particle_class(cls)

    def to_json(self) -> str:
        d = dataclasses.asdict(self)
        d["layers"] = [[c, int(n)] for c, n in self.layers]
        return json.dumps(d, sort_keys=True)


def paper_spec() -> FillSpec:
    return FillSpec(scale="paper")


def quick_spec() -> FillSpec:
    return FillSpec(length_m=0.16, width_m=0.08, layers=[("coarse", 500), ("coarse", 500),
                                                         ("fine", 2000), ("fine", 2000)],
                    scale="quick")


SCALES = {"paper": paper_spec, "quick": quick_spec}


def spec_for_scale(scale: str) -> FillSpec:
    if scale not in SCALES:
        raise ValueError(f"scale must be one of {sorted(SCALES)}, got {scale!r}")
    return SCALES[scale]()


def add_bin_walls(sim: Simulation, length: float, width: float, wall_material: int) -> None:
    """Floor z = 0 and four inward-facing side planes at x = +/-L/2, y = +/-W/2."""
    sim.walls.add(geo.PLANE, geo.plane_row((0, 0, 0), (0, 0, 1)), wall_material)
    for axis, half in ((0, 0.5 * length), (1, 0.5 * width)):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = -sign
            p = np.zeros(3)
            p[axis] = sign * half
            sim.walls.add(geo.PLANE, geo.plane_row(p, n), wall_material)


def _band_height(spec: FillSpec, r_max: float, n: int) -> float:
    """Height (m) of a generation band holding ``n`` lattice sites of radius ``r_max``."""
    s = 2.0 * r_max * 1.05
    per_row = (int((spec.length_m - 2 * r_max) / s) + 1) * (int((spec.width_m - 2 * r_max) / s) + 1)
    return (math.ceil(n / max(per_row, 1)) - 1) * s + 2.0 * r_max + 1e-9


def _new_fill_sim(spec: FillSpec, card: Card, seed: int, threads) -> tuple[Simulation, dict]:
    band = max(_band_height(spec, card.particle_class(c).radius.largest, int(n)) for c, n in spec.layers)
    top = max(spec.gen_hi_m, spec.gen_lo_m + band + spec.height_m) + 0.05
    lo = (-0.5 * spec.length_m - 0.01, -0.5 * spec.width_m - 0.01, -0.01)
    hi = (0.5 * spec.length_m + 0.01, 0.5 * spec.width_m + 0.01, top)
    # record every check interval (converted to steps once dt is known)
    sim = Simulation(lo, hi, seed=seed, threads=threads, record_every=1000)
    ids = card.apply(sim)
    add_bin_walls(sim, spec.length_m, spec.width_m, ids["wall"])
    return sim, ids


def surface_top(sim: Simulation) -> float:
    return float((sim.pos[:, 2] + sim.rad).max()) if sim.n_particles else 0.0


def _set_time_step(sim: Simulation, spec: FillSpec, card: Card) -> None:
    """dt from the whole card (the smallest radius of any class), fixed for the whole fill."""
    m_min = min(c.density * 4.0 / 3.0 * math.pi * _r_min(c) ** 3 for c in card.classes)
    c = card.data["contact"]
    if c["model"] != "linear":
        return  # hertz: the engine's default
    k = max(c["kn_N_per_m"], c["ks_N_per_m"])
    sim._dt_request = spec.dt_fraction * math.sqrt(m_min / k)


def _r_min(pclass) -> float:
    r = pclass.radius
    return float(getattr(r, "r_min", None) or r.radii[0])


def _rest_energy(sim: Simulation, spec: FillSpec) -> float:
    return spec.ke_tol * float(sim.mass.sum()) * G * 2.0 * float(sim.rad.mean())


def _fill_layer(sim: Simulation, spec: FillSpec, card: Card, ids: dict, k: int, progress: bool,
                log) -> dict:
    cls, n = spec.layers[k]
    pclass = card.particle_class(cls)
    r_max = pclass.radius.largest
    radii = pclass.radius.sample(int(n), sim.rng)
    surf = surface_top(sim)
    z_lo = max(spec.gen_lo_m, surf + 0.2 * r_max)
    z_hi = max(spec.gen_hi_m, z_lo + _band_height(spec, r_max, int(n)))
    if z_hi > sim.domain_hi[2]:
        raise ValueError(f"fill layer {k} does not fit under the domain top {sim.domain_hi[2]} m")
    lo = (-0.5 * spec.length_m, -0.5 * spec.width_m, z_lo)
    hi = (0.5 * spec.length_m, 0.5 * spec.width_m, z_hi)
    x = lattice_positions(int(n), lo, hi, r_max, sim.rng, bottom_first=False)
    sim.add_particles(x, radii, ids[cls])
    t0 = time.perf_counter()
    sim.prepare()
    sim.record_every = max(1, int(round(spec.check_every_s / sim.dt)))
    steps0 = sim.step
    # 1) free fall (no damping) until the highest particle reaches the current surface
    fall = math.sqrt(2.0 * max(float(x[:, 2].max()) - surf, 0.0) / G)
    sim.local_damping = 0.0
    sim.run(duration=fall, progress=progress)
    # 2) settle with local damping until the rest criterion holds
    sim.local_damping = spec.local_damping
    t_start = sim.time
    state = {"rested": False, "last_reset": sim.time, "resets": 0}

    def stop(s):
        since = s.time - state["last_reset"]
        if s.time - t_start >= spec.min_settle_s and since >= 0.5 * spec.reset_every_s \
                and s.kinetic_energy() < _rest_energy(s, spec):
            state["rested"] = True
            return True
        if spec.reset_every_s > 0 and since >= spec.reset_every_s - 1e-12:
            s.vel[:] = 0.0   # "freeze" step: stops rattlers and free rollers (no rolling
            s.omg[:] = 0.0   # resistance in the card); the contacts and their springs are kept
            state["last_reset"] = s.time
            state["resets"] += 1
        return False

    sim.run(duration=spec.max_settle_s, progress=progress, callback=stop)
    sim.local_damping = 0.0
    info = {"layer": k, "class": cls, "particles_added": int(n), "fall_s": fall,
            "settle_s": sim.time - t_start, "rested": state["rested"],
            "velocity_resets": state["resets"],
            "kinetic_J": sim.kinetic_energy(), "rest_threshold_J": _rest_energy(sim, spec),
            "steps": sim.step - steps0, "wall_s": time.perf_counter() - t0,
            "particles": sim.n_particles, "surface_top_m": surface_top(sim)}
    if not state["rested"]:
        log(f"warning: layer {k} did not meet the rest criterion within {spec.max_settle_s} s "
            f"(KE {info['kinetic_J']:.3g} J > {info['rest_threshold_J']:.3g} J)")
    return info


def _checkpoint_path(out: str) -> str:
    return os.fspath(out) + ".fill.ckpt"


def _meta(spec: FillSpec, card: Card, seed: int) -> dict:
    return {"spec": spec.to_json(), "key": card.particle_set_key(), "seed": int(seed)}


def run_fill(out: str, card: Card | None = None, scale: str = "quick", seed: int = 0,
             spec: FillSpec | None = None, threads: int | None = None, progress: bool = True,
             log=None) -> dict:
    """Fill the bin layer by layer (resumable); write the bed to ``out``; return the summary."""
    log = log or (lambda msg: sys.stderr.write(msg + "\n"))
    card = card if card is not None else load_card(None)
    spec = spec if spec is not None else spec_for_scale(scale)
    spec.validate(card)
    meta = _meta(spec, card, seed)
    if os.path.exists(out):
        try:
            bed = load_bed(out)
        except ValueError:
            bed = None
        same = bed is not None and bed.spec_json == meta["spec"] and bed.key == meta["key"] \
            and bed.summary.get("seed") == seed
        if same and bed.contacts is not None:
            log(f"{out}: bed already complete (same spec, seed and card particle set); nothing to do")
            return bed.summary
        if same:
            log(f"{out}: an older bed of positions only (format dem-bed-1); filling again to save "
                f"its contact state")
    ckpt = _checkpoint_path(out)
    layers_info: list = []
    t_wall0 = time.perf_counter()
    if os.path.exists(ckpt):
        sim = load_checkpoint(ckpt)
        saved = getattr(sim, "fill_meta", None)
        if saved is None or {k: saved[k] for k in meta} != meta:
            raise ValueError(f"checkpoint {ckpt!r} belongs to a different fill (spec, seed or card "
                             f"particle set); delete it or choose another --out")
        ids = saved["ids"]
        layers_info = list(saved["layers"])
        log(f"resuming {ckpt}: {len(layers_info)} of {len(spec.layers)} layers done")
    else:
        sim, ids = _new_fill_sim(spec, card, seed, threads)
    if threads is not None:
        sim.threads = threads
    _set_time_step(sim, spec, card)
    for k in range(len(layers_info), len(spec.layers)):
        info = _fill_layer(sim, spec, card, ids, k, progress, log)
        layers_info.append(info)
        log(f"layer {k} ({info['class']}, {info['particles_added']}): settled in "
            f"{info['fall_s'] + info['settle_s']:.3f} s simulated, {info['wall_s']:.1f} s wall, "
            f"surface top {info['surface_top_m']:.4f} m")
        sim.fill_meta = {**meta, "ids": ids, "layers": layers_info}
        sim.save_checkpoint(ckpt)
    # remove particles above the rim (centre above z = H)
    above = np.flatnonzero(sim.pos[:, 2] > spec.height_m)
    n_before = sim.n_particles
    removed_escaped = int(sim.removed)
    if above.size:
        sim.remove_particles(above)
    names = [c.name for c in card.classes]
    mat_to_class = {ids[nm]: i for i, nm in enumerate(names)}
    class_index = np.array([mat_to_class[int(m)] for m in sim.mat], dtype=np.int64)
    summary = {
        "scale": spec.scale, "seed": int(seed), "bin_m": [spec.length_m, spec.width_m, spec.height_m],
        "particles": int(sim.n_particles), "particles_generated": int(sum(n for _, n in spec.layers)),
        "removed_above_rim": int(above.size), "removed_leaving_domain": removed_escaped,
        "dt_s": float(sim.dt), "dt_limit_s": float(sim.dt_limit), "local_damping_settle": spec.local_damping,
        "rest_criterion": f"KE < {spec.ke_tol:g} x M g d_mean",
        "simulated_s": float(sim.time), "steps": int(sim.step),
        "particle_steps": int(sum(li["steps"] * li["particles"] for li in layers_info)),
        "wall_s_this_session": time.perf_counter() - t_wall0,
        "wall_s_layers": float(sum(li["wall_s"] for li in layers_info)),
        "all_layers_rested": bool(all(li["rested"] for li in layers_info)),
        "surface_height_m": float(surface_height(sim.pos, sim.rad, spec.length_m, spec.width_m)),
        "layers": layers_info, "particles_before_rim_cut": int(n_before),
    }
    summary["particle_steps_per_s"] = summary["particle_steps"] / max(summary["wall_s_layers"], 1e-9)
    contacts = contact_state_of(sim)
    summary["contact_histories"] = {"pairs": int(contacts.pair_ab.shape[0]),
                                    "wall": int(contacts.wall_pk.shape[0])}
    save_bed(out, sim.pos, sim.rad, class_index, names, card.particle_set_key(),
             (spec.length_m, spec.width_m, spec.height_m), spec.to_json(), summary, contacts)
    if os.path.exists(ckpt):
        os.unlink(ckpt)
    return summary


# ---------------------------------------------------------------------- bed files
@dataclass
class ContactState:
    """The contact state of a settled bed, by bed particle index (SI units).

    ``vel`` (n, 3) m/s and ``omg`` (n, 3) rad/s per particle; ``pair_ab`` (p, 2) the particle
    pairs (a < b) with a non-zero history ``pair_hist`` (p, 6) as seen from a (tangential spring
    displacement m, rolling spring); ``wall_pk`` (w, 2) (particle, bin wall index) with
    ``wall_hist`` (w, 6); ``n_walls`` the number of bin walls the wall indices refer to."""

    vel: np.ndarray
    omg: np.ndarray
    pair_ab: np.ndarray
    pair_hist: np.ndarray
    wall_pk: np.ndarray
    wall_hist: np.ndarray
    n_walls: int


@dataclass
class Bed:
    pos: np.ndarray
    rad: np.ndarray
    class_index: np.ndarray
    class_names: list
    key: str
    bin_m: tuple
    spec_json: str
    summary: dict
    contacts: ContactState | None = None

    @property
    def length(self):
        return self.bin_m[0]

    @property
    def width(self):
        return self.bin_m[1]

    @property
    def height(self):
        return self.bin_m[2]

    def digest(self) -> str:
        """SHA-256 of the bed's particles and contact state (what a run starting from it sees)."""
        h = hashlib.sha256(self.pos.tobytes() + self.rad.tobytes())
        if self.contacts is not None:
            c = self.contacts
            for a in (c.vel, c.omg, c.pair_ab, c.pair_hist, c.wall_pk, c.wall_hist):
                h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()


def contact_state_of(sim: Simulation) -> ContactState:
    """The contact state of ``sim`` (prepared, walls = the bin walls only), indexed by the
    particles' current order (the order the bed file stores them in)."""
    if len(sim.tools) or sim.fixed.any():
        raise ValueError("a bed's contact state is taken from a fill (no tools, no fixed spheres)")
    keep = np.any(sim.pair_hist != 0.0, axis=1)
    pair_ab = np.stack([sim.pair_i[keep], sim.pair_j[keep]], axis=1).astype(np.int64)
    wkeep = np.any(sim.cand_hist != 0.0, axis=1)
    wall_pk = np.stack([sim.cand_p[wkeep], sim.cand_k[wkeep]], axis=1).astype(np.int64)
    return ContactState(sim.vel.copy(), sim.omg.copy(), pair_ab, sim.pair_hist[keep].copy(),
                        wall_pk, sim.cand_hist[wkeep].copy(), len(sim.walls))


def restore_contact_state(sim: Simulation, state: ContactState, sim_to_bed: np.ndarray) -> int:
    """Give ``sim`` (prepared; its first ``state.n_walls`` walls are the bin walls) the bed's
    contact histories. ``sim_to_bed[i]`` is the bed index of sim particle i (after any sort).
    Contacts involving a particle not in ``sim`` (subset) are skipped. The springs are kept as
    displacements: under a card with other stiffnesses they carry other forces (capped by its
    friction at the first step). Returns the number of particle-pair histories restored."""
    n_bed = state.vel.shape[0]
    bed_to_sim = np.full(n_bed, -1, dtype=np.int64)
    bed_to_sim[sim_to_bed] = np.arange(sim_to_bed.size)
    no_bonds_i8, no_bonds_f = np.zeros(0, dtype=np.int8), np.zeros(0)  # histories only, no bonds
    carry_pair_state(bed_to_sim, state.pair_ab[:, 0].copy(), state.pair_ab[:, 1].copy(),
                     state.pair_hist, no_bonds_i8, no_bonds_f, sim.pair_start, sim.pair_j,
                     sim.pair_hist, no_bonds_i8, no_bonds_f)
    carry_wall_state(bed_to_sim, state.wall_pk[:, 0].copy(), state.wall_pk[:, 1].copy(),
                     state.wall_hist, sim.cand_start, sim.cand_k, sim.cand_hist)
    sim._forces_valid = False
    return int(np.count_nonzero(np.any(sim.pair_hist != 0.0, axis=1)))


def save_bed(path, pos, rad, class_index, class_names, key, bin_m, spec_json, summary,
             contacts: ContactState | None = None) -> None:
    """Write a bed file atomically (format ``dem-bed-2``; without ``contacts`` the contact
    state arrays are empty and the bed loads with ``contacts = None``)."""
    c = contacts
    with atomic_open(path, "wb") as fh:
        np.savez(fh, format=FILL_FORMAT, pos_m=pos, radius_m=rad, class_index=class_index,
                 class_names=np.array(class_names), particle_set_key=key,
                 bin_m=np.asarray(bin_m, dtype=float), spec_json=spec_json,
                 summary_json=json.dumps(summary), has_contacts=c is not None,
                 vel_m_s=c.vel if c else np.zeros((0, 3)), omega_rad_s=c.omg if c else np.zeros((0, 3)),
                 contact_pairs=c.pair_ab if c else np.zeros((0, 2), dtype=np.int64),
                 contact_hist=c.pair_hist if c else np.zeros((0, 6)),
                 wall_contacts=c.wall_pk if c else np.zeros((0, 2), dtype=np.int64),
                 wall_hist=c.wall_hist if c else np.zeros((0, 6)),
                 n_bin_walls=c.n_walls if c else 0)


def _contacts_from(z) -> ContactState | None:
    if str(z["format"]) == "dem-bed-1" or not bool(z["has_contacts"]):
        return None
    return ContactState(z["vel_m_s"].copy(), z["omega_rad_s"].copy(), z["contact_pairs"].copy(),
                        z["contact_hist"].copy(), z["wall_contacts"].copy(), z["wall_hist"].copy(),
                        int(z["n_bin_walls"]))


def load_bed(path: str, card: Card | None = None) -> Bed:
    """Read a bed file; with ``card``, refuse it unless the card's particle set matches."""
    if not os.path.exists(path):
        raise ValueError(f"bed file {path!r} does not exist (make one with dem fill)")
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["format"]) not in READABLE_FORMATS:
                raise KeyError("format")
            bed = Bed(z["pos_m"].copy(), z["radius_m"].copy(), z["class_index"].copy(),
                      [str(s) for s in z["class_names"]], str(z["particle_set_key"]),
                      tuple(float(v) for v in z["bin_m"]), str(z["spec_json"]),
                      json.loads(str(z["summary_json"])), _contacts_from(z))
    except (KeyError, OSError, ValueError) as exc:
        raise ValueError(f"bed file {path!r} is not a {FILL_FORMAT} file ({exc})") from None
    if card is not None and bed.key != card.particle_set_key():
        raise ValueError(f"bed file {path!r} was filled with another particle set than the card "
                         f"{card.name!r} (sizes/densities differ); refill with this card")
    return bed


def surface_height(pos, rad, length, width, cell=None) -> float:
    """Mean surface height (m): mean over columns of the top (z + r) of the particles whose
    centres fall in each column (column side ``cell``, default 2 x the mean diameter)."""
    hm = height_map(pos, rad, length, width, cell)[0]
    return float(np.nanmean(hm))


def height_map(pos, rad, length, width, cell=None):
    """Surface height map (m): per cell, the highest particle top z + r; NaN where empty.
    Returns (map (nx, ny), x centres, y centres)."""
    cell = float(cell) if cell else 4.0 * float(np.mean(rad))
    nx = max(1, int(round(length / cell)))
    ny = max(1, int(round(width / cell)))
    ix = np.clip(((pos[:, 0] + 0.5 * length) / length * nx).astype(int), 0, nx - 1)
    iy = np.clip(((pos[:, 1] + 0.5 * width) / width * ny).astype(int), 0, ny - 1)
    hm = np.full((nx, ny), -np.inf)
    np.maximum.at(hm, (ix, iy), pos[:, 2] + rad)
    hm[~np.isfinite(hm)] = np.nan
    xc = -0.5 * length + (np.arange(nx) + 0.5) * length / nx
    yc = -0.5 * width + (np.arange(ny) + 0.5) * width / ny
    return hm, xc, yc


def build_bed_simulation(bed: Bed, card: Card, dt: float | None = None, dt_fraction: float = 0.25,
                         record_every: int = 100, seed: int = 0, threads: int | None = None,
                         z_top: float | None = None, margin: float = 0.01, subset=None, fixed=None):
    """A Simulation holding the bed in its bin with the card's (possibly new) contact
    properties; bonds are installed with the card's gap tolerance. Returns (sim, ids, bonds).

    ``subset`` (bool mask over the bed's particles, default all) chooses the particles to load;
    ``fixed`` (bool mask over the bed, default none) marks loaded ones as fixed spheres (see
    :mod:`dem.active_zone`). The time step does not depend on either (it follows the card).

    A bed with a contact state (format ``dem-bed-2``) gives the loaded particles their settled
    velocities, spins and contact histories before the bonds are installed; ``sim.bed_histories``
    is the number of particle-pair histories restored (0 for a positions-only bed)."""
    n_bed = bed.rad.size
    subset = np.ones(n_bed, dtype=bool) if subset is None else np.asarray(subset, dtype=bool)
    fixed = np.zeros(n_bed, dtype=bool) if fixed is None else np.asarray(fixed, dtype=bool)
    if subset.shape != (n_bed,) or fixed.shape != (n_bed,):
        raise ValueError(f"subset and fixed must be boolean masks over the bed's {n_bed} particles")
    z_top = z_top if z_top is not None else bed.height + 0.12
    lo = (-0.5 * bed.length - margin, -0.5 * bed.width - margin, -margin)
    hi = (0.5 * bed.length + margin, 0.5 * bed.width + margin, z_top)
    sim = Simulation(lo, hi, dt=dt, record_every=record_every, seed=seed, threads=threads)
    ids = card.apply(sim)
    add_bin_walls(sim, bed.length, bed.width, ids["wall"])
    n_bin_walls = len(sim.walls)
    c = bed.contacts
    if c is not None and c.n_walls != n_bin_walls:
        raise ValueError(f"bed contact state refers to {c.n_walls} bin walls, the bin has {n_bin_walls}")
    first_id = sim.next_id
    added = []
    for ci, name in enumerate(bed.class_names):
        sel = (bed.class_index == ci) & subset
        if np.any(sel):
            sim.add_particles(bed.pos[sel], bed.rad[sel], ids[card.particle_class(name).name],
                              velocities=None if c is None else c.vel[sel],
                              omegas=None if c is None else c.omg[sel],
                              check_overlap=False, fixed=fixed[sel])
            added.append(np.flatnonzero(sel))
    if dt is None and card.data["contact"]["model"] == "linear":
        _set_time_step(sim, FillSpec(dt_fraction=dt_fraction), card)
    sim.prepare()
    sim.bed_histories = 0
    if c is not None:
        bed_of_id = np.concatenate(added)
        sim.bed_histories = restore_contact_state(sim, c, bed_of_id[sim.ids - first_id])
    bonds = 0
    law = card.contact_law()
    if law.bond_tensile_N > 0 or law.bond_shear_N > 0:
        bonds = sim.install_bonds(card.bond_gap_tolerance)
    return sim, ids, bonds

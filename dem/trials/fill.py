"""The seed's layered bin fill (``dem fill``), writing the bed file anchor runs start from.

Bin: floor plane z = 0 and four side planes bounding [-L/2, L/2] x [-W/2, W/2]; open top at the rim
z = H. Paper scale (the seed): 50 x 25 x 10 cm, four layers settled one after another, from the
bottom: coarse (card class ``coarse``, radii 2.5-5 mm) 10,000, coarse 10,000, fine (radii 1-2.5
mm) 40,000, fine 40,000 (100,000 particles). Quick scale (CI / demonstrations): a 16 x 8 cm
section of the bin (wide enough for the three-rod anchor, 25 mm rod spacing), the same 10 cm
walls, 500 + 500 coarse and 2,000 + 2,000 fine (5,000 particles, ~1/10 of the paper's counts per
area, so the fill is ~4.6 cm deep instead of ~9 cm).

Each layer is generated at random non-overlapping sites (:func:`dem.engine.packing.lattice_positions`)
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

Bed files and their contact state: :mod:`dem.trials.bed`.

With ``vtk_every_s`` a ParaView series (:class:`dem.render.vtk_series.VtkSeries`) goes into the
folder :func:`vtk_folder` (``OUT`` without ``.npz`` plus ``_vtk``): a frame every so many
simulated seconds while the fill is simulated, the first at t = 0 (layer 0 at its generation
sites), the last the bed as written (after the rim cut). A fill resumed from its checkpoint
continues the series: the frames up to the checkpoint's time are kept, later ones (of the
interrupted layer) are rewritten, so the numbering and the times go on as in an uninterrupted
fill (a fill first run without ``vtk_every_s`` starts its series at the resume time). A bed that
is already complete is not simulated again, and its series, if any, is left as it was.

The time step is ``dt_fraction`` x the engine's stability limit sqrt(m_min / k_max) (default 0.25:
5.2e-6 s with the seed card; the engine's own default is 0.2). Measured: at 0.4-0.5 a settled
packing with the seed card's linear dashpot (e = 0.3) and local damping 0.7 gains energy (its
kinetic energy never falls below ~10x the rest threshold), at 0.2-0.3 it does not.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from dem.engine.packing import lattice_positions
from dem.engine.simulation import Simulation
from dem.io.card import Card, load_card
from dem.io.checkpoint import load_checkpoint
from dem.render.vtk_series import chain, series_for
from dem.trials.bed import add_bin_walls, contact_state_of, load_bed, save_bed, surface_height
from dem.trials.common import G, check_choice, set_card_time_step, weight_diameter
from dem.util.errors import require_positive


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
    """The fill of ``scale`` (``"paper"`` or ``"quick"``)."""
    check_choice("scale", scale, sorted(SCALES))
    return SCALES[scale]()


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
    """Height (m) of the highest particle top z + r (0 without particles)."""
    return float((sim.pos[:, 2] + sim.rad).max()) if sim.n_particles else 0.0


def rest_energy(sim: Simulation, spec: FillSpec) -> float:
    """The fill's rest threshold (J): ``spec.ke_tol`` x M g d_mean of the particles in the bin."""
    return weight_diameter(sim, spec.ke_tol)


def _fill_layer(sim: Simulation, spec: FillSpec, card: Card, ids: dict, k: int, progress: bool,
                log, series=None) -> dict:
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
    if series is not None:
        series(sim)   # a frame with the new layer when one is due (always at t = 0)
    # 1) free fall (no damping) until the highest particle reaches the current surface
    fall = math.sqrt(2.0 * max(float(x[:, 2].max()) - surf, 0.0) / G)
    sim.local_damping = 0.0
    sim.run(duration=fall, progress=progress, callback=series)
    # 2) settle with local damping until the rest criterion holds
    sim.local_damping = spec.local_damping
    t_start = sim.time
    state = {"rested": False, "last_reset": sim.time, "resets": 0}

    def stop(s):
        since = s.time - state["last_reset"]
        if s.time - t_start >= spec.min_settle_s and since >= 0.5 * spec.reset_every_s \
                and s.kinetic_energy() < rest_energy(s, spec):
            state["rested"] = True
            return True
        if spec.reset_every_s > 0 and since >= spec.reset_every_s - 1e-12:
            s.vel[:] = 0.0   # "freeze" step: stops rattlers and free rollers (no rolling
            s.omg[:] = 0.0   # resistance in the card); the contacts and their springs are kept
            state["last_reset"] = s.time
            state["resets"] += 1
        return False

    sim.run(duration=spec.max_settle_s, progress=progress, callback=chain(series, stop))
    sim.local_damping = 0.0
    info = {"layer": k, "class": cls, "particles_added": int(n), "fall_s": fall,
            "settle_s": sim.time - t_start, "rested": state["rested"],
            "velocity_resets": state["resets"],
            "kinetic_J": sim.kinetic_energy(), "rest_threshold_J": rest_energy(sim, spec),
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


def vtk_folder(out: str) -> str:
    """The folder of the fill's ParaView series: ``OUT`` without ``.npz``, plus ``_vtk``."""
    stem = os.fspath(out)
    return (stem[:-4] if stem.endswith(".npz") else stem) + "_vtk"


def run_fill(out: str, card: Card | None = None, scale: str = "quick", seed: int = 0,
             spec: FillSpec | None = None, threads: int | None = None, progress: bool = True,
             log=None, vtk_every_s: float | None = None) -> dict:
    """Fill the bin layer by layer (resumable); write the bed to ``out``; return the summary.
    With ``vtk_every_s`` (s, simulated) a ParaView series in :func:`vtk_folder` (see the module
    docstring: continued on resume, not written for a bed already complete)."""
    log = log or (lambda msg: sys.stderr.write(msg + "\n"))
    card = card if card is not None else load_card(None)
    spec = spec if spec is not None else spec_for_scale(scale)
    spec.validate(card)
    if vtk_every_s is not None:
        require_positive("vtk_every_s", vtk_every_s, "s")
    meta = _meta(spec, card, seed)
    done = _finished_bed(out, meta, seed, log)
    if done is not None:
        return done
    ckpt = _checkpoint_path(out)
    t_wall0 = time.perf_counter()
    sim, ids, layers_info = _start_or_resume(ckpt, meta, spec, card, seed, threads, log)
    set_card_time_step(sim, card, spec.dt_fraction)  # from the whole card: fixed for the fill
    series = series_for(vtk_folder(out), vtk_every_s)
    if series is not None:   # resumed: the frames up to the checkpoint; else a new series
        series.keep_frames(sim.time if layers_info else -np.inf)
    for k in range(len(layers_info), len(spec.layers)):
        info = _fill_layer(sim, spec, card, ids, k, progress, log, series)
        layers_info.append(info)
        log(f"layer {k} ({info['class']}, {info['particles_added']}): settled in "
            f"{info['fall_s'] + info['settle_s']:.3f} s simulated, {info['wall_s']:.1f} s wall, "
            f"surface top {info['surface_top_m']:.4f} m")
        sim.fill_meta = {**meta, "ids": ids, "layers": layers_info}
        sim.save_checkpoint(ckpt)
    summary = _write_bed(out, sim, spec, card, ids, seed, layers_info, t_wall0)
    if series is not None:
        series.finish(sim)   # the bed as written, after the rim cut
    if os.path.exists(ckpt):
        os.unlink(ckpt)
    return summary


def _finished_bed(out: str, meta: dict, seed: int, log) -> dict | None:
    """The summary of the bed already at ``out`` when it is this fill's, complete with its
    contact state; None when the fill has to run (no bed, another fill's, or positions only)."""
    if not os.path.exists(out):
        return None
    try:
        bed = load_bed(out)
    except ValueError:
        return None
    same = bed.spec_json == meta["spec"] and bed.key == meta["key"] and bed.summary.get("seed") == seed
    if same and bed.contacts is not None:
        log(f"{out}: bed already complete (same spec, seed and card particle set); nothing to do")
        return bed.summary
    if same:
        log(f"{out}: an older bed of positions only (format dem-bed-1); filling again to save "
            f"its contact state")
    return None


def _start_or_resume(ckpt: str, meta: dict, spec: FillSpec, card: Card, seed: int, threads, log):
    """(sim, material ids, finished layers' infos): from the layer checkpoint ``ckpt`` when
    there is one (ValueError if it belongs to another fill), else a new empty bin."""
    layers_info: list = []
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
    return sim, ids, layers_info


def _write_bed(out: str, sim: Simulation, spec: FillSpec, card: Card, ids: dict, seed: int,
               layers_info: list, t_wall0: float) -> dict:
    """Cut the particles above the rim (centre above z = H), write the bed file ``out`` and
    return the fill's summary."""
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
    return summary

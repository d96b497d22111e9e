"""The anchor run (``dem anchor``): insert, drag, retract a rigid tool through a filled bin.

Start: a bed from ``dem fill`` (only contact properties come from the card). The bed's saved
contact state (velocities, friction and rolling springs; bed format ``dem-bed-2``) is restored,
then the card's bonds are installed on the settled bed with the card's gap tolerance, its contact
forces included. A positions-only bed (format ``dem-bed-1``) still runs, with a warning: its
contacts start without springs and most bonds break in the first milliseconds
(``studies/anchor_bonds``). Motion (x = drag direction, z up;
the tool's reference point, e.g. the middle rod's tip, starts ``clearance_m`` above the mean bed
surface at x = -drag/2, y = 0):

* insert: straight down by depth + clearance at ``insert_speed_m_s``;
* drag: +x by ``drag_m`` at ``drag_speed_m_s``;
* retract: straight up by depth + clearance at ``retract_speed_m_s``;
* hold: ``hold_s`` at rest above the surface (forces should have returned to ~0).

Paper scale defaults (the seed: insert 5 cm, drag 20 cm, retract 5 cm, 3 s in all): clearance 5
mm, insert 55 mm at 0.11 m/s (0.5 s), drag 200 mm at 0.10 m/s (2.0 s), retract 55 mm at 0.11 m/s
(0.5 s), so the three phases take 3.0 s. Quick scale (5,000-particle 16 x 8 cm bed ~4.6 cm deep):
depth 30 mm, drag 80 mm, all speeds 0.2 m/s. Orientation: rotation of the tool by
``orientation_deg`` about +y (horizontal, perpendicular to the drag); +10 deg tilts the rods'
tops forward (towards +x, the drag direction), so the tips trail.

Local damping (``local_damping``, default 0 = none): PFC-style local damping of the particles
during the run (PFC3D applies 0.7 by default; a force history made with it is not comparable to
one without, ``calib gap``'s effect ``local_damping``).

Active zone (``zone_margin_m``, default None = the whole bed): simulate only the particles
within that horizontal distance of the tool's footprint, behind a shell of fixed particles
(:mod:`dem.trials.active_zone`). Experimental: with the seed card the forces are far from the whole bed's
even at a margin of one insertion depth (``studies/anchor_zone``).

Sleeping far field (``sleep_margin_m``, default None = every particle awake): particles at rest
farther than the margin from the tool sleep and wake when the tool or moving soil reaches them
(:mod:`dem.engine.sleep`; ``sleep_speed_m_s`` is the speed of "at rest"). The forces are an
approximation of the whole bed's; ``studies/sleeping_far_field`` measures how close. forces.csv
then has the column ``particles_awake``.

Verlet skin (``skin_factor``, default None = the engine's 0.4 x the largest radius): the lists
hold the pairs closer than the skin and are rebuilt when a particle has moved half of it. With
the seed's radii of 1-5 mm a skin set by the 5 mm grains lists about three pairs per touching
one; 0.2 lists fewer and rebuilds more often (``benchmarks/README.md``: 1.1-1.35x at the paper
scale). The physics is the same; the results differ from the default's at the rounding level,
which a granular flow amplifies like any other rounding change.

Interruption: every ``checkpoint_every_s`` simulated seconds (default 0.05 s) the run saves
``OUT/anchor.ckpt``; the same command run again resumes from it (bitwise the same result as an
uninterrupted run; refused if the bed, card, tool or configuration differ) and deletes it at the
end. With ``--video`` there are no checkpoints (a film cannot be resumed).

Signs (forces of the soil on the tool, interval-averaged over the steps between samples):
``holding_N`` = -F_x (positive when the soil resists the drag); ``perpendicular_N`` = +F_z
(positive when the soil pushes the tool up, out of the regolith, i.e. the insertion resistance
the arm must overcome by pushing into the regolith); during retraction, soil held on or above
the tool pulls it down: ``perpendicular_N`` < 0, and ``peak_disengagement_N`` = max(-perpendicular_N)
over the retract phase.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from dem.trials.active_zone import split_zone, tool_footprint
from dem.trials.bed import Bed, build_bed_simulation, height_map, load_bed
from dem.io.card import Card, load_card
from dem.util.files import atomic_open, write_csv, write_text
from dem.io.checkpoint import load_checkpoint
from dem.engine.kinematics import PrescribedMotion
from dem.engine.sleep import SleepPolicy
from dem.io.tool_spec import ToolSpec, load_tool_spec


@dataclass
class AnchorConfig:
    depth_m: float = 0.05
    drag_m: float = 0.20
    clearance_m: float = 0.005
    insert_speed_m_s: float = 0.11
    drag_speed_m_s: float = 0.10
    retract_speed_m_s: float = 0.11
    hold_s: float = 0.02
    orientation_deg: float = 0.0
    sample_hz: float = 1000.0
    dt_fraction: float = 0.25
    start_x_m: float | None = None
    zone_margin_m: float | None = None
    sleep_margin_m: float | None = None
    sleep_speed_m_s: float = 1e-4
    skin_factor: float | None = None
    checkpoint_every_s: float = 0.05
    local_damping: float = 0.0

    def validate(self) -> None:
        for name in ("depth_m", "drag_m", "insert_speed_m_s", "drag_speed_m_s",
                     "retract_speed_m_s", "sample_hz", "dt_fraction"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"anchor {name} must be a finite number > 0, got {v!r}")
        for name in ("clearance_m", "hold_s", "checkpoint_every_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"anchor {name} must be a finite number >= 0, got {v!r}")
        if not -45.0 <= self.orientation_deg <= 45.0:
            raise ValueError(f"orientation must be in [-45, 45] deg, got {self.orientation_deg}")
        if not 0.0 <= self.local_damping < 1.0:
            raise ValueError(f"anchor local_damping must be in [0, 1), got {self.local_damping}")
        if self.dt_fraction > 1:
            raise ValueError(f"anchor dt_fraction must be in (0, 1], got {self.dt_fraction}")
        m = self.zone_margin_m
        if m is not None and not (isinstance(m, (int, float)) and math.isfinite(m) and m >= 0):
            raise ValueError(f"anchor zone_margin_m must be a finite number >= 0 m (or None for "
                             f"the whole bed), got {m!r}")
        f = self.skin_factor
        if f is not None and not (isinstance(f, (int, float)) and math.isfinite(f) and 0.05 <= f <= 1.0):
            raise ValueError(f"anchor skin_factor must be in [0.05, 1] (x the largest radius; None "
                             f"for the engine's 0.4), got {f!r}")
        policy = self.sleep_policy()
        if policy is not None:
            policy.validate()

    def sleep_policy(self) -> SleepPolicy | None:
        """The engine's sleep policy of this run (None: every particle stays awake)."""
        if self.sleep_margin_m is None:
            return None
        return SleepPolicy(margin_m=self.sleep_margin_m, speed_m_s=self.sleep_speed_m_s)


def paper_config(**kw) -> AnchorConfig:
    return AnchorConfig(**kw)


def quick_config(**kw) -> AnchorConfig:
    base = dict(depth_m=0.03, drag_m=0.08, insert_speed_m_s=0.2, drag_speed_m_s=0.2,
                retract_speed_m_s=0.2)
    base.update(kw)
    return AnchorConfig(**base)


def anchor_motion(cfg: AnchorConfig, surface_z: float, start_x: float):
    """PrescribedMotion and the phase boundary times (t_insert_end, t_drag_end, t_retract_end)."""
    z_top = surface_z + cfg.clearance_m
    z_bot = surface_z - cfg.depth_m
    t1 = (z_top - z_bot) / cfg.insert_speed_m_s
    t2 = t1 + cfg.drag_m / cfg.drag_speed_m_s
    t3 = t2 + (z_top - z_bot) / cfg.retract_speed_m_s
    t4 = t3 + max(cfg.hold_s, 1e-6)
    rv = [0.0, math.radians(cfg.orientation_deg), 0.0]
    x1 = start_x + cfg.drag_m
    pts = [[start_x, 0, z_top], [start_x, 0, z_bot], [x1, 0, z_bot], [x1, 0, z_top], [x1, 0, z_top]]
    return PrescribedMotion([0.0, t1, t2, t3, t4], pts, [rv] * 5), (t1, t2, t3, t4)


def _phase(t, bounds):
    t1, t2, t3, _ = bounds
    return np.where(t <= t1, "insert", np.where(t <= t2, "drag", np.where(t <= t3, "retract", "hold")))


def summarize(frame) -> dict:
    """The summary figures (N, N/m) of a ``forces.csv`` table (:func:`force_frame`)."""
    ins = frame[frame.phase == "insert"]
    drag = frame[frame.phase == "drag"]
    ret = frame[frame.phase == "retract"]
    out = {"peak_insertion_N": float(ins.perpendicular_N.max()) if len(ins) else float("nan"),
           "mean_holding_N": float(drag.holding_N.mean()) if len(drag) else float("nan"),
           "peak_holding_N": float(drag.holding_N.max()) if len(drag) else float("nan"),
           "holding_buildup_N_per_m": float("nan"),
           "peak_disengagement_N": float((-ret.perpendicular_N).max()) if len(ret) else float("nan"),
           "mean_perpendicular_drag_N": float(drag.perpendicular_N.mean()) if len(drag) else float("nan")}
    if len(drag) > 2:
        out["holding_buildup_N_per_m"] = float(np.polyfit(drag.drag_distance_m, drag.holding_N, 1)[0])
    return out


def _plots(out_dir, frame, maps, bounds):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for a, col, lab in ((ax[0], "holding_N", "holding (N, + resists drag)"),
                        (ax[1], "perpendicular_N", "perpendicular (N, + soil pushes tool up)")):
        a.plot(frame.t_s, frame[col], lw=0.6)
        for t in bounds[:3]:
            a.axvline(t, color="k", ls=":", lw=0.8)
        a.set_ylabel(lab)
        a.axhline(0, color="grey", lw=0.5)
    ax[1].set_xlabel("t (s)")
    ax[0].set_title("anchor forces (phases: insert | drag | retract)")
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, "forces.png"), dpi=110)
    plt.close(fig)
    before, after, xc, yc = maps
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
    ext = [xc[0], xc[-1], yc[0], yc[-1]]
    vmin, vmax = np.nanmin([before, after]), np.nanmax([before, after])
    for a, m, t in ((ax[0], before, "surface before (m)"), (ax[1], after, "surface after (m)")):
        im = a.imshow(m.T, origin="lower", extent=ext, vmin=vmin, vmax=vmax, aspect="equal")
        a.set_title(t)
        fig.colorbar(im, ax=a, shrink=0.8)
    d = after - before
    lim = np.nanmax(np.abs(d)) or 1e-3
    im = ax[2].imshow(d.T, origin="lower", extent=ext, cmap="RdBu_r", vmin=-lim, vmax=lim, aspect="equal")
    ax[2].set_title("change (m): trench < 0 < mound")
    fig.colorbar(im, ax=ax[2], shrink=0.8)
    for a in ax:
        a.set_xlabel("x (m, drag +x)")
    ax[0].set_ylabel("y (m)")
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, "surface.png"), dpi=110)
    plt.close(fig)


def _video_recorder(path, bed: Bed | None = None):
    """A ``dem.render.VideoRecorder`` (side view along +y of the bin, 30 frames per simulated
    second... one frame every 1/30 s); clear ValueError when dem.render is not available."""
    try:
        from dem.render import Camera, VideoRecorder
    except ImportError:
        raise ValueError("--video needs dem.render (render_frame, VideoRecorder), which is not "
                         "available in this checkout yet; run without --video") from None
    length = bed.length if bed is not None else 0.5
    height = bed.height if bed is not None else 0.1
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    camera = Camera(center=(0.0, 0.0, 0.6 * height), width_m=1.1 * length)
    return VideoRecorder(path, camera, 30, 1.0 / 30)


def force_frame(sim, start_x: float, bounds) -> pd.DataFrame:
    """The ``forces.csv`` table of an anchor simulation so far (also of one loaded from an
    interrupted run's checkpoint): time, tool position, forces (N, signs as in the module
    docstring), torques on the tool about its reference point (N m, world axes, means over each
    record interval), drag distance (m), phase, intact bonds."""
    ts = sim.timeseries()
    frame = ts[["t_s"]].copy()
    frame["x_m"] = ts["anchor_xx_m"]
    frame["z_m"] = ts["anchor_xz_m"]
    frame["holding_N"] = -ts["anchor_Fx_mean_N"]
    frame["perpendicular_N"] = ts["anchor_Fz_mean_N"]
    frame["lateral_N"] = ts["anchor_Fy_mean_N"]
    frame["holding_instant_N"] = -ts["anchor_Fx_N"]
    frame["perpendicular_instant_N"] = ts["anchor_Fz_N"]
    for ax in "xyz":    # torque on the tool about its reference point (world frame)
        frame[f"torque_{ax}_Nm"] = ts[f"anchor_T{ax}_mean_Nm"]
    frame["drag_distance_m"] = np.clip(ts["anchor_xx_m"] - start_x, 0.0, None)
    frame["phase"] = _phase(frame.t_s.to_numpy(), bounds)
    frame["bonds_intact"] = ts["bonds_intact"]
    if "particles_asleep" in ts:
        frame["particles_awake"] = ts["particles"] - ts["particles_asleep"]
    return frame


def _sleep_summary(sim, frame) -> dict | None:
    """The sleep policy of the run and the share of particles awake (None: all were awake)."""
    policy = getattr(sim, "sleep_policy", None)
    if policy is None:
        return None
    awake = frame["particles_awake"] / sim.anchor_particles
    return {**asdict(policy), "awake_share_mean": float(awake.mean()),
            "awake_share_max": float(awake.max())}


def _run_identity(bed: Bed, card: Card, spec: ToolSpec, cfg: AnchorConfig) -> dict:
    """What a checkpoint must match to be resumed: the bed's particles, the card, tool and motion."""
    cfg_d = asdict(cfg)
    cfg_d.pop("checkpoint_every_s")
    if cfg_d["skin_factor"] is None:   # the default: checkpoints from before the option resume
        cfg_d.pop("skin_factor")
    return {"bed": bed.digest(),
            "card": json.dumps(card.data, sort_keys=True), "tool": json.dumps(spec.data, sort_keys=True),
            "config": json.dumps(cfg_d, sort_keys=True)}


def _new_anchor_sim(bed: Bed, card: Card, spec: ToolSpec, cfg: AnchorConfig, motion, t_end: float,
                    threads):
    """The simulation at t = 0 (bonds installed, tool added) and the zone split (or None)."""
    zone = None
    subset = fixed = None
    if cfg.zone_margin_m is not None:
        zone = split_zone(bed.pos, bed.rad, tool_footprint(spec.parts, motion, t_end), cfg.zone_margin_m)
        subset, fixed = zone.simulated, zone.shell
    sim, ids, bonds = build_bed_simulation(bed, card, dt_fraction=cfg.dt_fraction, threads=threads,
                                           z_top=bed.height + 0.15, subset=subset, fixed=fixed)
    sim.record_every = max(1, int(math.floor(1.0 / (cfg.sample_hz * sim.dt))))
    sim.local_damping = cfg.local_damping
    t = sim.add_tool("anchor", motion)
    spec.install(sim, t, ids["tool"])
    if cfg.skin_factor is not None:
        skin = cfg.skin_factor * float(sim.rad.max())
        if bonds and card.bond_gap_tolerance > skin:   # the bonded pairs must stay listed
            raise ValueError(f"anchor skin_factor {cfg.skin_factor} gives a skin of {skin:.3g} m, "
                             f"below the card's bond_gap_tolerance_m {card.bond_gap_tolerance:.3g} m")
        sim.set_skin(skin)
    sim.prepare()
    policy = cfg.sleep_policy()
    if policy is not None:
        sim.enable_sleeping(policy)
    sim.anchor_bonds_installed = int(bonds)
    sim.anchor_particles = sim.n_particles
    sim.anchor_zone = zone
    return sim


def plan_motion(bed: Bed, cfg: AnchorConfig, surface_map=None):
    """(start_x m, mean surface z m, PrescribedMotion, phase end times s) of ``cfg`` on ``bed``;
    ValueError if the drag does not fit in the bin or the depth exceeds the bed's.
    ``surface_map``: the bed's height map, when already computed."""
    start_x = cfg.start_x_m if cfg.start_x_m is not None else -0.5 * cfg.drag_m
    if start_x - 0.01 < -0.5 * bed.length or start_x + cfg.drag_m + 0.01 > 0.5 * bed.length:
        raise ValueError(f"drag {cfg.drag_m} m from x = {start_x} m does not fit in the "
                         f"{bed.length} m long bin")
    if surface_map is None:
        surface_map = height_map(bed.pos, bed.rad, bed.length, bed.width)[0]
    surface_z = float(np.nanmean(surface_map))
    if cfg.depth_m >= surface_z:
        raise ValueError(f"depth {cfg.depth_m} m must be less than the bed depth {surface_z:.4f} m")
    motion, bounds = anchor_motion(cfg, surface_z, start_x)
    return start_x, surface_z, motion, bounds


def _run_with_checkpoints(sim, total_steps: int, every: int, ckpt: str, recorder, progress: bool):
    """Advance ``sim`` to ``total_steps`` in chunks of ``every`` steps, saving ``ckpt`` after
    each chunk but the last (none when ``every >= total_steps``); one progress bar throughout."""
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=total_steps, initial=sim.step, unit="step", desc="anchor", mininterval=1.0)
    try:
        while sim.step < total_steps:
            n = min(every, total_steps - sim.step)
            sim.run(steps=n, callback=recorder)
            if bar is not None:
                bar.update(n)
            if sim.step < total_steps:
                sim.save_checkpoint(ckpt)
    finally:
        if bar is not None:
            bar.close()


def _surface_after(sim, bed: Bed, zone) -> np.ndarray:
    """Height map (m) of the bin after the run: the simulated particles and, with an active
    zone, the bed's particles left out of it."""
    pos1, rad1 = sim.pos, sim.rad
    if zone is not None:
        left_out = ~zone.simulated
        pos1 = np.concatenate([bed.pos[left_out], pos1])
        rad1 = np.concatenate([bed.rad[left_out], rad1])
    return height_map(pos1, rad1, bed.length, bed.width)[0]


def _resume_or_start(ckpt: str, bed: Bed, card: Card, spec: ToolSpec, cfg: AnchorConfig, motion,
                     bounds, threads, video: bool, log):
    """The simulation from the run's checkpoint ``ckpt`` (ValueError if it is another run's),
    or at t = 0 when there is none (or with ``video``: a film cannot be resumed)."""
    identity = _run_identity(bed, card, spec, cfg)
    if os.path.exists(ckpt) and not video:
        sim = load_checkpoint(ckpt)
        if getattr(sim, "anchor_identity", None) != identity:
            raise ValueError(f"checkpoint {ckpt!r} belongs to another anchor run (bed, card, tool or "
                             f"configuration differ); delete it or choose another --out")
        log(f"resuming {ckpt} at t = {sim.time:.4f} s")
        if threads is not None:
            sim.threads = threads
        return sim
    sim = _new_anchor_sim(bed, card, spec, cfg, motion, bounds[3], threads)
    sim.anchor_identity = identity
    if bed.contacts is None and sim.anchor_bonds_installed:
        log("warning: the bed holds positions only (format dem-bed-1): its contacts start "
            "without friction springs and most bonds break in the first milliseconds; "
            "refill it with this version of dem fill")
    return sim


def run_anchor(out_dir: str, bed: Bed | str, card: Card | None = None, tool: ToolSpec | str = "three_rod",
               cfg: AnchorConfig | None = None, threads: int | None = None, progress: bool = True,
               video: bool = False, plots: bool = True, log=None,
               vtk_every_s: float | None = None) -> dict:
    """Run the anchor test (resumable, see the module docstring); write forces.csv,
    summary.json, surface.npz/png, forces.png; with ``vtk_every_s`` (s, simulated) a ParaView
    series in ``out_dir/vtk`` (:class:`dem.render.vtk_series.VtkSeries`)."""
    log = log or (lambda msg: sys.stderr.write(msg + "\n"))
    card = card if card is not None else load_card(None)
    cfg = cfg if cfg is not None else AnchorConfig()
    cfg.validate()
    bed = load_bed(bed, card) if isinstance(bed, str) else bed
    if bed.key != card.particle_set_key():
        raise ValueError("the bed was filled with another particle set than the card")
    spec = load_tool_spec(tool) if isinstance(tool, str) else tool
    recorder = _video_recorder(os.path.join(out_dir, "anchor.mp4"), bed) if video else None
    from dem.render.vtk_series import series_for

    series = series_for(os.path.join(out_dir, "vtk"), vtk_every_s)
    t_wall0 = time.perf_counter()
    hm0, xc, yc = height_map(bed.pos, bed.rad, bed.length, bed.width)
    start_x, surface_z, motion, bounds = plan_motion(bed, cfg, hm0)
    ckpt = os.path.join(out_dir, "anchor.ckpt")
    sim = _resume_or_start(ckpt, bed, card, spec, cfg, motion, bounds, threads, video, log)
    zone = sim.anchor_zone
    setup_s = time.perf_counter() - t_wall0
    n0 = sim.anchor_particles
    n_now = sim.n_particles
    total_steps = int(round(bounds[3] / sim.dt))
    every = total_steps if (video or cfg.checkpoint_every_s == 0) else \
        max(1, int(round(cfg.checkpoint_every_s / sim.dt / sim.record_every))) * sim.record_every
    step0 = sim.step
    os.makedirs(out_dir, exist_ok=True)
    t_run = time.perf_counter()
    from dem.render.vtk_series import chain
    _run_with_checkpoints(sim, total_steps, every, ckpt, chain(recorder, series), progress)
    if series is not None:
        series.finish(sim)
    run_s = time.perf_counter() - t_run
    if recorder is not None and hasattr(recorder, "close"):
        recorder.close()
    frame = force_frame(sim, start_x, bounds)
    write_csv(os.path.join(out_dir, "forces.csv"), frame)
    hm1 = _surface_after(sim, bed, zone)
    with atomic_open(os.path.join(out_dir, "surface.npz"), "wb") as fh:
        np.savez(fh, before_m=hm0, after_m=hm1, x_m=xc, y_m=yc)
    summary = summarize(frame)
    summary.update({
        "tool": spec.name, "config": asdict(cfg), "surface_z_m": surface_z,
        "phase_end_times_s": list(bounds), "particles": n0, "bed_particles": int(bed.rad.size),
        "zone": zone.counts() if zone is not None else None,
        "sleep": _sleep_summary(sim, frame),
        "particles_lost": int(n0 - sim.n_particles),
        "bonds_installed": sim.anchor_bonds_installed, "bonds_intact_end": int(sim.bonds_intact),
        "bed_contact_histories": int(getattr(sim, "bed_histories", 0)),  # absent: older checkpoints
        "dt_s": float(sim.dt), "dt_limit_s": float(sim.dt_limit), "skin_m": float(sim.skin),
        "record_every": sim.record_every,
        "sample_hz": 1.0 / (sim.record_every * sim.dt), "steps": int(sim.step),
        "steps_this_session": int(sim.step - step0), "resumed_from_step": int(step0),
        "setup_s": setup_s, "run_wall_s": run_s,
        "particle_steps_per_s": n_now * (sim.step - step0) / max(run_s, 1e-9),
        "card": card.name,
    })
    write_text(os.path.join(out_dir, "summary.json"), json.dumps(summary, indent=2) + "\n")
    if plots:
        _plots(out_dir, frame, (hm0, hm1, xc, yc), bounds)
    if os.path.exists(ckpt):
        os.unlink(ckpt)
    return summary

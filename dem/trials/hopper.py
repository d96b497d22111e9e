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

Repose angle: :func:`dem.trials.repose.geometric_repose_angle` on the particles on the floor (side-view
silhouette, flank window 20-70 % of the heap height, the vision pipeline's).

Variants (:class:`HopperConfig` fields; the defaults are the seed's set-up): ``outlet_z_m``
(the drop height), ``floor="rough"`` (a layer of glued grains of the mean particle radius on the
floor, :func:`dem.trials.hopper_geometry.add_rough_floor`, contacting with the card's particle law instead of a smooth plane
with the wall law; the repose angle is then measured above the grains' tops) and
``kept_extension_m`` (a vertical bin on top of the hopper, filled too: a larger charge).
``studies/hopper_pile/`` (issue 3) measured them: on the smooth plane the 16 cm fall spreads the
base of these few-thousand-grain piles (paper scale about 9-12 deg); on the rough floor the same
card stands near its quasi-static lifted-cylinder angle (``studies/repose_static/``).

Scales: ``paper`` is the seed's (the card's fine class, radii 1-2.5 mm with the default card,
about three thousand particles for the 3.2 cm opening); ``quick`` (CI) is the same hopper with the
fine radii multiplied by ``QUICK_RADIUS_FACTOR`` = 2 (about 8x fewer particles and a 2.8x larger
stable time step).

Modules: the geometry and walls are :mod:`dem.trials.hopper_geometry`, the cached fill
:mod:`dem.trials.hopper_fill`, the result and output files :mod:`dem.trials.hopper_output`.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from dem.io.card import load_card
from dem.trials.common import (apply_card_laws, check_choice, check_scale, install_card_bonds,
                               material_ids, translational_energy, weight_diameter)
from dem.trials.hopper_fill import cached_fill
from dem.trials.hopper_geometry import (FLOORS, OUTLET_Z_M, HopperGeometry, add_rough_floor,
                                        check_opening, check_outlet_z)
from dem.trials.hopper_output import TIMESERIES_COLUMNS, HopperResult, make_recorder, write_outputs
from dem.trials.repose import geometric_repose_angle
from dem.util.errors import require_nonnegative, require_positive, require_range

RATE_FIT_FRACTION = (0.2, 0.8)  #: the rate is fitted where the discharged mass is in this x final
REST_MASS_CHANGE = 1e-3         #: rest: hopper mass changed by at most this x total over the window


@dataclass(frozen=True)
class HopperConfig:
    """One hopper trial's set-up (SI units; defaults: the seed's). Invalid values raise
    ValueError naming the field and its allowed range.

    Set-up: ``opening_m`` outlet side in (0, 0.08) m; ``scale`` ``"paper"`` | ``"quick"``;
    ``seed`` (>= 0: fill lattice, radii, rough floor); ``outlet_z_m`` outlet height in (0, 1] m;
    ``floor`` ``"flat"`` | ``"rough"``; ``kept_extension_m`` (>= 0 m) a filled bin on the top.
    Integration: ``dt`` (s, > 0) overrides ``dt_fraction`` (of the stability limit, in (0, 1];
    both None: the engine's default); ``local_damping`` in [0, 1); ``record_every_s`` (> 0 s).
    Stop tests: ``noflow_check_s`` (>= 0 s), ``noflow_fraction``, ``flow_fraction`` (in [0, 1]),
    ``rest_ke_fraction`` (> 0, of M g d_mean), ``rest_window_s`` (> 0 s), ``max_s`` (> 0 s).
    Fill cache: ``use_cache``, ``cache`` (folder; default ``$REGOLITH_CACHE/hopper``).
    Running: ``threads`` (>= 1 or None), ``progress``; outputs: ``out`` (folder, or None for
    none), ``video`` (the side-view film; needs ``out``), ``vtk_every_s`` (a ParaView series in
    ``out/vtk`` every so many simulated s; needs ``out``), ``keep_sim`` (the final simulation
    in the result)."""

    opening_m: float = 0.032
    scale: str = "paper"
    seed: int = 0
    outlet_z_m: float = OUTLET_Z_M
    floor: str = "flat"
    kept_extension_m: float = 0.0
    dt: float | None = None
    dt_fraction: float | None = 0.5
    local_damping: float = 0.0
    record_every_s: float = 0.005
    noflow_check_s: float = 0.4
    noflow_fraction: float = 0.02
    flow_fraction: float = 0.10
    rest_ke_fraction: float = 1e-3
    rest_window_s: float = 0.1
    max_s: float = 6.0
    use_cache: bool = True
    cache: str | None = None
    threads: int | None = None
    progress: bool = False
    out: str | None = None
    video: bool = False
    vtk_every_s: float | None = None
    keep_sim: bool = False

    def __post_init__(self):
        check_opening(self.opening_m, name="opening_m")
        check_scale(self.scale)
        if not (isinstance(self.seed, (int, np.integer)) and self.seed >= 0):
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        check_outlet_z(self.outlet_z_m)
        check_choice("floor", self.floor, FLOORS)
        require_nonnegative("kept_extension_m", self.kept_extension_m, "m")
        if self.dt is not None:
            require_positive("dt", self.dt, "s")
        if self.dt_fraction is not None:
            require_range("dt_fraction", self.dt_fraction, 0.0, 1.0, True, False)
        require_range("local_damping", self.local_damping, 0.0, 1.0, False, True)
        for name in ("record_every_s", "rest_ke_fraction", "rest_window_s", "max_s"):
            require_positive(name, getattr(self, name))
        require_nonnegative("noflow_check_s", self.noflow_check_s, "s")
        for name in ("noflow_fraction", "flow_fraction"):
            require_range(name, getattr(self, name), 0.0, 1.0, False, False)
        if self.threads is not None and not (isinstance(self.threads, (int, np.integer)) and self.threads >= 1):
            raise ValueError(f"threads must be an integer >= 1 (or None for all), got {self.threads!r}")
        if self.video and self.out is None:
            raise ValueError("video needs an output folder (out)")
        if self.vtk_every_s is not None:
            require_positive("vtk_every_s", self.vtk_every_s, "s")
            if self.out is None:
                raise ValueError("vtk_every_s needs an output folder (out)")

    def fill_params(self) -> dict:
        """The fill's parameters that differ from the seed's (they key the fill cache)."""
        kw = {}
        if float(self.outlet_z_m) != OUTLET_Z_M:
            kw["outlet_z_m"] = check_outlet_z(self.outlet_z_m)
        if float(self.kept_extension_m) != 0.0:
            kw["kept_extension_m"] = float(self.kept_extension_m)
        return kw

    def thresholds(self, discharged_below_z_m: float) -> dict:
        """The stop tests and variant, as reported in ``HopperResult.thresholds``."""
        return {"noflow_check_s": self.noflow_check_s, "noflow_fraction": self.noflow_fraction,
                "flow_fraction": self.flow_fraction, "rest_ke_fraction_of_Mgd": self.rest_ke_fraction,
                "rest_window_s": self.rest_window_s, "max_s": self.max_s,
                "discharged_below_z_m": discharged_below_z_m,
                "rate_fit_fraction": list(RATE_FIT_FRACTION),
                "outlet_z_m": float(self.outlet_z_m), "floor": self.floor,
                "kept_extension_m": float(self.kept_extension_m)}


def flow_rate_fit(t, m, lo_frac: float = RATE_FIT_FRACTION[0], hi_frac: float = RATE_FIT_FRACTION[1]) -> float:
    """Slope (kg/s) of a straight line through (t, m) where m lies in [lo, hi] x its final value."""
    t = np.asarray(t, float)
    m = np.asarray(m, float)
    if m.size < 2 or m[-1] <= 0:
        return 0.0
    sel = (m >= lo_frac * m[-1]) & (m <= hi_frac * m[-1])
    if sel.sum() < 3:
        return float("nan")
    return float(np.polyfit(t[sel], m[sel], 1)[0])


class DischargeMonitor:
    """The trial's record and stop test, called after each record of the run (see the module
    docstring): stops on ``no_flow`` or ``rest``; ``reason`` is ``"max_time"`` otherwise.

    ``rows``: (t s, discharged kg, in hopper kg, lost kg, kinetic J, translational kinetic J,
    intact bonds) per record; a particle is discharged when its centre is below ``z_cut`` (m)."""

    def __init__(self, sim, cfg: HopperConfig, z_cut: float):
        self.cfg = cfg
        self.z_cut = z_cut
        self.total = float(sim.mass.sum())
        self.mg_d = weight_diameter(sim)
        self.rows = []
        self.reason = "max_time"

    def __call__(self, s) -> bool:
        below = s.pos[:, 2] < self.z_cut
        dis = float(s.mass[below].sum())
        inh = float(s.mass[~below].sum())
        self.rows.append((s.time, dis, inh, s.removed_mass, s.kinetic_energy(),
                          translational_energy(s), s.bonds_intact))
        if self._no_flow(s.time, inh):
            self.reason = "no_flow"
            return True
        if self._at_rest(s.time, inh):
            self.reason = "rest"
            return True
        return False

    def _no_flow(self, t: float, in_hopper: float) -> bool:
        """At the record of ``noflow_check_s``: less than ``noflow_fraction`` has left."""
        c = self.cfg
        return (t >= c.noflow_check_s and len(self.rows) > 0
                and self.total - in_hopper < c.noflow_fraction * self.total
                and abs(t - c.noflow_check_s) < 1.5 * c.record_every_s)

    def _at_rest(self, t: float, in_hopper: float) -> bool:
        """After ``noflow_check_s``: the hopper mass steady over ``rest_window_s`` and the
        translational kinetic energy below ``rest_ke_fraction`` x M g d_mean."""
        c = self.cfg
        nwin = int(round(c.rest_window_s / c.record_every_s))
        if len(self.rows) > nwin and t > c.noflow_check_s:
            return (abs(self.rows[-1 - nwin][2] - in_hopper) <= REST_MASS_CHANGE * self.total
                    and self.rows[-1][5] < c.rest_ke_fraction * self.mg_d)
        return False

    def timeseries(self):
        """The rows as a DataFrame (columns :data:`TIMESERIES_COLUMNS`)."""
        import pandas as pd

        return pd.DataFrame(self.rows, columns=TIMESERIES_COLUMNS)


def _set_up_trial(sim, card, cfg: HopperConfig, info: dict) -> float:
    """Give the settled fill the card's laws, the floor variant, damping, time step and record
    interval; start the trial clock. Returns the floor level (m) of the repose angle."""
    apply_card_laws(sim, card)
    floor_z = 0.0
    if cfg.floor == "rough":
        r_floor = float(np.mean(sim.rad))
        add_rough_floor(sim, material_ids(sim)[info["particle_class"]], r_floor, info["floor_half_m"],
                        np.random.default_rng([int(cfg.seed), 7]))
        floor_z = 0.75 * r_floor  # the grains' mean top
    sim.local_damping = float(cfg.local_damping)
    if cfg.dt is not None:
        sim.set_time_step(dt=float(cfg.dt))
    elif cfg.dt_fraction is not None:
        sim.set_time_step(fraction=float(cfg.dt_fraction))
    else:
        sim.set_time_step()
    sim.prepare()
    return floor_z


def _run_discharge(sim, cfg: HopperConfig, geom: HopperGeometry, floor_half: float,
                   monitor: DischargeMonitor):
    """Run until the monitor stops it (or ``max_s``), filming when ``cfg.video``; returns the
    film's camera (None without)."""
    rec = series = None
    if cfg.video:
        os.makedirs(cfg.out, exist_ok=True)
        rec = make_recorder(cfg.out, geom, floor_half)
        rec(sim)
    if cfg.vtk_every_s is not None:
        from dem.render.vtk_series import series_for
        series = series_for(os.path.join(cfg.out, "vtk"), cfg.vtk_every_s)
        series(sim)

    def callback(s):
        for watcher in (rec, series):
            if watcher is not None:
                watcher(s)
        return monitor(s)

    try:
        sim.run(duration=cfg.max_s, progress=cfg.progress, callback=callback)
    finally:
        if rec is not None:
            rec.close()
    if series is not None:
        series.finish(sim)
    return None if rec is None else rec.camera


def _pile(sim, below, flowed: bool, floor_z: float) -> dict:
    """Repose angle of the discharged particles (NaN without a flow or with 10 or fewer)."""
    if flowed and below.sum() > 10:
        return geometric_repose_angle(sim.pos[below, 0], sim.pos[below, 2], sim.rad[below],
                                      floor_z=floor_z)
    return {"left_deg": float("nan"), "right_deg": float("nan"), "mean_deg": float("nan"),
            "height_m": 0.0}


def _result(sim, card, cfg: HopperConfig, monitor: DischargeMonitor, floor_z: float, **run) -> HopperResult:
    """The trial's figures from the final state and the monitor's records; ``run``: opening_m,
    particles, dt_limit_s, bonds_installed, cache_hit, fill_wall_s and t_start (the trial's
    ``time.perf_counter()`` start, for ``wall_s``)."""
    ts = monitor.timeseries()
    total = monitor.total
    below = sim.pos[:, 2] < monitor.z_cut
    inh = float(sim.mass[~below].sum())
    frac = (total - inh) / total
    flowed = bool(frac >= cfg.flow_fraction)
    rate = flow_rate_fit(ts.t_s, ts.discharged_mass_kg + ts.lost_mass_kg) if flowed else 0.0
    ang = _pile(sim, below, flowed, floor_z)
    return HopperResult(
        flowed=flowed, opening_m=run["opening_m"], scale=cfg.scale, seed=int(cfg.seed),
        discharged_mass_kg=float(sim.mass[below].sum()), in_hopper_mass_kg=inh,
        lost_mass_kg=float(sim.removed_mass), total_mass_kg=total, discharged_fraction=frac,
        mass_flow_rate_kg_s=rate, repose_angle_deg=ang["mean_deg"],
        repose_angle_left_deg=ang["left_deg"], repose_angle_right_deg=ang["right_deg"],
        pile_height_m=ang["height_m"], particles=run["particles"], simulated_s=float(sim.time),
        wall_s=time.perf_counter() - run["t_start"], fill_wall_s=run["fill_wall_s"], cache_hit=run["cache_hit"],
        dt_s=float(sim.dt), dt_limit_s=float(run["dt_limit_s"]),
        bonds_installed=int(run["bonds_installed"]),
        bonds_broken=int(sim.bonds_broken + sim.bonds_lost_by_separation),
        lost_particles=int(sim.removed), stop_reason=monitor.reason, card_name=card.name,
        thresholds=cfg.thresholds(monitor.z_cut), timeseries=ts,
        final_sim=sim if cfg.keep_sim else None)


def run_hopper_trial(card=None, config: HopperConfig | None = None) -> HopperResult:
    """One hopper trial of ``card`` (default: the seed's) set up by ``config`` (default:
    ``HopperConfig()``, the seed's); see the module docstring. Writes ``config.out`` when set."""
    t_start = time.perf_counter()
    card = load_card(None) if card is None else card
    cfg = HopperConfig() if config is None else config
    opening_m = check_opening(cfg.opening_m)
    sim, info, hit = cached_fill(card, opening_m, cfg.scale, cfg.seed, cfg.threads, cfg.progress,
                                 cfg.use_cache, cfg.cache, **cfg.fill_params())
    geom = HopperGeometry(opening_m, outlet_z_m=float(cfg.outlet_z_m))
    floor_z = _set_up_trial(sim, card, cfg, info)
    limit = sim.dt_limit
    sim.record_every = max(1, int(round(cfg.record_every_s / sim.dt)))
    sim.reset_clock()  # the trial clock starts at 0
    bonds = install_card_bonds(sim, card)
    sim.set_walls_active(info["plate"], False)
    monitor = DischargeMonitor(sim, cfg, z_cut=geom.outlet_z_m - info["r_max_m"])
    n0 = int(sim.n_particles)
    camera = _run_discharge(sim, cfg, geom, info["floor_half_m"], monitor)
    res = _result(sim, card, cfg, monitor, floor_z, opening_m=opening_m, particles=n0,
                  dt_limit_s=limit, bonds_installed=bonds, cache_hit=hit,
                  fill_wall_s=info["fill_wall_s"] if not hit else 0.0, t_start=t_start)
    if cfg.out is not None:
        write_outputs(cfg.out, res, sim, camera)
    return res

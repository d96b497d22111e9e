"""Orifice discharge of a flat-bottomed container (the Beverloo check).

Container (SI units, z up): a square box of inner half side ``box_half_m`` (4 one-sided PLANE
walls, normals inwards) whose floor at z = 0 has a centred orifice: ``shape='square'`` of side D
(the floor is 4 rectangles around the hole) or ``shape='round'`` of diameter D (one triangle
mesh between the circle, sampled at 64 points, and the box outline). A square plate (polygon)
closes the orifice until t = 0.

Fill (:func:`settle_column`): particles on a jittered cubic lattice (spacing 2.1 r_max) poured
and settled on a closed floor with local damping 0.3 until the kinetic energy is below
1e-4 M g d_mean (at most 1.2 s). The settled column can be reused for several orifices and fill
heights (same box and radii): particles with their centre above ``fill_height_m`` are dropped,
the rest are re-created at rest in the container with the orifice closed and settled 0.05 s.
Bulk density rho_b: the mass of the particles whose centres lie in the slab from 2 d_mean above
the floor to 2 d_mean below the fill level (the highest sphere top), over the slab volume (the
floor layer and the rough surface would bias it low).

Discharge: the plate is removed at t = 0 (no local damping); particles that fall 5 cm below the
floor leave the domain and are counted by the engine (``removed_mass``). The steady mass-flow
rate is the slope of a straight-line fit of the discharged mass against time over the records
where it lies between ``fit_window`` (default 10 % and 30 %) of the container's mass, while the
level stays well above the orifice; the standard error of the slope (``np.polyfit`` covariance)
is reported. The run stops when ``stop_fraction`` (32 %) has left, at ``max_s``, or, for a
jammed orifice, when nothing has left during the last 0.2 s (after 0.4 s).

With ``vtk_every_s`` a ParaView series of the discharge (:class:`dem.render.vtk_series.VtkSeries`)
goes into ``out/vtk``, as the hopper's: a frame at t = 0 (the orifice just opened), one every so
many simulated seconds (at the 5 ms records) and the final state. The settling of the column is
not filmed; a new run replaces the series in that folder.
"""
from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from dem.engine import geometry as geo
from dem.engine.materials import Material
from dem.engine.simulation import Simulation
from dem.render.vtk_series import chain, series_for
from dem.trials.common import (check_choice, jittered_lattice, linear_laws, mean_cube,
                               particles_by_id, settled_test)
from dem.util.errors import require_nonnegative, require_positive, require_range
from dem.util.files import write_csv, write_text

SHAPES = ("square", "round")
JAM_WINDOW_S = 0.2   #: jammed: nothing left during this long (s) ...
JAM_AFTER_S = 0.4    #: ... once the discharge has run this long (s)
RECORD_S = 0.005     #: record interval of the discharge (s)


def floor_with_square_hole(half: float, a: float) -> list[np.ndarray]:
    """4 rectangles (polygons) tiling [-half, half]^2 minus the centred square of half side a."""
    return [np.array([[-half, -half, 0], [half, -half, 0], [half, -a, 0], [-half, -a, 0]]),
            np.array([[-half, a, 0], [half, a, 0], [half, half, 0], [-half, half, 0]]),
            np.array([[-half, -a, 0], [-a, -a, 0], [-a, a, 0], [-half, a, 0]]),
            np.array([[a, -a, 0], [half, -a, 0], [half, a, 0], [a, a, 0]])]


def floor_with_round_hole(half: float, radius: float, segments: int = 64) -> np.ndarray:
    """Triangles (n,3,3) tiling [-half, half]^2 minus a circle (sampled at ``segments`` points,
    a multiple of 8 so the square's corners are sample rays)."""
    if segments % 8:
        raise ValueError("segments must be a multiple of 8")
    th = 2 * math.pi * np.arange(segments) / segments
    c = np.column_stack([radius * np.cos(th), radius * np.sin(th)])
    d = np.column_stack([np.cos(th), np.sin(th)])
    s = half / np.max(np.abs(d), axis=1)
    q = d * s[:, None]
    tris = []
    for i in range(segments):
        j = (i + 1) % segments
        a0, a1, b0, b1 = c[i], c[j], q[i], q[j]
        tris.append([[*a0, 0], [*b0, 0], [*b1, 0]])
        tris.append([[*a0, 0], [*b1, 0], [*a1, 0]])
    return np.array(tris, dtype=float)


@dataclass(frozen=True)
class Grains:
    """The container's particles and laws (SI units): radii uniform in [``r_min_m``,
    ``r_max_m``] (m, 0 < r_min <= r_max), ``density`` (kg/m3, > 0), linear springs kn = ks =
    ``kn`` (N/m, > 0), ``friction`` between particles and ``wall_friction`` on walls (>= 0),
    ``restitution`` in (0, 1], ``rolling_friction`` (>= 0)."""

    r_min_m: float = 0.0045
    r_max_m: float = 0.0055
    density: float = 1000.0
    friction: float = 0.5
    wall_friction: float = 0.3
    restitution: float = 0.3
    kn: float = 1e4
    rolling_friction: float = 0.0

    def __post_init__(self):
        if not (0 < self.r_min_m <= self.r_max_m):
            raise ValueError(f"radii must satisfy 0 < r_min <= r_max, got {self.r_min_m}, {self.r_max_m}")
        require_positive("density", self.density, "kg/m3")
        self.laws()  # ValueError naming a bad friction, restitution or kn

    def laws(self):
        """(particle law, wall law)."""
        return linear_laws(self.kn, self.restitution, self.friction, self.wall_friction,
                           self.rolling_friction)


@dataclass(frozen=True)
class OrificeConfig:
    """One orifice discharge (SI units). ``diameter_m`` orifice diameter or side (> 0 m, less
    than the box side); ``shape`` ``"square"`` | ``"round"``; ``fill_height_m`` (> 4 r_max m;
    None: 2.5 D); ``box_half_m`` container half side (m; None: max(1.3 D, 5 r_max));
    ``grains``; ``seed``; ``threads``; ``dt_fraction`` of the stability limit in (0, 1];
    ``max_s`` discharge time cap (> 0 s); ``fit_window`` (lo, hi) fractions of the container's
    mass between which the rate is fitted (0 <= lo < hi <= 1); ``stop_fraction`` in (0, 1]
    (stop once that fraction has left); ``out`` (folder for discharge.csv and result.json, or
    None); ``progress``; ``vtk_every_s`` (a ParaView series of the discharge in ``out/vtk``
    every so many simulated s; needs ``out``). Invalid values raise ValueError naming the field
    and its range."""

    diameter_m: float
    shape: str = "square"
    fill_height_m: float | None = None
    box_half_m: float | None = None
    grains: Grains = field(default_factory=Grains)
    seed: int = 0
    threads: int | None = None
    dt_fraction: float = 0.5
    max_s: float = 4.0
    fit_window: tuple = (0.10, 0.30)
    stop_fraction: float = 0.32
    out: str | None = None
    progress: bool = False
    vtk_every_s: float | None = None

    def __post_init__(self):
        D = float(self.diameter_m)
        if not math.isfinite(D) or D <= 0:
            raise ValueError(f"diameter must be a finite number > 0 m, got {self.diameter_m!r}")
        if D >= 2 * self.box_half:
            raise ValueError(f"diameter must be in (0, {2 * self.box_half:g}) m (the box side), got {self.diameter_m!r}")
        check_choice("shape", self.shape, SHAPES)
        H = self.fill_height
        if not math.isfinite(H) or H <= 4 * self.grains.r_max_m:
            raise ValueError(f"fill-height (fill_height_m) must be > {4 * self.grains.r_max_m:g} m "
                             f"(4 largest radii), got {self.fill_height_m!r}")
        require_range("dt_fraction", self.dt_fraction, 0.0, 1.0, True, False)
        require_positive("max_s", self.max_s, "s")
        lo, hi = self.fit_window
        if not (0.0 <= lo < hi <= 1.0):
            raise ValueError(f"fit_window must be (lo, hi) with 0 <= lo < hi <= 1, got {self.fit_window!r}")
        require_range("stop_fraction", self.stop_fraction, 0.0, 1.0, True, False)
        require_nonnegative("seed", self.seed)
        if self.vtk_every_s is not None:
            require_positive("vtk_every_s", self.vtk_every_s, "s")
            if self.out is None:
                raise ValueError("vtk_every_s needs an output folder (out)")

    @property
    def box_half(self) -> float:
        """The container's inner half side (m)."""
        if self.box_half_m is None:
            return max(1.3 * float(self.diameter_m), 5 * self.grains.r_max_m)
        return self.box_half_m

    @property
    def fill_height(self) -> float:
        """The fill level (m) the settled column is cut at."""
        return float(2.5 * float(self.diameter_m) if self.fill_height_m is None else self.fill_height_m)


def _container(box_half: float, z_top: float, grains: Grains, seed: int, threads):
    """Empty container simulation (local damping 0.3) with the grain and wall materials and
    laws; returns (sim, grain material, wall material)."""
    law, wall_law = grains.laws()
    sim = Simulation((-box_half, -box_half, -0.05), (box_half, box_half, z_top),
                     local_damping=0.3, record_every=500, seed=seed, threads=threads)
    g = sim.add_material(Material("grain", density=grains.density))
    w = sim.add_material(Material("wall", rigid=True))
    sim.set_contact(g, g, law)
    sim.set_contact(g, w, wall_law)
    return sim, g, w


def _build(cfg: OrificeConfig, height: float):
    """The container with the orifice floor and the closing plate; returns (sim, grain
    material, plate primitive indices)."""
    box_half, D, r_max = cfg.box_half, float(cfg.diameter_m), cfg.grains.r_max_m
    sim, g, w = _container(box_half, height, cfg.grains, cfg.seed, cfg.threads)
    for n in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)):
        sim.walls.add(geo.PLANE, geo.plane_row(-box_half * np.array(n, float), n), w)
    if cfg.shape == "square":
        for p in floor_with_square_hole(box_half, 0.5 * D):
            sim.walls.add_polygon(p, w)
    else:
        sim.walls.add_mesh(floor_with_round_hole(box_half, 0.5 * D), w)
    p = 0.5 * D + r_max
    plate = sim.walls.add_polygon(np.array([[-p, -p, 0], [p, -p, 0], [p, p, 0], [-p, p, 0]]), w)
    return sim, g, plate


def bulk_density(mass_kg: float, box_half: float, level_m: float) -> float:
    """Mass over the volume of the box up to ``level_m`` (kg/m3)."""
    return mass_kg / ((2 * box_half) ** 2 * level_m)


def settle_column(box_half_m: float, height_m: float, grains: Grains | None = None, seed: int = 0,
                  threads: int | None = None, dt_fraction: float = 0.5, progress: bool = False):
    """Pour and settle a column of at least ``height_m`` (m) in the box of half side
    ``box_half_m`` (m) on a closed floor (a plane). Returns (positions, radii) of the settled
    particles (m, sorted by id)."""
    grains = Grains() if grains is None else grains
    r_min_m, r_max_m = grains.r_min_m, grains.r_max_m
    rng = np.random.default_rng(seed)
    s = 2.1 * r_max_m
    xs = np.arange(-box_half_m + 1.05 * r_max_m, box_half_m - 1.05 * r_max_m + 1e-12, s)
    xs += 0.5 * ((-box_half_m + 1.05 * r_max_m - xs[0]) + (box_half_m - 1.05 * r_max_m - xs[-1]))
    lattice_phi = 4 / 3 * math.pi * mean_cube(r_min_m, r_max_m) / s ** 3
    col = 1.2 * height_m * 0.62 / lattice_phi
    zs = np.arange(1.05 * r_max_m, col, s)
    sites = jittered_lattice(xs, zs, s, rng)
    radii = rng.uniform(r_min_m, r_max_m, sites.shape[0])
    sim, g, w = _container(box_half_m, col + 0.02, grains, seed, threads)
    for n in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1)):
        off = 0.0 if n[2] else box_half_m
        sim.walls.add(geo.PLANE, geo.plane_row(-off * np.array(n, float), n), w)
    sim.add_particles(sites, radii, g)
    sim.set_time_step(fraction=dt_fraction)
    sim.prepare()
    sim.run(duration=1.2, progress=progress, callback=settled_test(sim, 1e-4, 0.15))
    return particles_by_id(sim)


def _filled_container(cfg: OrificeConfig, column):
    """The container with the particles of ``column`` below the fill height, settled 0.05 s
    with the orifice closed; returns (sim, plate indices, radii of the kept particles m)."""
    H = cfg.fill_height
    cpos, crad = column
    if float(np.max(cpos[:, 2] + crad)) < H:
        raise ValueError("the settled column is lower than fill-height")
    keep = cpos[:, 2] <= H
    if keep.sum() < 10:
        raise ValueError("fill-height too small: fewer than 10 particles")
    sim, g, plate = _build(cfg, H + 0.02)
    sim.add_particles(cpos[keep], crad[keep], g, check_overlap=False)
    sim.set_time_step(fraction=cfg.dt_fraction)
    sim.prepare()
    sim.run(duration=0.05)
    return sim, plate, crad[keep]


def _fill_level_and_density(sim, box_half: float) -> tuple[float, float]:
    """(fill level m: the highest sphere top, bulk density kg/m3 of the slab from 2 d_mean
    above the floor to 2 d_mean below the level; of the whole fill when that slab is thin)."""
    level = float(np.max(sim.pos[:, 2] + sim.rad))
    d_mean = 2.0 * float(sim.rad.mean())
    zc = sim.pos[:, 2]
    slab = (zc >= 2 * d_mean) & (zc <= level - 2 * d_mean)
    if level - 4 * d_mean > 2 * d_mean:
        return level, bulk_density(float(sim.mass[slab].sum()), box_half, level - 4 * d_mean)
    return level, bulk_density(float(sim.mass.sum()), box_half, level)


def _discharge(sim, plate, cfg: OrificeConfig, total: float):
    """Open the orifice and run; returns (records (t s, discharged kg, kinetic J), stop reason)."""
    sim.local_damping = 0.0
    sim.reset_clock()
    sim.record_every = max(1, int(round(RECORD_S / sim.dt)))
    sim.set_walls_active(plate, False)
    series = series_for(os.path.join(cfg.out, "vtk"), cfg.vtk_every_s) if cfg.out else None
    if series is not None:
        series.keep_frames(-np.inf)   # a new series
        series(sim)
    rows = []
    state = {"reason": "max_time"}
    k = int(round(JAM_WINDOW_S / RECORD_S))

    def watch(s_):
        rows.append((s_.time, s_.removed_mass, s_.kinetic_energy()))
        if s_.removed_mass >= cfg.stop_fraction * total:
            state["reason"] = "emptied"
            return True
        if s_.time > JAM_AFTER_S and len(rows) > k and rows[-1][1] - rows[-1 - k][1] <= 0.0:
            state["reason"] = "jammed"
            return True
        return False

    sim.run(duration=cfg.max_s, progress=cfg.progress, callback=chain(series, watch))
    if series is not None:
        series.finish(sim)
    return rows, state["reason"]


def _rate_fit(t, m, total: float, fit_window) -> tuple[float, float, int]:
    """(slope kg/s, its standard error, points) of the discharged mass against time where it
    lies in ``fit_window`` x ``total``; (0, NaN, points) with fewer than 4 points."""
    sel = (m >= fit_window[0] * total) & (m <= fit_window[1] * total)
    if sel.sum() >= 4:
        (rate, c0), cov = np.polyfit(t[sel], m[sel], 1, cov=True)
        return rate, float(math.sqrt(cov[0, 0])), int(sel.sum())
    return 0.0, float("nan"), int(sel.sum())


def run_orifice(config: OrificeConfig, column=None) -> dict:
    """Fill the container, open the orifice, return the discharge figures (dict, SI).

    ``column``: (positions, radii) from :func:`settle_column` for this box and grains (reused
    across orifices and fill heights; it must be at least ``fill_height_m`` high)."""
    t0 = time.perf_counter()
    cfg = config
    gr = cfg.grains
    if column is None:
        column = settle_column(cfg.box_half, cfg.fill_height, gr, cfg.seed, cfg.threads,
                               cfg.dt_fraction, cfg.progress)
    sim, plate, radii = _filled_container(cfg, column)
    fill_wall = time.perf_counter() - t0
    level, rho_b = _fill_level_and_density(sim, cfg.box_half)
    total = float(sim.mass.sum())
    rows, reason = _discharge(sim, plate, cfg, total)
    t = np.array([r[0] for r in rows])
    m = np.array([r[1] for r in rows])
    rate, rate_err, points = _rate_fit(t, m, total, cfg.fit_window)
    res = {"diameter_m": float(cfg.diameter_m), "shape": cfg.shape, "fill_height_m": cfg.fill_height,
           "fill_level_m": level, "box_half_m": cfg.box_half, "particles": int(radii.size),
           "total_mass_kg": total, "bulk_density_kg_m3": rho_b,
           "mean_diameter_m": float(2 * radii.mean()),
           "d_max_m": 2 * gr.r_max_m, "mass_flow_rate_kg_s": float(rate),
           "mass_flow_rate_fit_se_kg_s": rate_err, "fit_window_fraction": list(cfg.fit_window),
           "fit_points": points, "discharged_mass_kg": float(sim.removed_mass),
           "stop_reason": reason, "flowed": bool(rate > 0 and reason != "jammed"),
           "simulated_s": float(sim.time), "dt_s": float(sim.dt),
           "dt_limit_s": float(sim.dt_limit), "fill_wall_s": fill_wall,
           "wall_s": time.perf_counter() - t0, "friction": gr.friction,
           "wall_friction": gr.wall_friction, "restitution": gr.restitution, "kn_N_per_m": gr.kn,
           "rolling_friction": gr.rolling_friction, "density_kg_m3": gr.density, "seed": cfg.seed}
    if cfg.out is not None:
        _write_outputs(cfg.out, res, t, m, [r[2] for r in rows])
    return res


def _write_outputs(out: str, res: dict, t, m, kinetic) -> None:
    """``out/discharge.csv`` (t s, discharged kg, kinetic J) and ``out/result.json``."""
    import pandas as pd

    os.makedirs(out, exist_ok=True)
    write_csv(os.path.join(out, "discharge.csv"),
              pd.DataFrame({"t_s": t, "discharged_mass_kg": m, "kinetic_J": kinetic}))
    write_text(os.path.join(out, "result.json"), json.dumps(res, indent=2) + "\n")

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
"""
from __future__ import annotations

import json
import math
import os
import time

import numpy as np

from dem.engine import geometry as geo
from dem.util.files import write_csv, write_text
from dem.engine.materials import ContactLaw, Material
from dem.engine.simulation import Simulation

SHAPES = ("square", "round")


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


def _laws(friction, restitution, kn, rolling_friction, wall_friction):
    law = ContactLaw("linear", kn=kn, ks=kn, restitution=restitution, friction=friction,
                     rolling_friction=rolling_friction)
    wall = ContactLaw("linear", kn=kn, ks=kn, restitution=restitution, friction=wall_friction,
                      rolling_friction=rolling_friction)
    return law, wall


def _build(box_half, D, shape, r_max, height, seed, threads, law, wall_law, density):
    sim = Simulation((-box_half, -box_half, -0.05), (box_half, box_half, height),
                     local_damping=0.3, record_every=500, seed=seed, threads=threads)
    g = sim.add_material(Material("grain", density=density))
    w = sim.add_material(Material("wall", rigid=True))
    sim.set_contact(g, g, law)
    sim.set_contact(g, w, wall_law)
    for n in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)):
        sim.walls.add(geo.PLANE, geo.plane_row(-box_half * np.array(n, float), n), w)
    if shape == "square":
        for p in floor_with_square_hole(box_half, 0.5 * D):
            sim.walls.add_polygon(p, w)
    else:
        sim.walls.add_mesh(floor_with_round_hole(box_half, 0.5 * D), w)
    p = 0.5 * D + r_max
    plate = sim.walls.add_polygon(np.array([[-p, -p, 0], [p, -p, 0], [p, p, 0], [-p, p, 0]]), w)
    return sim, g, plate


def bulk_density(mass_kg: float, box_half: float, level_m: float) -> float:
    return mass_kg / ((2 * box_half) ** 2 * level_m)


def settle_column(box_half_m: float, height_m: float, r_min_m: float, r_max_m: float,
                  density: float = 1000.0, friction: float = 0.5, wall_friction: float = 0.3,
                  restitution: float = 0.3, kn: float = 1e4, rolling_friction: float = 0.0,
                  seed: int = 0, threads: int | None = None, dt_fraction: float = 0.5,
                  progress: bool = False):
    """Pour and settle a column of at least ``height_m`` in the box on a closed floor (a plane).
    Returns (positions, radii) of the settled particles (sorted by id)."""
    rng = np.random.default_rng(seed)
    law, wall_law = _laws(friction, restitution, kn, rolling_friction, wall_friction)
    s = 2.1 * r_max_m
    xs = np.arange(-box_half_m + 1.05 * r_max_m, box_half_m - 1.05 * r_max_m + 1e-12, s)
    xs += 0.5 * ((-box_half_m + 1.05 * r_max_m - xs[0]) + (box_half_m - 1.05 * r_max_m - xs[-1]))
    rm3 = (r_max_m ** 4 - r_min_m ** 4) / (4 * (r_max_m - r_min_m)) if r_max_m > r_min_m else r_max_m ** 3
    lattice_phi = 4 / 3 * math.pi * rm3 / s ** 3
    col = 1.2 * height_m * 0.62 / lattice_phi
    zs = np.arange(1.05 * r_max_m, col, s)
    gz, gy, gx = np.meshgrid(zs, xs, xs, indexing="ij")
    sites = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
    sites += rng.uniform(-0.02 * s, 0.02 * s, sites.shape)
    radii = rng.uniform(r_min_m, r_max_m, sites.shape[0])
    sim = Simulation((-box_half_m, -box_half_m, -0.05), (box_half_m, box_half_m, col + 0.02),
                     local_damping=0.3, record_every=500, seed=seed, threads=threads)
    g = sim.add_material(Material("grain", density=density))
    w = sim.add_material(Material("wall", rigid=True))
    sim.set_contact(g, g, law)
    sim.set_contact(g, w, wall_law)
    for n in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1)):
        off = 0.0 if n[2] else box_half_m
        sim.walls.add(geo.PLANE, geo.plane_row(-off * np.array(n, float), n), w)
    sim.add_particles(sites, radii, g)
    sim.set_time_step(fraction=dt_fraction)
    sim.prepare()
    mgd = float(sim.mass.sum()) * 9.81 * 2 * float(sim.rad.mean())
    sim.run(duration=1.2, progress=progress,
            callback=lambda s_: s_.time > 0.15 and s_.kinetic_energy() < 1e-4 * mgd)
    order = np.argsort(sim.ids, kind="stable")
    return sim.pos[order].copy(), sim.rad[order].copy()


def run_orifice(diameter_m: float, shape: str = "square", fill_height_m: float | None = None,
                box_half_m: float | None = None, r_min_m: float = 0.0045, r_max_m: float = 0.0055,
                density: float = 1000.0, friction: float = 0.5, wall_friction: float = 0.3,
                restitution: float = 0.3, kn: float = 1e4, rolling_friction: float = 0.0,
                seed: int = 0, threads: int | None = None, dt_fraction: float = 0.5,
                max_s: float = 4.0, fit_window=(0.10, 0.30), stop_fraction: float = 0.32,
                column=None, out: str | None = None, progress: bool = False) -> dict:
    """Fill the container, open the orifice, return the discharge figures (dict, SI).

    ``column``: (positions, radii) from :func:`settle_column` for this box and radii (reused
    across orifices and fill heights; it must be at least ``fill_height_m`` high)."""
    t0 = time.perf_counter()
    D = float(diameter_m)
    if not math.isfinite(D) or D <= 0:
        raise ValueError(f"diameter must be a finite number > 0 m, got {diameter_m!r}")
    if box_half_m is None:
        box_half_m = max(1.3 * D, 5 * r_max_m)
    if fill_height_m is None:
        fill_height_m = 2.5 * D
    if D >= 2 * box_half_m:
        raise ValueError(f"diameter must be in (0, {2 * box_half_m:g}) m (the box side), got {diameter_m!r}")
    if shape not in SHAPES:
        raise ValueError(f"shape must be one of {list(SHAPES)}, got {shape!r}")
    H = float(fill_height_m)
    if not math.isfinite(H) or H <= 4 * r_max_m:
        raise ValueError(f"fill-height must be > {4 * r_max_m:g} m (4 largest radii), got {fill_height_m!r}")
    if not (0 < r_min_m <= r_max_m):
        raise ValueError(f"radii must satisfy 0 < r_min <= r_max, got {r_min_m}, {r_max_m}")
    law, wall_law = _laws(friction, restitution, kn, rolling_friction, wall_friction)
    if column is None:
        column = settle_column(box_half_m, H, r_min_m, r_max_m, density, friction, wall_friction,
                               restitution, kn, rolling_friction, seed, threads, dt_fraction,
                               progress)
    cpos, crad = column
    if float(np.max(cpos[:, 2] + crad)) < H:
        raise ValueError("the settled column is lower than fill-height")
    keep = cpos[:, 2] <= H
    pos, rad = cpos[keep], crad[keep]
    if keep.sum() < 10:
        raise ValueError("fill-height too small: fewer than 10 particles")
    sim, g, plate = _build(box_half_m, D, shape, r_max_m, H + 0.02, seed, threads, law, wall_law, density)
    sim.add_particles(pos, rad, g, check_overlap=False)
    sim.set_time_step(fraction=dt_fraction)
    sim.prepare()
    sim.run(duration=0.05)
    fill_wall = time.perf_counter() - t0
    level = float(np.max(sim.pos[:, 2] + sim.rad))
    total = float(sim.mass.sum())
    d_mean = 2.0 * float(sim.rad.mean())
    zc = sim.pos[:, 2]
    slab = (zc >= 2 * d_mean) & (zc <= level - 2 * d_mean)
    if level - 4 * d_mean > 2 * d_mean:
        rho_b = bulk_density(float(sim.mass[slab].sum()), box_half_m, level - 4 * d_mean)
    else:
        rho_b = bulk_density(total, box_half_m, level)
    # discharge
    sim.local_damping = 0.0
    sim.reset_clock()
    sim.record_every = max(1, int(round(0.005 / sim.dt)))
    sim.set_walls_active(plate, False)
    rows = []
    state = {"reason": "max_time"}

    def watch(s_):
        rows.append((s_.time, s_.removed_mass, s_.kinetic_energy()))
        if s_.removed_mass >= stop_fraction * total:
            state["reason"] = "emptied"
            return True
        k = int(round(0.2 / 0.005))
        if s_.time > 0.4 and len(rows) > k and rows[-1][1] - rows[-1 - k][1] <= 0.0:
            state["reason"] = "jammed"
            return True
        return False

    sim.run(duration=max_s, progress=progress, callback=watch)
    t = np.array([r[0] for r in rows])
    m = np.array([r[1] for r in rows])
    sel = (m >= fit_window[0] * total) & (m <= fit_window[1] * total)
    if sel.sum() >= 4:
        (rate, c0), cov = np.polyfit(t[sel], m[sel], 1, cov=True)
        rate_err = float(math.sqrt(cov[0, 0]))
    else:
        rate, rate_err = 0.0, float("nan")
    res = {"diameter_m": D, "shape": shape, "fill_height_m": H, "fill_level_m": level,
           "box_half_m": box_half_m, "particles": int(keep.sum()), "total_mass_kg": total,
           "bulk_density_kg_m3": rho_b, "mean_diameter_m": float(2 * rad.mean()),
           "d_max_m": 2 * r_max_m, "mass_flow_rate_kg_s": float(rate),
           "mass_flow_rate_fit_se_kg_s": rate_err, "fit_window_fraction": list(fit_window),
           "fit_points": int(sel.sum()), "discharged_mass_kg": float(sim.removed_mass),
           "stop_reason": state["reason"], "flowed": bool(rate > 0 and state["reason"] != "jammed"),
           "simulated_s": float(sim.time), "dt_s": float(sim.dt),
           "dt_limit_s": float(sim.dt_limit), "fill_wall_s": fill_wall,
           "wall_s": time.perf_counter() - t0, "friction": friction, "wall_friction": wall_friction,
           "restitution": restitution, "kn_N_per_m": kn, "rolling_friction": rolling_friction,
           "density_kg_m3": density, "seed": seed}
    if out is not None:
        import pandas as pd
        os.makedirs(out, exist_ok=True)
        write_csv(os.path.join(out, "discharge.csv"),
                  pd.DataFrame({"t_s": t, "discharged_mass_kg": m,
                                "kinetic_J": [r[2] for r in rows]}))
        write_text(os.path.join(out, "result.json"), json.dumps(res, indent=2) + "\n")
    return res

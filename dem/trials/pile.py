"""A poured pile: the engine's demonstration run (``dem pile``).

Spheres with the seed study's fine-particle properties (radii 1-2.5 mm uniform, 1000 kg/m3,
linear contact kn = ks = 1e4 N/m, friction 0.5) plus restitution 0.3 and rolling resistance 0.1
(the seed gives neither; chosen here) are released from a column above a flat floor and settle
into a pile. Outputs in ``out``: ``result.json`` (counts, times, pile height and base radius, SI),
``timeseries.csv`` (energies every record), ``final.vtk`` (ParaView) and ``final.npz``.
"""
from __future__ import annotations

import json
import os
import time

import numpy as np

from dem.engine import geometry as geo
from dem.util.files import write_csv, write_text
from dem.io.snapshots import write_snapshot_npz, write_vtk
from dem.engine.materials import ContactLaw, Material
from dem.engine.packing import lattice_positions
from dem.engine.psd import UniformRadius
from dem.engine.simulation import Simulation


def build_pile(n: int, seed: int = 0) -> Simulation:
    r = UniformRadius(0.001, 0.0025)
    column = 0.012 + 0.0004 * np.sqrt(n)  # half width of the release column (m)
    height = 0.02 + n * (2 * 2.6e-3) ** 3 / (2 * column) ** 2 * 1.05
    sim = Simulation((-0.2, -0.2, -0.01), (0.2, 0.2, height + 0.05), record_every=500, seed=seed)
    grain = sim.add_material(Material("fine", density=1000.0))
    floor = sim.add_material(Material("floor", rigid=True))
    law = ContactLaw("linear", kn=1e4, ks=1e4, restitution=0.3, friction=0.5, rolling_friction=0.1)
    sim.set_contact(grain, grain, law)
    sim.set_contact(grain, floor, law)
    sim.walls.add(geo.PLANE, geo.plane_row((0, 0, 0), (0, 0, 1)), floor)
    radii = r.sample(n, sim.rng)
    x = lattice_positions(n, (-column, -column, 0.02), (column, column, height + 0.02), r.largest,
                          sim.rng)
    sim.add_particles(x, radii, grain)
    return sim


def run_pile(n: int, duration: float, out: str, seed: int = 0, progress: bool = True) -> dict:
    if n < 1:
        raise ValueError(f"particles must be >= 1, got {n}")
    if not duration > 0:
        raise ValueError(f"duration must be > 0 s, got {duration}")
    t0 = time.perf_counter()
    sim = build_pile(n, seed)
    sim.run(duration=duration, progress=progress)
    wall_s = time.perf_counter() - t0
    os.makedirs(out, exist_ok=True)
    radial = np.hypot(sim.pos[:, 0], sim.pos[:, 1])
    result = {
        "particles": int(sim.n_particles), "removed": int(sim.removed),
        "simulated_s": sim.time, "steps": sim.step, "dt_s": sim.dt, "wall_s": wall_s,
        "kinetic_energy_J": sim.kinetic_energy(),
        "pile_height_m": float((sim.pos[:, 2] + sim.rad).max()),
        "pile_base_radius_m": float(np.percentile(radial, 98)),
    }
    write_vtk(os.path.join(out, "final.vtk"), sim)
    write_snapshot_npz(os.path.join(out, "final.npz"), sim)
    write_csv(os.path.join(out, "timeseries.csv"), sim.timeseries())
    write_text(os.path.join(out, "result.json"), json.dumps(result, indent=2) + "\n")
    return result

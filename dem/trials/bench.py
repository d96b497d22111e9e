"""Throughput benchmark: the settled bed of ``../shared/reference/liggghts/in.bed``.

Same system as the LIGGGHTS input: N spheres of radius 1 mm, 2500 kg/m3, in a 10 x 10 cm box
(0.12 m tall), Hertz-Mindlin (E 5 MPa, nu 0.3, e 0.3, mu 0.5) with tangential history, rolling
resistance mu_r = 0.1 between particles (by default the constant-torque model, as the input's
``rolling_friction cdt``; ``rolling_model="spring"`` times our default elastic-plastic spring
instead) and none on the walls (the input's ``wall/gran`` has none), dt 5e-6 s, gravity -z. Particles start at rest at random sites,
are settled for ``settle_steps`` steps, then ``steps`` steps are timed. Numba compilation happens
in a short warm-up run before anything is timed and is reported separately.
"""
from __future__ import annotations

import resource
import time

import numba
import numpy as np

from dem.trials.bed import add_bin_walls
from dem.engine.materials import ContactLaw, Material
from dem.engine.packing import lattice_positions
from dem.engine.neighbors import PairSearch
from dem.engine.recycle import Recycled
from dem.engine.simulation import Simulation

BOX_HALF = 0.05   # m
BOX_HEIGHT = 0.12  # m
RADIUS = 0.001    # m
SKIN = 0.0005     # m, Verlet skin: the LIGGGHTS input's `neighbor 0.0005 bin` (like for like)


def build_bed(n: int, seed: int = 1, threads: int | None = None, skin: float | None = None,
              rolling_model: str = "constant") -> Simulation:
    sim = Simulation((-BOX_HALF, -BOX_HALF, 0.0), (BOX_HALF, BOX_HALF, BOX_HEIGHT), dt=5e-6,
                     record_every=1000, seed=seed, threads=threads,
                     skin=skin if skin is not None else SKIN)
    grain = sim.add_material(Material("grain", density=2500.0, youngs=5e6, poisson=0.3))
    wall = sim.add_material(Material("wall", rigid=True))
    sim.set_contact(grain, grain, ContactLaw("hertz", restitution=0.3, friction=0.5,
                                             rolling_friction=0.1, rolling_model=rolling_model))
    sim.set_contact(grain, wall, ContactLaw("hertz", restitution=0.3, friction=0.5))
    add_bin_walls(sim, 2.0 * BOX_HALF, 2.0 * BOX_HALF, wall)  # floor + four side planes
    x = lattice_positions(n, (-BOX_HALF, -BOX_HALF, 0.0), (BOX_HALF, BOX_HALF, BOX_HEIGHT),
                          RADIUS, sim.rng, gap=0.02, bottom_first=False)
    sim.add_particles(x, np.full(n, RADIUS), grain)
    return sim


def engine_bytes(sim: Simulation) -> int:
    """Bytes held by the engine's numpy arrays (particles, pair and wall-contact lists), whole
    buffers counted once: an array that is a view of a larger (reused) buffer counts as that
    buffer, and the spare buffers of :mod:`dem.engine.recycle` count too."""
    buffers = {}
    for obj in (sim.__dict__, sim.walls.__dict__):
        for v in obj.values():
            if isinstance(v, (PairSearch, Recycled)):
                bases = v.buffers()
            elif isinstance(v, np.ndarray):
                bases = [v]
            else:
                continue
            for b in bases:
                while isinstance(b.base, np.ndarray):
                    b = b.base
                buffers[id(b)] = b.nbytes
    return sum(buffers.values())


def run_bed_benchmark(n: int, steps: int, settle_steps: int = 30000, seed: int = 1,
                      threads: int | None = None, progress: bool = False,
                      rolling_model: str = "constant") -> dict:
    if n < 1 or steps < 1 or settle_steps < 0:
        raise ValueError("particles and steps must be >= 1, settle_steps >= 0")
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    t0 = time.perf_counter()
    sim = build_bed(n, seed, threads, rolling_model=rolling_model)
    sim.run(steps=10)  # compiles (or loads the cache) before anything is timed
    compile_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    sim.run(steps=settle_steps, progress=progress)
    settle_s = time.perf_counter() - t1
    rebuilds0 = sim.rebuilds
    t2 = time.perf_counter()
    sim.run(steps=steps, progress=progress)
    seconds = time.perf_counter() - t2
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    contacts = int(np.sum(np.linalg.norm(sim.pos[sim.pair_i] - sim.pos[sim.pair_j], axis=1)
                          < sim.rad[sim.pair_i] + sim.rad[sim.pair_j]))
    return {
        "particles": sim.n_particles,
        "steps": steps,
        "settle_steps": settle_steps,
        "seconds": seconds,
        "particle_steps_per_second": sim.n_particles * steps / seconds,
        "threads": sim._thread_count(),
        "rolling_model": rolling_model,
        "numba_threading_layer": numba.threading_layer(),
        "compile_and_setup_s": compile_s,
        "settle_s": settle_s,
        "dt_s": sim.dt,
        "skin_m": sim.skin,
        "rebuilds_in_timed_window": sim.rebuilds - rebuilds0,
        "pairs_in_list": int(sim.pair_i.size),
        "contacts": contacts,
        "engine_bytes_per_particle": engine_bytes(sim) / sim.n_particles,
        "max_rss_growth_bytes_per_particle": (rss1 - rss0) / sim.n_particles,
        "kinetic_energy_J": sim.kinetic_energy(),
    }

"""Throughput of an anchor run against the Verlet skin, from a saved anchor checkpoint.

    python benchmarks/anchor_skin.py --ckpt DIR/anchor.ckpt [--factors 0.4,0.2,0.1] [--steps 3000]
        [--rounds 2] [--threads 2] [--wake] [--json OUT.json]

Each variant loads the checkpoint afresh (the same state: e.g. mid-drag), sets the skin to
factor x the largest radius (the engine's default factor is 0.4), rebuilds, runs 100 steps
untimed, then times ``--steps`` steps. Reports per variant the listed pairs per particle, the
rebuilds in the timed window and the particle-steps per second; rounds alternate the order of
the variants. Why: with the seed's two size classes (radii 1-5 mm) a skin of 0.4 x 5 mm lists
~3x more pairs than touch (6.4 listed pairs per particle on the paper anchor run). ``--wake``: a
checkpoint of a run with a sleeping far field is first woken (the whole bed); without it, it runs
as it is (sleeping).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from dem.util.files import atomic_open # noqa: E402
from dem.io.checkpoint import load_checkpoint # noqa: E402


def _one(ckpt: str, factor: float, steps: int, threads: int, wake: bool = False) -> dict:
    sim = load_checkpoint(ckpt)
    sim.threads = threads
    if wake and getattr(sim, "sleep_policy", None) is not None:
        sim.enable_sleeping(None)
    sim.set_skin(factor * float(sim.rad.max()))
    sim.prepare()
    sim.run(steps=100)
    r0 = sim.rebuilds
    t = time.perf_counter()
    sim.run(steps=steps)
    wall = time.perf_counter() - t
    return {"skin_factor": factor, "skin_m": sim.skin, "particles": sim.n_particles,
            "listed_pairs_per_particle": sim.pair_j.size / sim.n_particles,
            "rebuilds": int(sim.rebuilds - r0), "steps": steps, "seconds": wall,
            "particle_steps_per_second": sim.n_particles * steps / wall}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", required=True)
    ap.add_argument("--factors", default="0.4,0.2,0.1")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", default=None)
    ap.add_argument("--wake", action="store_true", help="wake a sleeping run's checkpoint first")
    a = ap.parse_args(argv)
    factors = [float(f) for f in a.factors.split(",")]
    rows = []
    for r in range(a.rounds):
        for f in (factors if r % 2 == 0 else factors[::-1]):
            row = {"round": r, **_one(a.ckpt, f, a.steps, a.threads, a.wake)}
            print(json.dumps(row), flush=True)
            rows.append(row)
    if a.json:
        with atomic_open(a.json, "w") as fh:
            json.dump({"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                       "machine": f"{platform.machine()}, {os.cpu_count()} cores",
                       "checkpoint": a.ckpt, "woken": a.wake, "rows": rows}, fh, indent=2)


if __name__ == "__main__":
    main()

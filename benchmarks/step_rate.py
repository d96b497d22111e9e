"""Whole-step rate of the engine from one saved state: for paired comparisons of two code versions.

    python benchmarks/step_rate.py --make N --ckpt BED.ckpt      # settled bench bed of N particles
    python benchmarks/step_rate.py --ckpt BED.ckpt --steps 3000  # time 3000 steps from it

``--make`` builds ``dem bench bed``'s system (``dem.trials.bench.build_bed``, constant-torque rolling),
settles it for 30,000 steps and saves a checkpoint. Timing loads the checkpoint, runs 100 untimed
steps (compilation, first rebuild), then times ``--steps`` steps and prints one JSON line
(particles, steps, seconds, particle-steps/s, rebuilds in the window, which ``dem`` was imported).
To compare two versions, run the timing alternately from each checkout on the same checkpoint
(``PYTHONPATH=<other checkout>`` picks the other ``dem``): 2026-12-13 the pair blocks gave
x1.13/x1.36 (100k, 1000 steps) and x1.01-1.09 (20k, 3000 steps) this way.
"""
from __future__ import annotations

import argparse
import json
import sys
import time


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", required=True, help="checkpoint to time from (or to write with --make)")
    ap.add_argument("--make", type=int, default=None, metavar="N", help="build and settle an N-particle bed")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)
    if a.steps < 1:
        raise SystemExit(f"--steps must be >= 1, got {a.steps}")
    import dem
    from dem.trials.bench import build_bed
    from dem.io.checkpoint import load_checkpoint
    if a.make is not None:
        if a.make < 1:
            raise SystemExit(f"--make must be >= 1 particles, got {a.make}")
        sim = build_bed(a.make, 1, a.threads)
        sim.run(steps=30000, progress=True)
        sim.save_checkpoint(a.ckpt)
        return
    sim = load_checkpoint(a.ckpt)
    sim.threads = a.threads
    sim.run(steps=100)
    r0 = sim.rebuilds
    t = time.perf_counter()
    sim.run(steps=a.steps)
    wall = time.perf_counter() - t
    json.dump({"dem": dem.__file__, "particles": sim.n_particles, "steps": a.steps, "seconds": wall,
               "particle_steps_per_second": sim.n_particles * a.steps / wall,
               "rebuilds": int(sim.rebuilds - r0), "threads": a.threads}, sys.stdout)
    print()


if __name__ == "__main__":
    main()

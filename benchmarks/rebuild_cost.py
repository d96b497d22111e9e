"""Share of the list rebuilds in a run from one saved state: for paired comparisons of two versions.

    python benchmarks/step_rate.py --make 100000 --ckpt BED.ckpt      # once: a settled bed
    python benchmarks/rebuild_cost.py --ckpt BED.ckpt --steps 2000     # this checkout
    PYTHONPATH=<other checkout> python benchmarks/rebuild_cost.py --ckpt BED.ckpt --steps 2000

Loads the checkpoint, runs 100 untimed steps (compilation, first rebuild), then times ``--steps``
steps with every ``Simulation._rebuild`` timed on its own, and prints one JSON line: the whole
window, the rebuilds (count, seconds, ms each) and the rest per step (ms). On 2026-12-13 (100k
bed, 2 threads, 3 pairs of processes alternating) the reused rebuild buffers and the one-pass pair
search took a rebuild from 57-59 ms to 32-34 ms.
"""
from __future__ import annotations

import argparse
import json
import sys
import time


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", required=True, help="checkpoint to time from")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)
    if a.steps < 1:
        raise SystemExit(f"--steps must be >= 1, got {a.steps}")
    if a.threads < 1:
        raise SystemExit(f"--threads must be >= 1, got {a.threads}")
    import dem
    from dem.io.checkpoint import load_checkpoint
    sim = load_checkpoint(a.ckpt)
    sim.threads = a.threads
    sim.run(steps=100)
    from rebuild_timer import time_rebuilds
    spent = time_rebuilds(sim)
    t = time.perf_counter()
    sim.run(steps=a.steps)
    wall = time.perf_counter() - t
    json.dump({"dem": dem.__file__, "particles": sim.n_particles, "steps": a.steps,
               "threads": a.threads, "seconds": wall, "rebuilds": spent.count,
               "rebuild_seconds": spent.seconds,
               "ms_per_rebuild": 1e3 * spent.seconds / max(spent.count, 1),
               "rest_ms_per_step": 1e3 * (wall - spent.seconds) / a.steps}, sys.stdout)
    print()


if __name__ == "__main__":
    main()

"""Paired timing of the two kernel shortcuts (law classes, spent-bond drop) on anchor checkpoints.

    python benchmarks/anchor_profile.py --bed BED.npz --out DIR        # once: DIR/*.ckpt
    python benchmarks/anchor_shortcuts_ab.py --ckpt DIR/insertion.ckpt DIR/drag.ckpt --threads 2

For each checkpoint, two copies of the run are loaded in one process: one as the engine runs it
(law classes, :func:`dem.engine.materials.law_classes`; bond arrays dropped once none is intact,
:func:`dem.engine.lists.drop_spent_bonds`) and one with both switched off. They advance
alternately by ``--steps`` steps (list rebuilds included), ``--rounds`` times, which one goes
first alternating. Prints one JSON line per checkpoint: the median of the paired ratios
(off / on: above 1 means the shortcuts are faster), the best times, and whether both copies hold
the same bits at the end (they must).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import numpy as np


def _switched_off(lists, fn):
    """Run ``fn()`` with both shortcuts off (identity law classes, no bond drop)."""
    classes, drop = lists.law_classes, lists.drop_spent_bonds
    lists.law_classes = lambda table: np.arange(table.shape[0])
    lists.drop_spent_bonds = lambda sim: None
    try:
        return fn()
    finally:
        lists.law_classes, lists.drop_spent_bonds = classes, drop


def compare(ckpt: str, steps: int, rounds: int, threads: int) -> dict:
    import dem.engine.lists as lists
    from dem.io.checkpoint import load_checkpoint
    on = load_checkpoint(ckpt)
    off = _switched_off(lists, lambda: load_checkpoint(ckpt))
    for sim in (on, off):
        sim.threads = threads
    on.run(steps=20)
    _switched_off(lists, lambda: off.run(steps=20))
    t_on, t_off = [], []
    for r in range(rounds):
        order = ("on", "off") if r % 2 == 0 else ("off", "on")
        for which in order:
            t = time.perf_counter()
            if which == "on":
                on.run(steps=steps)
                t_on.append(time.perf_counter() - t)
            else:
                _switched_off(lists, lambda: off.run(steps=steps))
                t_off.append(time.perf_counter() - t)
    same = bool(np.array_equal(on.pos, off.pos) and np.array_equal(on.vel, off.vel)
                and np.array_equal(on.omg, off.omg))
    return {"checkpoint": os.path.basename(ckpt), "particles": on.n_particles, "steps": steps,
            "rounds": rounds, "threads": threads,
            "median_ratio_off_over_on": statistics.median(b / a for a, b in zip(t_on, t_off)),
            "best_on_ms_per_step": 1e3 * min(t_on) / steps, "best_off_ms_per_step": 1e3 * min(t_off) / steps,
            "bonds_on": bool(on.has_bonds), "bonds_off": bool(off.has_bonds), "same_bits": same,
            "load_1min": os.getloadavg()[0]}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ckpt", nargs="+", required=True, help="anchor checkpoints (anchor_profile.py)")
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)
    for name in ("steps", "rounds", "threads"):
        if getattr(a, name) < 1:
            raise SystemExit(f"--{name} must be >= 1, got {getattr(a, name)}")
    import dem  # noqa: F401  (first: it picks the threading layer)
    for path in a.ckpt:
        print(json.dumps(compare(path, a.steps, a.rounds, a.threads)), flush=True)


if __name__ == "__main__":
    main()

"""Paired timing of the compiled step against another checkout's, in one process, on one state.

    python benchmarks/step_rate.py --make 20000 --ckpt BED.ckpt          # once: a settled bed
    python benchmarks/kernel_ab.py --other /path/to/old/checkout --ckpt BED.ckpt --threads 1

Whole-process timings on a shared 2-core machine swing by up to 30 % from one minute to the next,
which hides changes of a few per cent. This script imports the other checkout's ``dem`` under
another package name, so both versions' kernels run in one process on the same arrays: each
repetition restores the state, then times ``--calls`` calls of the pair kernel and ``--steps``
steps of ``kernels.advance`` (opening kick, pair forces, gather, closing kick; no list rebuild:
the state is taken just after one), alternating which version goes first. It prints the best
time of each (ms), the ratio of the bests and the median of the paired ratios (other / this:
above 1 means this checkout is faster), and whether both versions gave the same bits.

Both checkouts must share the kernels' array layouts (true since the pair blocks); the pair
kernel is called with or without the pairs' rows ``pair_i``, whichever its signature takes.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import time

import numpy as np


def import_other(checkout: str):
    """The other checkout's ``dem`` package, imported as ``dem_other`` (its kernels compile
    with their own Numba cache beside its sources)."""
    init = os.path.join(checkout, "dem", "__init__.py")
    if not os.path.isfile(init):
        raise SystemExit(f"--other must be a checkout holding dem/__init__.py, got {checkout}")
    if os.path.isdir(os.path.join(checkout, "dem", "engine")):
        raise SystemExit("--other is a checkout of the layered layout (absolute imports: two of them "
                         "cannot share one process); compare it with benchmarks/step_rate.py, whole "
                         "processes alternating")
    spec = importlib.util.spec_from_file_location(
        "dem_other", init, submodule_search_locations=[os.path.dirname(init)])
    pkg = importlib.util.module_from_spec(spec)
    sys.modules["dem_other"] = pkg
    spec.loader.exec_module(pkg)
    return importlib.import_module("dem_other.kernels")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--other", required=True, help="path of the checkout to compare against")
    ap.add_argument("--ckpt", required=True,
                    help="checkpoint of a settled bed (step_rate.py --make)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--reps", type=int, default=30)
    ap.add_argument("--calls", type=int, default=10, help="pair-kernel calls per repetition")
    ap.add_argument("--steps", type=int, default=10, help="advance steps per repetition")
    a = ap.parse_args(argv)
    for name in ("threads", "reps", "calls", "steps"):
        if getattr(a, name) < 1:
            raise SystemExit(f"--{name} must be >= 1, got {getattr(a, name)}")
    if not os.path.isfile(a.ckpt):
        raise SystemExit(f"--ckpt must be an existing checkpoint file, got {a.ckpt}")
    import numba
    from dem.engine import kernels as this
    from dem.io.checkpoint import load_checkpoint
    other = import_other(a.other)

    sim = load_checkpoint(a.ckpt)
    sim.threads = a.threads
    sim.run(steps=20)
    sim._rebuild()
    sim.run(steps=1)  # forces valid at the rebuilt lists
    numba.set_num_threads(min(a.threads, numba.config.NUMBA_NUM_THREADS))
    state, pairs, cands, prims = sim._kernel_args()
    pos, vel, omg, force, torque, rad, mass = state[:7]
    pair_start, pair_i, pair_j, _, jslot, hist, bond_state, bond_ref, pair_out, active, blocks = pairs
    R, x, v, w, disp = sim._tool_arrays(sim.time, a.steps)
    nt = len(sim.tools)
    params = np.array([*sim.gravity, sim.local_damping, (0.5 * sim.skin) ** 2])
    gravity = np.array(sim.gravity)
    mutable = [arr for arr in (*state, *pairs, *cands) if isinstance(arr, np.ndarray)
               and arr.flags.writeable]
    saved = [arr.copy() for arr in mutable]

    def restore():
        for arr, keep in zip(mutable, saved):
            arr[...] = keep

    def pair_calls(k):
        # the pair kernel takes the pairs' rows (pair_i) since the chunked passes
        rows = (pair_i,) if "pair_i" in k.pair_forces.py_func.__code__.co_varnames else ()
        for _ in range(a.calls):
            k.pair_forces(pos, vel, omg, rad, mass, state[9], pair_start, *rows, pair_j, hist,
                          bond_state, bond_ref, sim._table, sim.dt, pair_out, jslot, active,
                          gravity, force, torque, blocks)

    def steps(k):
        tools = (R, x, v, w, disp, np.zeros((nt, 6)), np.zeros((nt, 6)))
        done, status, _ = k.advance(a.steps, False, sim.dt, state, pairs, cands, prims, tools,
                                    sim._table, params, np.zeros(1, dtype=np.int64))
        if status != this.STATUS_DONE or done != a.steps:
            raise SystemExit(f"advance stopped after {done} of {a.steps} steps (status {status}): "
                             f"use fewer --steps")

    versions = {"this": this, "other": other}
    bits = {}
    for name, k in versions.items():  # compile, and keep each version's end state
        restore()
        pair_calls(k)
        steps(k)
        bits[name] = [arr.copy() for arr in mutable]
    same = all(np.array_equal(p, q) for p, q in zip(bits["this"], bits["other"]))
    out = {"particles": sim.n_particles, "threads": a.threads, "reps": a.reps,
           "same_bits": same, "other": os.path.abspath(a.other)}
    for label, fn, count in (("pair_kernel_ms", pair_calls, a.calls),
                             ("advance_step_ms", steps, a.steps)):
        times = {"this": [], "other": []}
        for r in range(a.reps):
            order = ("this", "other") if r % 2 == 0 else ("other", "this")
            for name in order:
                restore()
                t = time.perf_counter()
                fn(versions[name])
                times[name].append((time.perf_counter() - t) / count * 1e3)
        t_this, t_other = np.array(times["this"]), np.array(times["other"])
        out[label] = {"this_best": round(float(t_this.min()), 4),
                      "other_best": round(float(t_other.min()), 4),
                      "ratio_of_bests": round(float(t_other.min() / t_this.min()), 3),
                      "median_paired_ratio": round(float(np.median(t_other / t_this)), 3)}
    json.dump(out, sys.stdout)
    print()


if __name__ == "__main__":
    main()

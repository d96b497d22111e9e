"""Settled-bed throughput: our engine against LIGGGHTS 3.8 on the same machine, in one run.

    apt-get install -y liggghts openmpi-bin
    python benchmarks/bed_vs_liggghts.py --particles 20000 --steps 10000 --rounds 3
    python benchmarks/bed_vs_liggghts.py --particles 100000 --steps 5000 --rounds 1 [--models constant]

For each N and round it runs LIGGGHTS (2 MPI ranks, ``../shared/reference/liggghts/in.bed``),
``dem bench bed --rolling-model constant`` (the input's ``cdt`` rolling friction: like for like)
and ``dem bench bed --rolling-model spring`` (our default elastic-plastic rolling spring), each a
fresh process on 2 threads; the order of LIGGGHTS and ours alternates between rounds, so a drift
of the shared machine's speed does not favour one side. Each round's ratio is taken between
runs of that round; the summary is the median over rounds with its range. LIGGGHTS's figure is
N * STEPS / (loop time of the last run), as the input file prescribes. Writes
``benchmarks/results/bed_<N>.json`` (atomically).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
IN_BED = os.path.join(HERE, "..", "..", "shared", "reference", "liggghts", "in.bed")
#: our rolling models timed in each round: constant torque (the input's cdt, like for like) and
#: our default rolling spring
MODELS = ("constant", "spring")


def run_liggghts(n: int, steps: int) -> dict:
    if shutil.which("liggghts") is None or shutil.which("mpirun") is None:
        raise SystemExit("liggghts / mpirun not found: apt-get install -y liggghts openmpi-bin")
    work = tempfile.mkdtemp(prefix="liggghts_bed_")
    shutil.copy(IN_BED, os.path.join(work, "in.bed"))
    cmd = ["mpirun", "--allow-run-as-root", "-np", "2", "liggghts", "-in", "in.bed",
           "-var", "N", str(n), "-var", "STEPS", str(steps)]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, cwd=work, capture_output=True, text=True, check=True).stdout
    wall = time.perf_counter() - t0
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", out)
    loop, procs, nsteps, atoms = loops[-1]
    loop = float(loop)
    return {"particles": int(atoms), "steps": int(nsteps), "seconds": loop, "ranks": int(procs),
            "particle_steps_per_second": int(atoms) * int(nsteps) / loop, "process_wall_s": wall}


def run_ours(n: int, steps: int, threads: int, rolling_model: str) -> dict:
    cmd = [sys.executable, "-m", "dem.cli", "bench", "bed", "--particles", str(n), "--steps",
           str(steps), "--threads", str(threads), "--rolling-model", rolling_model, "--json"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    return json.loads(out)


def one_round(n: int, steps: int, threads: int, liggghts_first: bool, models=MODELS) -> dict:
    runs = {}
    order = ["liggghts", *models] if liggghts_first else [*models, "liggghts"]
    for what in order:
        runs[what] = run_liggghts(n, steps) if what == "liggghts" else run_ours(n, steps, threads, what)
    lig = runs["liggghts"]["particle_steps_per_second"]
    out = {"order": order, "load_average_1min_after": os.getloadavg()[0], "liggghts": runs["liggghts"]}
    for m in models:
        out[f"ours_{m}_rolling"] = runs[m]
        out[f"ratio_{m}"] = runs[m]["particle_steps_per_second"] / lig
    return out


def summary(values) -> dict:
    v = sorted(values)
    mid = len(v) // 2
    median = v[mid] if len(v) % 2 else 0.5 * (v[mid - 1] + v[mid])
    return {"median": median, "min": v[0], "max": v[-1], "rounds": len(v)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--particles", type=int, nargs="+", default=[20000])
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--models", nargs="+", choices=MODELS, default=list(MODELS),
                    help="our rolling models to time (default both)")
    args = ap.parse_args()
    if args.rounds < 1:
        raise SystemExit(f"--rounds must be >= 1, got {args.rounds}")
    models = tuple(m for m in MODELS if m in args.models)
    for n in args.particles:
        rounds = []
        for r in range(args.rounds):
            rounds.append(one_round(n, args.steps, args.threads, (r % 2 == 0), models))
            last = rounds[-1]
            ours = ", ".join(f"ours {m} {last[f'ours_{m}_rolling']['particle_steps_per_second']:.3g} "
                             f"({last[f'ratio_{m}']:.2f}x)" for m in models)
            print(f"N={n} round {r + 1}: LIGGGHTS {last['liggghts']['particle_steps_per_second']:.3g}, "
                  f"{ours} particle-steps/s", flush=True)
        res = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
               "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
               "particles": n, "steps": args.steps, "threads": args.threads,
               **{f"ratio_{m}_rolling": summary([r[f"ratio_{m}"] for r in rounds]) for m in models},
               "rounds": rounds}
        path = os.path.join(HERE, "results", f"bed_{n}.json")
        with open(path + ".tmp", "w") as fh:
            json.dump(res, fh, indent=2)
        os.replace(path + ".tmp", path)
        ratios = ", ".join(f"{m} rolling {res[f'ratio_{m}_rolling']['median']:.2f} "
                           f"({res[f'ratio_{m}_rolling']['min']:.2f}-{res[f'ratio_{m}_rolling']['max']:.2f})"
                           for m in models)
        bpp = rounds[-1][f"ours_{models[-1]}_rolling"]["engine_bytes_per_particle"]
        print(f"N={n}: ours / LIGGGHTS, median over {args.rounds} rounds: {ratios}; "
              f"bytes/particle {bpp:.0f}")


if __name__ == "__main__":
    main()

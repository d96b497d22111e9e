"""Settled-bed throughput: our engine against LIGGGHTS 3.8 on the same machine, same sitting.

    apt-get install -y liggghts openmpi-bin
    python benchmarks/bed_vs_liggghts.py --particles 20000 100000 --steps 10000

For each N it runs LIGGGHTS (2 MPI ranks, ``../shared/reference/liggghts/in.bed``) and then
``dem bench bed`` (2 threads), alternating, and writes ``benchmarks/results/bed_<N>.json`` with
both particle-steps/s figures and their ratio. LIGGGHTS's figure is N * STEPS / (loop time of the
last run), as the input file prescribes.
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


def run_ours(n: int, steps: int, threads: int) -> dict:
    cmd = [sys.executable, "-m", "dem.cli", "bench", "bed", "--particles", str(n), "--steps",
           str(steps), "--threads", str(threads), "--json"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    return json.loads(out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--particles", type=int, nargs="+", default=[20000, 100000])
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    for n in args.particles:
        lig = run_liggghts(n, args.steps)
        ours = run_ours(n, args.steps, args.threads)
        res = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
               "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
               "load_average_1min": os.getloadavg()[0],
               "liggghts": lig, "ours": ours,
               "ratio_ours_over_liggghts": ours["particle_steps_per_second"] / lig["particle_steps_per_second"]}
        path = os.path.join(HERE, "results", f"bed_{n}.json")
        with open(path + ".tmp", "w") as fh:
            json.dump(res, fh, indent=2)
        os.replace(path + ".tmp", path)
        print(f"N={n}: LIGGGHTS {lig['particle_steps_per_second']:.3g}, ours "
              f"{ours['particle_steps_per_second']:.3g} particle-steps/s, ratio "
              f"{res['ratio_ours_over_liggghts']:.2f}; bytes/particle {ours['engine_bytes_per_particle']:.0f}")


if __name__ == "__main__":
    main()

"""Do two Verlet skins give the same anchor forces? Runs vs a rounding-level control, one bed.

    python benchmarks/anchor_skin_forces.py --bed BED.npz --test quick --factors 0.4 0.39 0.2 0.21
        --out DIR [--threads 2]

Runs ``dem anchor --test TEST --bed BED --skin-factor F`` for each factor (kept in DIR/skinF/; a
finished run is reused) and compares each run's force history and features with the first
factor's. The skin only decides which pairs are listed and when the lists are rebuilt; two skins
change the rounding (the order of the sums), and a granular flow amplifies rounding. A factor
next to the first (0.39 against 0.4) is the control: it shows how far rounding alone moves the
features of one bed, and another skin is "the same physics" when it moves them no more.
Prints one JSON document: per factor, the features, their change against the first factor
(%), and the times (s) at which the perpendicular force first differs by 1e-9, 1e-3 and 1e-1 of
the first run's peak.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd

FEATURES = ("peak_insertion_N", "mean_holding_N", "peak_holding_N", "holding_buildup_N_per_m",
            "mean_perpendicular_drag_N", "peak_disengagement_N")


def _run(bed: str, test: str, factor: float, out: str, threads: int) -> str:
    run_dir = os.path.join(out, f"skin{factor:g}")
    if not os.path.exists(os.path.join(run_dir, "summary.json")):
        subprocess.run([sys.executable, "-m", "dem.cli", "anchor", "--test", test, "--bed", bed,
                        "--skin-factor", str(factor), "--threads", str(threads),
                        "--checkpoint-every", "0", "--no-progress", "--out", run_dir],
                       check=True, stdout=subprocess.DEVNULL)
    return run_dir


def _parting(a: pd.DataFrame, b: pd.DataFrame) -> dict:
    d = np.abs(a["perpendicular_N"].to_numpy() - b["perpendicular_N"].to_numpy())
    peak = float(np.abs(a["perpendicular_N"]).max())
    t = a["t_s"].to_numpy()
    return {f"t_parted_{thr:g}_s": (float(t[np.argmax(d > thr * peak)]) if np.any(d > thr * peak) else None)
            for thr in (1e-9, 1e-3, 1e-1)}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bed", required=True)
    ap.add_argument("--test", default="quick")
    ap.add_argument("--factors", type=float, nargs="+", default=[0.4, 0.39, 0.2, 0.21])
    ap.add_argument("--out", required=True)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)
    dirs = [_run(a.bed, a.test, f, a.out, a.threads) for f in a.factors]
    ref_sum = json.load(open(os.path.join(dirs[0], "summary.json")))
    ref_frc = pd.read_csv(os.path.join(dirs[0], "forces.csv"))
    rows = []
    for f, d in zip(a.factors, dirs):
        s = json.load(open(os.path.join(d, "summary.json")))
        row = {"skin_factor": f, "skin_m": s["skin_m"], "run_wall_s": s["run_wall_s"],
               "features": {k: s[k] for k in FEATURES},
               "change_pct": {k: 100.0 * (s[k] / ref_sum[k] - 1.0) for k in FEATURES if ref_sum[k]}}
        if d != dirs[0]:
            row.update(_parting(ref_frc, pd.read_csv(os.path.join(d, "forces.csv"))))
        rows.append(row)
    print(json.dumps({"bed": a.bed, "test": a.test, "reference_factor": a.factors[0], "runs": rows}, indent=1))


if __name__ == "__main__":
    main()

"""Do the seed card's bonds change the anchor's forces? Quick-scale anchor runs, three starts.

    python studies/anchor_bonds/anchor_forces.py --bed BED.npz --out DIR [--reps 3] [--threads 2]

BED: a ``dem-bed-2`` bed of the default card's particle set (e.g. ``dem fill --scale quick``).
Variants (default card, three-rod tool, quick motion, orientation 0):

* ``bonded``: the bed's contact state restored, bonds installed (``dem anchor`` now);
* ``bonded_positions_only``: the contact state dropped, bonds installed (``dem anchor`` before);
* ``unbonded``: the contact state restored, bond strengths 0 (cohesionless).

Each variant runs ``--reps`` times with the time step at 0.25, 0.249, 0.251, ... x the stability
limit: a perturbation of round-off size that shows how far the chaotic force history alone moves
each figure (the noise floor). Writes ``DIR/results.csv`` (one row per run: the summary figures
in N and N/m, the bonds installed and intact at the end) and prints a per-variant mean and range.
Each run's folder is kept (``DIR/<variant>_<rep>/``); a run already finished is not redone.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys

import pandas as pd

sys.path.insert(0, os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..")))

from dem.trials.anchor import quick_config, run_anchor  # noqa: E402
from dem.trials.bed import load_bed  # noqa: E402
from dem.io.card import load_card  # noqa: E402
from dem.util.files import write_csv # noqa: E402

FIGURES = ("peak_insertion_N", "mean_holding_N", "peak_holding_N", "holding_buildup_N_per_m",
           "peak_disengagement_N", "mean_perpendicular_drag_N")


def dt_fraction(rep: int) -> float:
    """0.25, 0.249, 0.251, 0.248, 0.252, ..."""
    return 0.25 + 0.001 * ((rep + 1) // 2) * (1 if rep % 2 == 0 else -1)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--bed", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)
    card = load_card(None)
    bed = load_bed(a.bed, card)
    if bed.contacts is None:
        sys.exit(f"error: {a.bed} holds positions only (format dem-bed-1); refill it with dem fill")
    variants = {
        "bonded": (bed, card),
        "bonded_positions_only": (dataclasses.replace(bed, contacts=None), card),
        "unbonded": (bed, card.with_values(bond_tensile_N=0.0, bond_shear_N=0.0)),
    }
    rows = []
    for rep in range(a.reps):
        for name, (b, c) in variants.items():
            folder = os.path.join(a.out, f"{name}_{rep}")
            done = os.path.join(folder, "summary.json")
            if os.path.exists(done):
                with open(done) as fh:
                    s = json.load(fh)
            else:
                s = run_anchor(folder, b, card=c, tool="three_rod",
                               cfg=quick_config(dt_fraction=dt_fraction(rep)), threads=a.threads,
                               progress=False, plots=False, log=lambda m: None)
            row = {"variant": name, "rep": rep, "dt_fraction": dt_fraction(rep),
                   **{k: s[k] for k in FIGURES}, "bonds_installed": s["bonds_installed"],
                   "bonds_intact_end": s["bonds_intact_end"], "run_wall_s": s["run_wall_s"]}
            print(json.dumps(row), flush=True)
            rows.append(row)
    frame = pd.DataFrame(rows)
    write_csv(os.path.join(a.out, "results.csv"), frame)
    agg = frame.groupby("variant")[list(FIGURES)].agg(["mean", "min", "max"])
    print(agg.T.to_string())


if __name__ == "__main__":
    main()

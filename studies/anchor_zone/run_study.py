"""How far the anchor forces move when only an active zone around the tool is simulated.

    python studies/anchor_zone/run_study.py [--margins 0.01 0.02 0.03] [--threads 2]

One settled bed (the default card, seed 0) in a 30 x 16 cm section of the seed's bin with the
quick scale's particles per area (1,875 + 1,875 coarse, 7,500 + 7,500 fine: 18,750), about 4.6
cm deep; the three-rod anchor at the quick motion (insert 3 cm, drag 8 cm, retract, 0.2 m/s).
Runs: the whole bed, the whole bed with a 0.4 % shorter time step (the noise floor: how far an
irrelevant change moves the figures of a chaotic granular run), then each zone margin (m) of
``--margins``. For each: the summary forces,
the wall time, and the root-mean-square difference of the holding and perpendicular force
histories (1 kHz, interval means) from the whole-bed run, relative to the whole-bed RMS force.

Writes, next to this file: results.csv (one row per run), zone.png (force histories), and the
bed (bed.npz, reused when present; delete it to refill). Resumable per run: a finished run's
folder (runs/<name>/summary.json) is not run again.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np
import pandas as pd

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.abspath(os.path.join(HERE, "..", "..")))

from dem.trials.anchor import quick_config, run_anchor  # noqa: E402
from dem.trials.fill import FillSpec, run_fill  # noqa: E402
from dem.io.card import load_card  # noqa: E402
from dem.util.files import write_csv # noqa: E402

SPEC = FillSpec(length_m=0.30, width_m=0.16, layers=[("coarse", 1875), ("coarse", 1875),
                                                     ("fine", 7500), ("fine", 7500)],
                scale="zone-study")
KEYS = ("peak_insertion_N", "mean_holding_N", "peak_holding_N", "holding_buildup_N_per_m",
        "peak_disengagement_N", "mean_perpendicular_drag_N")


def _run(name, bed, card, margin, threads, dt_fraction=0.25):
    out = os.path.join(HERE, "runs", name)
    done = os.path.join(out, "summary.json")
    if os.path.exists(done):
        return json.load(open(done))
    cfg = quick_config(zone_margin_m=margin, dt_fraction=dt_fraction)
    return run_anchor(out, bed, card=card, tool="three_rod", cfg=cfg, threads=threads,
                      progress=True, plots=False)


def _rms_rel(a, b, col):
    n = min(len(a), len(b))
    ref = float(np.sqrt(np.mean(a[col].to_numpy()[:n] ** 2)))
    return float(np.sqrt(np.mean((a[col].to_numpy()[:n] - b[col].to_numpy()[:n]) ** 2))) / ref


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--margins", type=float, nargs="+", default=[0.01, 0.02, 0.03])
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)
    card = load_card(None)
    bed = os.path.join(HERE, "bed.npz")
    t0 = time.perf_counter()
    fill = run_fill(bed, card=card, spec=SPEC, seed=0, threads=a.threads, progress=True)
    print(f"bed: {fill['particles']} particles, surface {fill['surface_height_m']:.4f} m, "
          f"{time.perf_counter() - t0:.0f} s", flush=True)
    # the noise floor: the whole bed again with a 0.4 % shorter time step, a change that should
    # not matter, shows how far a chaotic granular run moves these figures on its own
    runs = [("whole", None, 0.25), ("whole_dt_0.249", None, 0.249)] + \
        [(f"zone_{m * 1000:.0f}mm", m, 0.25) for m in a.margins]
    rows, frames = [], {}
    for name, margin, dt_fraction in runs:
        s = _run(name, bed, card, margin, a.threads, dt_fraction)
        f = pd.read_csv(os.path.join(HERE, "runs", name, "forces.csv"))
        frames[name] = f
        z = s.get("zone") or {}
        row = {"run": name, "zone_margin_m": margin, "dt_s": s["dt_s"], "simulated_particles": s["particles"],
               "fixed_shell": z.get("fixed_shell", 0), "excluded": z.get("excluded", 0),
               "run_wall_s": s["run_wall_s"], "particle_steps_per_s": s["particle_steps_per_s"]}
        row.update({k: s[k] for k in KEYS})
        if name != "whole":
            for col in ("holding_N", "perpendicular_N"):
                row[f"rms_diff_{col}_rel"] = _rms_rel(frames["whole"], f, col)
            for k in KEYS:
                row[f"{k}_rel_diff"] = s[k] / rows[0][k] - 1.0
        rows.append(row)
        print(json.dumps(row), flush=True)
    table = pd.DataFrame(rows)
    table["machine"] = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    table["date_utc"] = time.strftime("%Y-%m-%d %H:%M", time.gmtime())
    write_csv(os.path.join(HERE, "results.csv"), table)
    _plot(frames)


def _plot(frames):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for name, f in frames.items():
        lw = 1.4 if name == "whole" else 0.7
        for a, col in zip(ax, ("holding_N", "perpendicular_N")):
            a.plot(f.t_s, f[col].rolling(10, center=True, min_periods=1).mean(), lw=lw, label=name)
    ax[0].set_ylabel("holding (N)")
    ax[1].set_ylabel("perpendicular (N)")
    ax[1].set_xlabel("t (s)")
    ax[0].legend(fontsize=8)
    ax[0].set_title("three-rod anchor, 30 x 16 cm bed: whole bed vs active zones (10 ms means)")
    fig.tight_layout()
    tmp = os.path.join(HERE, "zone.tmp.png")
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, os.path.join(HERE, "zone.png"))
    plt.close(fig)


if __name__ == "__main__":
    main()

"""Table and figure of results.csv: per (cohesion, rolling) at the quick scale, 3.2 cm outlet, the
seeds that flowed (>= 10 % out), the pile angle (mean of the flowed seeds' mean flank angles) and
the flow rate; a flowed seed whose pile is too small for both flanks counts as "no angle".

    python studies/hopper_reach/plot_reach.py      # writes reach.png, prints the markdown table
"""
from __future__ import annotations

import csv
import math
import os
import platform
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def cells(path=os.path.join(HERE, "results.csv"), scale="quick", opening=0.032):
    out = {}
    with open(path) as fh:
        for r in csv.DictReader(fh):
            if r["scale"] != scale or float(r["opening_m"]) != opening:
                continue
            key = (float(r["cohesion_J_per_m3"]), float(r["rolling"]))
            out.setdefault(key, []).append(r)
    return out


def summary(rows):
    flowed = [r for r in rows if r["flowed"] == "True"]
    ang = [float(r["repose_mean_deg"]) for r in flowed if math.isfinite(float(r["repose_mean_deg"]))]
    rate = [float(r["mass_flow_rate_kg_s"]) for r in flowed]
    wall = [float(r["wall_s"]) for r in rows]
    out = [float(r["discharged_fraction"]) for r in rows]
    return {"n": len(rows), "flowed": len(flowed), "out": 100.0 * np.mean(out), "angle": np.mean(ang) if ang else float("nan"),
            "angle_max": max(ang) if ang else float("nan"),
            "rate": np.mean(rate) if rate else float("nan"), "wall": np.mean(wall)}


def table(c) -> str:
    lines = ["| cohesion (J/m3) | rolling | flowed / seeds | out, mean (%) | pile angle, mean (max) of flowed (deg) | "
             "flow rate, mean of flowed (kg/s) | wall per trial (s) |", "|---|---|---|---|---|---|---|"]
    for (k, mu_r) in sorted(c):
        s = summary(c[(k, mu_r)])
        ang = "-" if not math.isfinite(s["angle"]) else f"{s['angle']:.1f} ({s['angle_max']:.1f})"
        rate = "-" if not math.isfinite(s["rate"]) else f"{s['rate']:.3f}"
        lines.append(f"| {k:g} | {mu_r:g} | {s['flowed']} / {s['n']} | {s['out']:.0f} | {ang} | {rate} | {s['wall']:.1f} |")
    return "\n".join(lines)


def figure(c, path=os.path.join(HERE, "reach.png")) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ks = sorted({k for k, _ in c})
    mus = sorted({m for _, m in c})
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for (k, mu_r), rows in c.items():
        s = summary(rows)
        x, y = mus.index(mu_r), ks.index(k)
        frac = s["flowed"] / s["n"]
        ax.scatter(x, y, s=900, c=[[1 - frac, 0.8 * frac + 0.2, 0.3]], marker="s")
        txt = f"{s['flowed']}/{s['n']}"
        if math.isfinite(s["angle"]):
            txt += f"\n{s['angle']:.0f} deg"
        ax.text(x, y, txt, ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(mus)), [f"{m:g}" for m in mus])
    ax.set_yticks(range(len(ks)), [f"{k:g}" for k in ks])
    ax.set_xlabel("rolling resistance mu_r (particle and wall)")
    ax.set_ylabel("SJKR cohesion k (J/m3, LIGGGHTS definition)")
    ax.set_title("quick scale, 3.2 cm outlet: seeds flowed / trials, mean pile angle of flowed", fontsize=9)
    stamp = time.strftime("%Y-%m-%d", time.gmtime())
    fig.text(0.01, 0.01, f"studies/hopper_reach/plot_reach.py, {platform.node()}, {stamp}", fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def paper_rows(path=os.path.join(HERE, "results.csv")) -> str:
    """Every paper-scale trial, one line each."""
    lines = ["| cohesion (J/m3) | rolling | opening (m) | seed | flowed | out (%) | flow (kg/s) | "
             "pile angle left / right / mean (deg) | particles | lost | simulated (s) | wall (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    with open(path) as fh:
        for r in csv.DictReader(fh):
            if r["scale"] != "paper":
                continue
            lines.append(f"| {float(r['cohesion_J_per_m3']):g} | {float(r['rolling']):g} | {r['opening_m']} | "
                         f"{r['seed']} | {r['flowed']} | {100 * float(r['discharged_fraction']):.1f} | "
                         f"{float(r['mass_flow_rate_kg_s']):.4f} | {r['repose_left_deg']} / "
                         f"{r['repose_right_deg']} / {r['repose_mean_deg']} | {r['particles']} | "
                         f"{r['lost_particles']} | {r['simulated_s']} | {r['wall_s']} |")
    return "\n".join(lines)


if __name__ == "__main__":
    c = cells()
    print(table(c))
    print()
    print(paper_rows())
    print()
    print(table(cells(opening=0.013)))
    figure(c)

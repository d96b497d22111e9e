"""Tables (markdown) and figures from studies/liggghts_anchor/results/*.json (anchor_compare.py).

    python studies/liggghts_anchor/summarize.py            # prints the tables, writes fig_*.png
"""
from __future__ import annotations

import glob
import json
import os
import re

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
import sys  # noqa: E402
sys.path.insert(0, HERE)
from anchor_compare import rod_metrics  # noqa: E402
RES = os.path.join(HERE, "results")


def _load(pattern):
    out = []
    for p in sorted(glob.glob(os.path.join(RES, pattern))):
        with open(p) as fh:
            d = json.load(fh)
        d["name"] = os.path.basename(p)[:-5]
        out.append(d)
    return out


def _ms(v):
    v = np.asarray(v, float)
    if v.size < 2:
        return f"{v.mean():.4g}"
    return f"{v.mean():.4g} +- {v.std(ddof=1):.2g} (sd, n={v.size})"


def beds() -> str:
    rows = _load("bed_*.json")
    for d in rows:
        d["tag"] = re.fullmatch(r"bed_(?:liggghts|dem)_s\d+(.*)", d["name"]).group(1)
    out = ["| engine | variant | seeds | grains kept | phi (bed) | phi (core) | Z (core) | sigma_zz (Pa) at depth 27.5/22.5/17.5/12.5/7.5/2.5 mm |",
           "|---|---|---|---|---|---|---|---|"]
    for eng, tag in sorted({(d["engine"], d["tag"]) for d in rows}, reverse=True):
        g = [d for d in rows if d["engine"] == eng and d["tag"] == tag]
        m = [d["metrics"] for d in g]
        prof = np.array([list(x["szz_Pa_by_depth"].values()) for x in m]).mean(0)
        out.append(f"| {eng} | {tag or '-'} | {' '.join(str(d['seed']) for d in g)} | {_ms([x['n'] for x in m])} | "
                   f"{_ms([x['phi_bed'] for x in m])} | {_ms([x['phi_core'] for x in m])} | "
                   f"{_ms([x['coord_core'] for x in m])} | {' / '.join(f'{p:.0f}' for p in prof)} |")
    return "\n".join(out)


def rods() -> str:
    rows = _load("rod_*.json")
    groups = {}
    for d in rows:
        m = re.fullmatch(r"rod_(\w+?)_on_(\w+?)_s(\d+)_d([\d.]+)cm(.*)", d["name"])
        eng, bed, seed, depth, tag = m.groups()
        groups.setdefault((bed, tag, depth, eng), []).append(d)
    out = ["| bed from | variant | depth (cm) | engine | seeds | insertion peak Fz (N) | smoothed peak (N) | holding, mean over drag (N) | holding, 2nd half (N) |",
           "|---|---|---|---|---|---|---|---|---|"]
    for (bed, tag, depth, eng) in sorted(groups):
        g = sorted(groups[(bed, tag, depth, eng)], key=lambda d: d["seed"])
        m = [rod_metrics(d) for d in g]
        out.append(f"| {bed} | {tag or '-'} | {depth} | {eng} | {' '.join(str(d['seed']) for d in g)} | "
                   f"{_ms([x['peak_insert_Fz_N'] for x in m])} | {_ms([x['peak_insert_Fz_smooth_N'] for x in m])} | "
                   f"{_ms([x['hold_mean_N'] for x in m])} | {_ms([x['hold_mean_2nd_half_N'] for x in m])} |")
    return "\n".join(out)


def figures() -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for col, depth in enumerate(("1", "2")):
        for eng, style in (("liggghts", "k-"), ("dem", "r-"), ("demA", "b--")):
            p = os.path.join(RES, f"rod_{eng}_on_liggghts_s0_d{depth}cm.json")
            if not os.path.exists(p):
                continue
            d = json.load(open(p))
            t, F = np.array(d["t_s"]), np.array(d["F_N"])
            k = np.ones(5) / 5
            axes[0, col].plot(t, np.convolve(F[:, 2], k, "same"), style, lw=1, label=eng)
            axes[1, col].plot(t, -np.convolve(F[:, 0], k, "same"), style, lw=1, label=eng)
            axes[0, col].axvline(d["n_in"] * 2e-5, color="0.7", lw=0.5)
            axes[1, col].axvline(d["n_in"] * 2e-5, color="0.7", lw=0.5)
        axes[0, col].set_title(f"LIGGGHTS bed seed 0, tip depth {depth} cm")
        axes[0, col].set_ylabel("Fz on rod (N), 5 ms mean")
        axes[1, col].set_ylabel("holding -Fx (N), 5 ms mean")
        axes[1, col].set_xlabel("time from start of insertion (s)")
        axes[0, col].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(HERE, "fig_rod_forces.png"), dpi=90)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for eng, c in (("liggghts", "k"), ("dem", "r")):
        for d in [d for d in _load(f"bed_{eng}_s*.json") if re.fullmatch(r"bed_[a-z]+_s\d+", d["name"])]:
            prof = d["metrics"]["szz_Pa_by_depth"]
            z = [1000 * float(k) for k in prof]
            ax[0].plot(list(prof.values()), z, c + "o-", ms=3, lw=0.8)
            pos, rad = np.array(d["pos"]), np.array(d["rad"])
            h, e = np.histogram(pos[:, 2], bins=np.arange(0, 0.0301, 0.0025),
                                weights=4 / 3 * np.pi * rad ** 3)
            ax[1].plot(h / (0.06 * 0.04 * 0.0025), 1000 * (0.03 - 0.5 * (e[1:] + e[:-1])), c + "-", lw=0.8)
    ax[0].set_xlabel("sigma_zz, normal contacts (Pa)")
    ax[1].set_xlabel("grain volume / slab volume (centres in 2.5 mm slabs)")
    for a in ax:
        a.set_ylabel("depth below trim level (mm)")
        a.invert_yaxis()
    ax[0].set_title("black: LIGGGHTS, red: engine (each seed)")
    fig.tight_layout()
    fig.savefig(os.path.join(HERE, "fig_bed_profiles.png"), dpi=90)


if __name__ == "__main__":
    print(beds())
    print()
    print(rods())
    figures()

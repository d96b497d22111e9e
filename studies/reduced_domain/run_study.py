"""Which bin does the anchor need? (issue 23, item 3; README.md beside this file)

The anchor's soil failure reaches a finite distance from the rods: ahead of them a passive wedge
of about depth x tan(45 deg + phi/2) at the surface, beside them a few grain diameters plus the
wedge's flanks. Beyond that the bin's walls should not matter, and a bin cut down to the drag plus
margins should give the whole bin's forces for fewer particles.

Variants (test specs in ``specs/``, written by ``specs``), all with the ``quick`` built-in's depth,
tool and motion (3 cm deep rods, 8 cm drag) and layer counts scaled with the floor area (so every
bed keeps the built-in's depth): ``quick`` (16 x 8 cm), ``quick_long`` (24 x 8), ``quick_wide``
(16 x 12), ``quick_long_wide`` (24 x 12), ``quick_xl`` (32 x 16, the reference). The seed's whole
bin (``studies/anchor_paper/run``, 5 cm deep rods, one seed) is tabulated beside them.

    python studies/reduced_domain/run_study.py specs
    python studies/reduced_domain/run_study.py run quick quick_long quick_wide quick_long_wide quick_xl --seeds 0 1 2
    python studies/reduced_domain/run_study.py summary        # results.json, results.png, tables.md

Runs go to ``runs/VARIANT/sSEED/`` (bed.npz, anchor/): a run whose ``anchor/summary.json``
exists is skipped, an interrupted one resumes (``dem fill`` and ``dem anchor`` are resumable).
"""
from __future__ import annotations

import argparse
import copy
import json
import math
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
SPECS = os.path.join(HERE, "specs")
RUNS = os.path.join(HERE, "runs")
PAPER_WHOLE = os.path.join(REPO, "studies", "anchor_paper", "run")

#: variant -> (built-in test it derives from, bin length m, bin width m); None: the built-in itself
VARIANTS = {
    "quick": ("quick", None, None),
    "quick_long": ("quick", 0.24, 0.08),
    "quick_wide": ("quick", 0.16, 0.12),
    "quick_long_wide": ("quick", 0.24, 0.12),
    "quick_xl": ("quick", 0.32, 0.16),
}
#: which variant each is compared with
REFERENCE = {"quick": "quick_xl", "quick_long": "quick_xl", "quick_wide": "quick_xl",
             "quick_long_wide": "quick_xl"}


def variant_spec(name: str) -> dict:
    """The test-spec dict of a variant: the built-in's, with the bin resized and the layer
    counts scaled by the floor area (so the bed keeps its depth)."""
    from dem.io.test_spec import BUILT_IN
    base, length, width = VARIANTS[name]
    spec = copy.deepcopy(BUILT_IN[base])
    if length is None:
        return spec
    area = length * width / (spec["bin_m"]["length"] * spec["bin_m"]["width"])
    spec["name"] = name
    spec["bin_m"]["length"] = length
    spec["bin_m"]["width"] = width
    spec["layers"] = [{"class": lay["class"], "count": int(round(lay["count"] * area))}
                      for lay in spec["layers"]]
    return spec


def spec_arg(name: str) -> str:
    """What ``--test`` gets for a variant: the built-in name, or the spec file."""
    return VARIANTS[name][0] if VARIANTS[name][1] is None else os.path.join(SPECS, name + ".json")


def write_specs() -> None:
    from dem.util.files import write_text
    os.makedirs(SPECS, exist_ok=True)
    for name, (_, length, _) in VARIANTS.items():
        if length is not None:
            write_text(os.path.join(SPECS, name + ".json"), json.dumps(variant_spec(name), indent=2) + "\n")


def run_one(name: str, seed: int, threads: int) -> dict:
    """Fill and anchor run of ``name`` with bed seed ``seed`` (skipped when done); wall times."""
    out = os.path.join(RUNS, name, f"s{seed}")
    os.makedirs(out, exist_ok=True)
    done = os.path.join(out, "anchor", "summary.json")
    if os.path.exists(done):
        return {"skipped": True}
    bed = os.path.join(out, "bed.npz")
    test = spec_arg(name)
    t0 = time.time()
    subprocess.run([sys.executable, "-m", "dem.cli", "fill", "--test", test, "--seed", str(seed),
                    "--threads", str(threads), "--no-progress", "--out", bed], check=True, cwd=REPO)
    t1 = time.time()
    subprocess.run([sys.executable, "-m", "dem.cli", "anchor", "--test", test, "--bed", bed,
                    "--threads", str(threads), "--out", os.path.join(out, "anchor")],
                   check=True, cwd=REPO)
    t2 = time.time()
    from dem.util.files import write_text
    write_text(os.path.join(out, "wall.json"), json.dumps(
        {"fill_s": t1 - t0, "anchor_s": t2 - t1, "threads": threads, "load_1min_end": os.getloadavg()[0],
         "finished_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}))
    return {"fill_s": t1 - t0, "anchor_s": t2 - t1}


def features_of(run_dir: str, test) -> dict:
    """The gap diagnosis's features (calib.gap.features) of one ``dem anchor`` output folder."""
    import numpy as np
    import pandas as pd
    from calib.gap.features import force_features, surface_features
    summ = json.load(open(os.path.join(run_dir, "summary.json")))
    frame = pd.read_csv(os.path.join(run_dir, "forces.csv"))
    feats = force_features(frame, summ["phase_end_times_s"])
    surf = os.path.join(run_dir, "surface.npz")
    if os.path.exists(surf):
        s = np.load(surf)
        feats.update(surface_features(s["after_m"], s["x_m"], s["y_m"], test))
    feats["particles"] = summ["particles"]
    feats["run_wall_s"] = summ["run_wall_s"]
    feats["particle_steps_per_s"] = summ["particle_steps_per_s"]
    return feats


def _stats(values: list) -> dict:
    import numpy as np
    v = np.asarray(values, float)
    return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if v.size > 1 else None, "n": int(v.size),
            "values": [float(x) for x in v]}


def pooled_sd(per_variant: dict) -> dict:
    """Per feature, the seed-to-seed standard deviation of one run, pooled over the quick-scale
    variants with two or more seeds: sqrt(sum (n_i - 1) sd_i^2 / sum (n_i - 1)). One scale for
    all bins (the scatter of a 2- or 3-seed sd is itself +-50 %)."""
    out = {}
    for feat in next(iter(per_variant.values()))["features"]:
        num = den = 0.0
        for name, v in per_variant.items():
            st = v["features"].get(feat)
            if not name.startswith("quick") or st is None or st["sd"] is None:
                continue
            num += (st["n"] - 1) * st["sd"] ** 2
            den += st["n"] - 1
        out[feat] = math.sqrt(num / den) if den > 0 else None
    return out


def summary() -> dict:
    from calib.gap.features import ALL_FEATURES
    from dem.io.test_spec import test_spec_from_dict
    from dem.util.files import write_text
    per_variant = {}
    for name in VARIANTS:
        test = test_spec_from_dict(variant_spec(name))
        runs = sorted(d for d in os.listdir(os.path.join(RUNS, name))
                      if os.path.exists(os.path.join(RUNS, name, d, "anchor", "summary.json"))) \
            if os.path.isdir(os.path.join(RUNS, name)) else []
        if not runs:
            continue
        feats = [features_of(os.path.join(RUNS, name, d, "anchor"), test) for d in runs]
        per_variant[name] = {"seeds": runs, "features": {k: _stats([f[k] for f in feats]) for k in feats[0]}}
    if os.path.exists(os.path.join(PAPER_WHOLE, "summary.json")):
        from dem.io.test_spec import BUILT_IN
        test = test_spec_from_dict(copy.deepcopy(BUILT_IN["paper"]))
        f = features_of(PAPER_WHOLE, test)
        per_variant["paper_whole"] = {"seeds": ["s0"], "features": {k: _stats([v]) for k, v in f.items()}}
    scatter = pooled_sd(per_variant)
    compare = {}
    for name, ref in REFERENCE.items():
        if name not in per_variant or ref not in per_variant:
            continue
        rows = {}
        for feat in ALL_FEATURES:
            a = per_variant[name]["features"].get(feat.name)
            b = per_variant[ref]["features"].get(feat.name)
            if a is None or b is None or not (math.isfinite(a["mean"]) and math.isfinite(b["mean"])):
                continue
            sd = scatter.get(feat.name)
            diff = a["mean"] - b["mean"]
            rows[feat.name] = {"variant": a["mean"], "reference": b["mean"], "diff": diff,
                               "diff_pct": 100.0 * diff / b["mean"] if b["mean"] else None,
                               "seed_sd": sd, "diff_in_sd": diff / sd if sd else None,
                               "within_scatter": bool(abs(diff) <= sd) if sd else None}
        compare[f"{name} vs {ref}"] = rows
    result = {"variants": per_variant, "pooled_seed_sd": scatter, "compare": compare}
    write_text(os.path.join(HERE, "results.json"), json.dumps(result, indent=2) + "\n")
    return result


def _label(name: str) -> str:
    """'24x12' for a variant's bin in cm."""
    from dem.io.test_spec import BUILT_IN
    base, length, width = VARIANTS[name]
    if length is None:
        length, width = BUILT_IN[base]["bin_m"]["length"], BUILT_IN[base]["bin_m"]["width"]
    return f"{100 * length:.0f}x{100 * width:.0f}"


def plot(result: dict) -> str:
    """results.png: each feature per variant (one dot per seed, bar = mean), divided by the
    mean of the largest quick bin."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from calib.gap.features import ALL_FEATURES
    from dem.util.files import atomic_open
    names = [n for n in VARIANTS if n.startswith("quick") and n in result["variants"]]
    if not names:
        return ""
    largest = names[-1]          # VARIANTS lists the quick bins by growing size
    ref = result["variants"][largest]
    feats = [f for f in ALL_FEATURES if ref is not None and f.name in ref["features"]]
    fig, axes = plt.subplots(2, (len(feats) + 1) // 2, figsize=(3.0 * ((len(feats) + 1) // 2), 6.4),
                             squeeze=False)
    for ax, feat in zip(axes.flat, feats):
        norm = ref["features"][feat.name]["mean"]
        for k, name in enumerate(names):
            st = result["variants"][name]["features"][feat.name]
            vals = [v / norm for v in st["values"]]
            ax.plot([k] * len(vals), vals, "o", ms=4, alpha=0.7)
            ax.plot([k - 0.3, k + 0.3], [st["mean"] / norm] * 2, "k-", lw=2)
        ax.axhline(1.0, color="0.6", lw=0.8)
        ax.set_xticks(range(len(names)))
        ax.set_xticklabels([_label(n) for n in names], rotation=45, fontsize=7)
        ax.set_title(f"{feat.name} ({feat.unit})", fontsize=8)
    for ax in list(axes.flat)[len(feats):]:
        ax.axis("off")
    fig.suptitle(f"anchor features by bin size (L x W cm), divided by the mean of {largest} "
                 f"(quick test's depth and motion, seed card; dots: bed seeds, bars: means)", fontsize=9)
    fig.tight_layout()
    path = os.path.join(HERE, "results.png")
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)
    return path


def _seeds(n: int) -> str:
    return f"{n} seed" + ("s" if n != 1 else "")


def markdown(result: dict) -> str:
    """The README's tables: mean +- sd (seeds) per variant and feature; each variant's
    difference from its reference in units of the seed-to-seed sd."""
    from calib.gap.features import ALL_FEATURES
    names = [n for n in list(VARIANTS) + ["paper_whole"] if n in result["variants"]]
    lines = ["| feature | " + " | ".join(f"{n} ({_label(n) if n in VARIANTS else '50x25'}, "
                                         f"{_seeds(len(result['variants'][n]['seeds']))})" for n in names) + " |",
             "|---|" + "---|" * len(names)]
    for feat in ALL_FEATURES:
        cells = []
        for n in names:
            st = result["variants"][n]["features"].get(feat.name)
            if st is None:
                cells.append("")
            else:
                cells.append(f"{st['mean']:.3g}" + (f" +- {st['sd']:.2g}" if st["sd"] is not None else ""))
        lines.append(f"| {feat.name} ({feat.unit}) | " + " | ".join(cells) + " |")
    keys = list(result["compare"])
    if not keys:
        return "\n".join(lines) + "\n"
    lines.append("")
    lines.append("| feature | " + " | ".join(keys) + " |")
    lines.append("|---|" + "---|" * len(keys))
    for feat in ALL_FEATURES:
        cells = []
        for k in keys:
            row = result["compare"][k].get(feat.name)
            if row is None or row["diff_in_sd"] is None:
                cells.append("")
            else:
                cells.append(f"{row['diff_pct']:+.0f} % ({row['diff_in_sd']:+.1f} sd)")
        lines.append(f"| {feat.name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description="reduced-domain anchor study (issue 23)")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("specs", help="write the variants' test specs into specs/")
    r = sub.add_parser("run", help="fill and run variants")
    r.add_argument("variants", nargs="+", choices=sorted(VARIANTS))
    r.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    r.add_argument("--threads", type=int, default=2)
    sub.add_parser("summary", help="features per variant and the comparisons -> results.json")
    a = ap.parse_args(argv)
    if a.cmd == "specs":
        write_specs()
    elif a.cmd == "run":
        write_specs()
        for seed in a.seeds:
            for name in a.variants:
                print(name, seed, run_one(name, seed, a.threads), flush=True)
    else:
        res = summary()
        plot(res)
        from dem.util.files import write_text
        write_text(os.path.join(HERE, "tables.md"), markdown(res))
        for key, rows in res["compare"].items():
            print(key)
            for feat, row in rows.items():
                print(f"  {feat:28s} {row['variant']:10.4g} {row['reference']:10.4g} "
                      f"{row['diff_pct'] if row['diff_pct'] is not None else float('nan'):7.1f} %  "
                      f"{row['diff_in_sd'] if row['diff_in_sd'] is not None else float('nan'):6.2f} sd")


if __name__ == "__main__":
    main()

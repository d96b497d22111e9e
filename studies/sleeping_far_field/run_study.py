"""Does a sleeping far field keep the whole bed's anchor forces? (issue 23, items 2-3; README.md)

Runs ``dem anchor --sleep-margin M`` on the beds of ``studies/reduced_domain`` (same test specs,
same bed seeds) and compares the features (``calib.gap.features``) with that study's whole-bed
runs: difference of the means of three seeds, in units of the single-run seed-to-seed sd pooled
there. The seed's paper-scale run is compared with ``studies/anchor_paper/run`` (one seed).

    python studies/sleeping_far_field/run_study.py run quick_xl --margins 0.03 0.015 --seeds 0 1 2
    python studies/sleeping_far_field/run_study.py paper --bed BED.npz --margin 0.05 --threads 2
        [--skin-factor 0.2]
    python studies/sleeping_far_field/run_study.py summary       # results.json, tables.md

A bed is taken from ``--beds DIR`` (``DIR/VARIANT/sSEED/bed.npz``, the reduced-domain study's
layout) when there, else filled (``dem fill --test``, deterministic: the same bed). Each run's
output goes to ``runs/VARIANT_mMM/sSEED/`` (``MM``: margin in mm); a finished run is skipped, an
interrupted one resumes.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
RUNS = os.path.join(HERE, "runs")
PAPER_WHOLE = os.path.join(REPO, "studies", "anchor_paper", "run")


def _reduced_domain():
    """The reduced-domain study's module (variants, features, its results)."""
    path = os.path.join(REPO, "studies", "reduced_domain", "run_study.py")
    spec = importlib.util.spec_from_file_location("reduced_domain_study", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


#: the engine's default "at rest" speed (m/s, dem.engine.sleep.SleepPolicy)
DEFAULT_SPEED = 1e-4


def run_name(variant: str, margin: float, speed: float = DEFAULT_SPEED) -> str:
    """``VARIANT_mMM`` (margin in mm), with ``_vSPEED`` (m/s) when not the default speed."""
    name = f"{variant}_m{round(1000 * margin)}"
    return name if speed == DEFAULT_SPEED else f"{name}_v{speed:g}"


def variant_of(name: str) -> str:
    """The variant of a run folder's name (the part before ``_mMM``)."""
    parts = name.split("_")
    cut = next(k for k, part in enumerate(parts) if part[:1] == "m" and part[1:].isdigit())
    return "_".join(parts[:cut])


def _anchor(test: str, bed: str, out: str, margin: float, speed: float, threads: int,
            skin_factor: float | None = None) -> float:
    """One ``dem anchor`` run with the sleeping far field; its wall time (s)."""
    t0 = time.time()
    skin = [] if skin_factor is None else ["--skin-factor", str(skin_factor)]
    subprocess.run([sys.executable, "-m", "dem.cli", "anchor", "--test", test, "--bed", bed,
                    "--sleep-margin", str(margin), "--sleep-speed", str(speed), *skin, "--threads",
                    str(threads), "--no-progress", "--out", out], check=True, cwd=REPO,
                   stdout=subprocess.DEVNULL)
    return time.time() - t0


def _note_wall(out: str, wall_s: float, threads: int) -> None:
    from dem.util.files import write_text
    write_text(os.path.join(out, "wall.json"), json.dumps(
        {"anchor_s": wall_s, "threads": threads, "load_1min_end": os.getloadavg()[0],
         "finished_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}) + "\n")


def run_variant(variant: str, margin: float, speed: float, seed: int, threads: int,
                beds: str | None) -> None:
    rd = _reduced_domain()
    out = os.path.join(RUNS, run_name(variant, margin, speed), f"s{seed}")
    if os.path.exists(os.path.join(out, "summary.json")):
        return
    os.makedirs(out, exist_ok=True)
    test = rd.spec_arg(variant)
    bed = os.path.join(beds, variant, f"s{seed}", "bed.npz") if beds else ""
    if not os.path.exists(bed):
        bed = os.path.join(out, "bed.npz")
        subprocess.run([sys.executable, "-m", "dem.cli", "fill", "--test", test, "--seed", str(seed),
                        "--threads", str(threads), "--no-progress", "--out", bed], check=True, cwd=REPO,
                       stdout=subprocess.DEVNULL)
    _note_wall(out, _anchor(test, bed, out, margin, speed, threads), threads)
    for name in ("forces.png", "surface.png", "bed.npz", "bed.npz.fill.ckpt"):
        path = os.path.join(out, name)
        if os.path.exists(path):
            os.unlink(path)


def run_paper(bed: str, margin: float, speed: float, threads: int,
              skin_factor: float | None = None) -> None:
    """The paper-scale run in ``runs/paper_mMM[_vV][_skinF]/s0`` (resumes an interrupted one)."""
    name = run_name("paper", margin, speed) + ("" if skin_factor is None else f"_skin{skin_factor:g}")
    out = os.path.join(RUNS, name, "s0")
    os.makedirs(out, exist_ok=True)
    _note_wall(out, _anchor("paper", bed, out, margin, speed, threads, skin_factor), threads)


def _features(run_dir: str, variant: str) -> dict:
    rd = _reduced_domain()
    import copy
    from dem.io.test_spec import BUILT_IN, test_spec_from_dict
    spec = copy.deepcopy(BUILT_IN["paper"]) if variant == "paper" else rd.variant_spec(variant)
    feats = rd.features_of(run_dir, test_spec_from_dict(spec))
    summ = json.load(open(os.path.join(run_dir, "summary.json")))
    feats["awake_share_mean"] = summ["sleep"]["awake_share_mean"] if summ.get("sleep") else 1.0
    return feats


def _compare(runs: dict, refs: dict, scatter: dict) -> dict:
    """Per feature: both means, their difference (%, and in pooled single-run seed sd)."""
    from calib.gap.features import ALL_FEATURES
    rows = {}
    for feat in ALL_FEATURES:
        a = [r[feat.name] for r in runs if feat.name in r]
        b = [r[feat.name] for r in refs if feat.name in r]
        if not a or not b:
            continue
        ma, mb = sum(a) / len(a), sum(b) / len(b)
        if not (math.isfinite(ma) and math.isfinite(mb)):
            continue
        sd = scatter.get(feat.name)
        rows[feat.name] = {"sleeping": ma, "whole_bed": mb, "diff_pct": 100 * (ma - mb) / mb if mb else None,
                           "seed_sd": sd, "diff_in_sd": (ma - mb) / sd if sd else None,
                           "within_scatter": bool(abs(ma - mb) <= sd) if sd else None}
    return rows


def summary() -> dict:
    from dem.util.files import write_text
    rd = _reduced_domain()
    rd_result = json.load(open(os.path.join(REPO, "studies", "reduced_domain", "results.json")))
    scatter = rd_result["pooled_seed_sd"]
    out = {"pooled_seed_sd": scatter, "runs": {}}
    for name in sorted(os.listdir(RUNS)) if os.path.isdir(RUNS) else []:
        variant = variant_of(name)
        seeds = sorted(d for d in os.listdir(os.path.join(RUNS, name))
                       if os.path.exists(os.path.join(RUNS, name, d, "summary.json")))
        if not seeds:
            continue
        runs = [_features(os.path.join(RUNS, name, d), variant) for d in seeds]
        if variant == "paper":
            ref_dirs = [PAPER_WHOLE]
        else:
            ref_dirs = [os.path.join(rd.RUNS, variant, d, "anchor") for d in seeds]
        refs = [_features(d, variant) for d in ref_dirs if os.path.exists(os.path.join(d, "summary.json"))]
        walls = [json.load(open(os.path.join(RUNS, name, d, "wall.json"))) for d in seeds]
        # the pooled sd is the quick depth's: at the paper scale no seed scatter is measured
        out["runs"][name] = {
            "seeds": seeds, "compare": _compare(runs, refs, {} if variant == "paper" else scatter),
            "awake_share_mean": [r["awake_share_mean"] for r in runs],
            "run_wall_s": [r["run_wall_s"] for r in runs], "whole_bed_run_wall_s": [r["run_wall_s"] for r in refs],
            "threads": [w["threads"] for w in walls], "finished_utc": [w["finished_utc"] for w in walls]}
    write_text(os.path.join(HERE, "results.json"), json.dumps(out, indent=2) + "\n")
    write_text(os.path.join(HERE, "tables.md"), markdown(out))
    return out


def markdown(result: dict) -> str:
    """Per run set: each feature's sleeping and whole-bed means and their difference."""
    from calib.gap.features import ALL_FEATURES
    names = list(result["runs"])
    lines = ["| feature | " + " | ".join(f"{n} ({len(result['runs'][n]['seeds'])} seeds)" for n in names) + " |",
             "|---|" + "---|" * len(names)]
    for feat in ALL_FEATURES:
        cells = []
        for n in names:
            row = result["runs"][n]["compare"].get(feat.name)
            if row is None:
                cells.append("")
                continue
            sd = f", {row['diff_in_sd']:+.1f} sd" if row["diff_in_sd"] is not None else ""
            cells.append(f"{row['sleeping']:.3g} vs {row['whole_bed']:.3g} ({row['diff_pct']:+.0f} %{sd})")
        lines.append(f"| {feat.name} ({feat.unit}) | " + " | ".join(cells) + " |")
    lines.append("| awake share (mean over the run) | " + " | ".join(
        ", ".join(f"{v:.2f}" for v in result["runs"][n]["awake_share_mean"]) for n in names) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description="sleeping far field study (issue 23)")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="sleeping runs of reduced-domain variants")
    r.add_argument("variants", nargs="+")
    r.add_argument("--margins", type=float, nargs="+", default=[0.03])
    r.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    r.add_argument("--speed", type=float, default=DEFAULT_SPEED, help="sleep speed (m/s)")
    r.add_argument("--threads", type=int, default=1)
    r.add_argument("--beds", default=None, help="folder of beds: BEDS/VARIANT/sSEED/bed.npz")
    p = sub.add_parser("paper", help="the seed's paper-scale run with a sleeping far field")
    p.add_argument("--bed", required=True)
    p.add_argument("--margin", type=float, default=0.05)
    p.add_argument("--speed", type=float, default=DEFAULT_SPEED, help="sleep speed (m/s)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--skin-factor", type=float, default=None, help="Verlet skin / largest radius (default 0.4)")
    sub.add_parser("summary", help="results.json and tables.md from the runs")
    args = ap.parse_args(argv)
    if getattr(args, "threads", 1) < 1:
        ap.error("--threads must be >= 1")
    if args.cmd == "run":
        rd = _reduced_domain()
        for v in args.variants:
            if v not in rd.VARIANTS:
                ap.error(f"variant must be one of {sorted(rd.VARIANTS)}, got {v!r}")
        for v in args.variants:
            for m in args.margins:
                for s in args.seeds:
                    run_variant(v, m, args.speed, s, args.threads, args.beds)
    elif args.cmd == "paper":
        run_paper(args.bed, args.margin, args.speed, args.threads, args.skin_factor)
    else:
        print(json.dumps(summary(), indent=2))


if __name__ == "__main__":
    main()

"""Flags of ``calib gap`` (diagnose), ``calib gap selfcheck`` and ``calib gap worker``."""
from __future__ import annotations

import json
import os
import sys

from calib.errors import MeasurementError


def add_arguments(p) -> None:
    p.add_argument("mode", nargs="?", default="diagnose", choices=["diagnose", "selfcheck", "worker"],
                   help="diagnose measured runs (default), check the diagnosis on data with a known "
                        "effect, or run the published runs of a shared storage")
    p.add_argument("--measured", nargs="+", metavar="RUN.csv", default=None,
                   help="measured repeats of the test (t_s, x_m, z_m, holding_N, perpendicular_N)")
    p.add_argument("--test", metavar="TEST", default=None,
                   help="test spec JSON or built-in name (paper, quick, micro, micro_wide); selfcheck default micro_wide")
    p.add_argument("--card", "--card-in", dest="card", metavar="CARD.json", default=None,
                   help="calibrated card (calib fit's output; default: the seed's Table 1)")
    p.add_argument("--holdout", nargs="+", metavar="RUN.csv", default=None,
                   help="measured repeats of a held-out condition (not used to fit)")
    p.add_argument("--holdout-test", metavar="TEST2", default=None,
                   help="test spec of the held-out runs (default: --test)")
    p.add_argument("--surface", metavar="AFTER.npy|.csv", default=None,
                   help="height map of the surface after the pass (m above the floor)")
    p.add_argument("--effects", metavar="NAME,...", default=None,
                   help="effects to consider (default: all of the library)")
    p.add_argument("--sim-seeds", type=int, default=None,
                   help="bed seeds of the baseline simulation (>= 1; default 2, selfcheck 3)")
    p.add_argument("--no-hopper-check", action="store_true",
                   help="do not run a hopper trial with the leading effect's fitted card")
    p.add_argument("--cases", type=int, default=12, help="selfcheck: number of cases (>= 1)")
    p.add_argument("--seed", type=int, default=0, help="selfcheck: seed of the drawn cases")
    p.add_argument("--repeats", type=int, default=5, help="selfcheck: measured repeats per case (>= 1)")
    p.add_argument("--fingerprint-seeds", type=int, default=1,
                   help="bed seeds each fingerprint is averaged over (<= --sim-seeds; selfcheck: all)")
    p.add_argument("--noise", type=float, default=0.03,
                   help="selfcheck: measurement noise, fraction of the largest force, in [0, 0.5]")
    p.add_argument("--holdout-depth", type=float, default=0.6, metavar="F",
                   help="selfcheck: the held-out condition's depth as a factor on the test's, in (0, 1.5] "
                        "(default 0.6)")
    p.add_argument("--holdout-drag-speed", type=float, default=1.0, metavar="F",
                   help="selfcheck: the held-out condition's drag speed as a factor on the test's, in "
                        "[0.25, 4] (default 1)")
    p.add_argument("--draw", choices=["detectable", "all"], default="detectable",
                   help="selfcheck: draw cases only on the effects (and sides) the test can show "
                        "at all (default), or on every effect")
    p.add_argument("--scan-noise", type=float, default=5e-4, metavar="M",
                   help="selfcheck: the measured data include a surface scan with this height noise "
                        "(m, in [0, 0.01]; default 0.0005)")
    p.add_argument("--no-surface", action="store_true",
                   help="selfcheck: measured data are forces only (no surface scan)")
    p.add_argument("--storage", metavar="URL", default=None,
                   help="optuna storage of the runs (shared with calibration workers; default "
                        "sqlite OUT/gap_runs.db)")
    p.add_argument("--jobs", type=int, default=1, help="runs simulated at once (processes)")
    p.add_argument("--threads", type=int, default=1, help="engine threads per run")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--out", metavar="DIR", default=None, help="output folder (required but for worker)")
    p.add_argument("--json", action="store_true", help="print the result JSON on stdout")


def _check(a) -> None:
    if a.sim_seeds is None:
        a.sim_seeds = 3 if a.mode == "selfcheck" else 2
    if a.repeats > 10:
        raise MeasurementError(f"--repeats must be in [1, 10], got {a.repeats}")
    for name, v, lo in (("--sim-seeds", a.sim_seeds, 1), ("--cases", a.cases, 1), ("--repeats", a.repeats, 1),
                        ("--jobs", a.jobs, 1), ("--threads", a.threads, 1)):
        if v < lo:
            raise MeasurementError(f"{name} must be >= {lo}, got {v}")
    if not 0 < a.holdout_depth <= 1.5:
        raise MeasurementError(f"--holdout-depth must be in (0, 1.5], got {a.holdout_depth}")
    if not 0.25 <= a.holdout_drag_speed <= 4:
        raise MeasurementError(f"--holdout-drag-speed must be in [0.25, 4], got {a.holdout_drag_speed}")
    if a.mode == "selfcheck" and a.holdout_depth == 1 and a.holdout_drag_speed == 1:
        raise MeasurementError("--holdout-depth and --holdout-drag-speed are both 1: the held-out "
                               "condition would be the test itself")
    if not 0 <= a.scan_noise <= 0.01:
        raise MeasurementError(f"--scan-noise must be in [0, 0.01] m, got {a.scan_noise}")
    if not 0 <= a.noise <= 0.5:
        raise MeasurementError(f"--noise must be in [0, 0.5], got {a.noise}")
    if a.mode != "worker" and not a.out:
        raise MeasurementError(f"calib gap {a.mode} needs --out DIR")
    if a.mode == "diagnose":
        if not a.measured:
            raise MeasurementError("calib gap needs --measured RUN.csv [RUN.csv ...]")
        if not a.test:
            raise MeasurementError("calib gap needs --test TEST.json (or a built-in name: paper, quick, micro, micro_wide)")
    if a.mode == "worker" and not a.storage:
        raise MeasurementError("calib gap worker needs --storage URL (the diagnosis' storage)")


def run(a) -> int:
    _check(a)
    try:
        from dem.io.card import load_card
        from dem.io.test_spec import check_card_classes, load_test_spec
        from calib.gap.effects import select
        card = load_card(a.card)
        effects = select(a.effects)
        test = load_test_spec(a.test or ("micro_wide" if a.mode == "selfcheck" else "micro")) if a.mode != "worker" else None
        if test is not None:
            check_card_classes(test, card)
        holdout_test = load_test_spec(a.holdout_test) if a.holdout_test else None
        if a.out:
            from dem.util.cli import writable_folder
            writable_folder(a.out, "--out")
    except ValueError as exc:
        if isinstance(exc, MeasurementError):
            raise
        raise MeasurementError(str(exc)) from None
    if a.mode == "worker":
        from calib.gap.command import open_store
        from calib.gap.runs import work
        store = open_store(a.storage, os.getcwd())   # beds beside a SQLite file, else ./gap_beds
        n = work(store, a.threads, not a.no_progress, log=lambda m: sys.stderr.write(m + "\n"))
        print(f"calib gap worker: {n} runs simulated; none left in the plan")
        return 0
    if a.mode == "selfcheck":
        from calib.gap.selfcheck import run_selfcheck
        out = run_selfcheck(a.cases, a.seed, a.out, test, card, effects, a.storage, a.repeats, a.noise,
                            sim_seeds=a.sim_seeds, jobs=a.jobs, threads=a.threads,
                            progress=not a.no_progress, draw=a.draw, holdout_depth=a.holdout_depth,
                            holdout_drag_speed=a.holdout_drag_speed,
                            scan_sd_m=None if a.no_surface else a.scan_noise)
        if a.json:
            print(json.dumps(out, indent=2))
        else:
            print(f"selfcheck: {len(out['cases'])} cases drawn on {', '.join(out['drawable_effects'] if out['draw'] == 'detectable' else out['effects'])}, "
                  f"first-ranked right in {100 * out['accuracy']:.0f} %, "
                  f"{out['flagged_indistinguishable']} flagged indistinguishable, mean held-out gap closed "
                  f"{100 * (out['mean_holdout_gap_closed'] or 0):.0f} %; {a.out}/selfcheck.json")
        return 0
    from calib.gap.command import run_gap
    for p in (a.measured or []) + (a.holdout or []):
        if not os.path.isfile(p):
            raise MeasurementError(f"measured run {p!r} does not exist")
    gap = run_gap(a.measured, test, card, a.out, holdout=a.holdout, holdout_test=holdout_test,
                  surface=a.surface, effects=effects, storage=a.storage, sim_seeds=a.sim_seeds,
                  fingerprint_seeds=a.fingerprint_seeds,
                  jobs=a.jobs, threads=a.threads, progress=not a.no_progress,
                  check_hopper=not a.no_hopper_check)
    if a.json:
        print(json.dumps(gap, indent=2))
    else:
        print(gap["ranking"]["statement"])
        print(f"written: {a.out}/gap.json, {a.out}/index.html")
    return 0

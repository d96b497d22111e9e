"""``calib gap``: the whole diagnosis from files to ``DIR/gap.json`` and ``DIR/index.html``."""
from __future__ import annotations

import math
import os
import time

from calib.gap import diagnose as dg
from calib.gap.measured import phase_bounds
from calib.gap.runs import RunStore, run_all
from dem.util.files import write_json
from dem.trials.replay import anchor_config_for

SCHEMA = "calib-gap-1"


def open_store(storage: str | None, out_dir: str) -> RunStore:
    """The run store: ``storage`` (an optuna storage URL or SQLite path; the calibration's, so
    workers share runs) or ``OUT/gap_runs.db``; beds beside a SQLite file, else ``OUT/beds``."""
    from calib.fit.storage import resolve_url, sqlite_path
    url = resolve_url(storage or os.path.join(out_dir, "gap_runs.db"))
    db = sqlite_path(url)
    beds = os.path.join(os.path.dirname(db), "gap_beds") if db else os.path.join(out_dir, "gap_beds")
    return RunStore(url, beds)


def _clean(obj):
    """JSON-safe copy: NaN/inf -> None."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def _statement(analysis: dict, skipped: dict) -> str:
    e = analysis["effects"]
    if not e:
        return "no effect could be fitted"
    first = e[0]
    s = (f"{first['name']} ranks first: at {first['magnitude']:.3g} {first['magnitude_unit']} it explains "
         f"{100 * first['score']:.0f} % of the squared gap (chi2 {analysis['ranked']['chi2_baseline']:.3g} -> "
         f"{first['chi2']:.3g} over {len(analysis['features_used'])} features)")
    if len(e) > 1:
        s += (f"; the second, {e[1]['name']}, explains {100 * e[1]['score']:.0f} % "
              f"(margin {analysis['ranked']['margin_chi2']:.3g} in chi2 units)")
    if analysis["indistinguishable"]:
        s += ("; INDISTINGUISHABLE on these data from " +
              ", ".join(d["effects"][1] for d in analysis["indistinguishable"]) + " (see 'indistinguishable')")
    if first["score"] < 0.3:
        s += "; no effect of the library explains most of the gap"
    if analysis["ranked"]["chi2_baseline"] < analysis["gap_threshold_chi2"]:
        s += (f"; the gap itself is within the scatter (chi2 {analysis['ranked']['chi2_baseline']:.3g} < "
              f"{analysis['gap_threshold_chi2']:.3g}, what noise alone exceeds once in a thousand): "
              "no effect is needed to explain it")
    blind = [d["name"] for d in analysis["detectability"] if not d["detectable"]]
    if blind:
        s += ("; this test cannot detect " + ", ".join(blind) +
              " anywhere in their design ranges (see 'detectability')")
    return s + "."


def run_gap(measured, test, card, out_dir, holdout=None, holdout_test=None, surface=None,
            effects=None, storage=None, sim_seeds=2, fingerprint_seeds=1, jobs=1, threads=1, progress=True,
            check_hopper=True, log=None) -> dict:
    """Run the diagnosis (module docstring of :mod:`calib.gap.diagnose`); write gap.json and
    index.html into ``out_dir``; return the gap dict."""
    log = log or (lambda m: None)
    t0 = time.perf_counter()
    os.makedirs(out_dir, exist_ok=True)
    if holdout and holdout_test is None:
        holdout_test = test
    warnings = []
    meas_list, frames, w, noise_sd = dg.measured_features(measured, test, surface)
    warnings += w
    hold_list = None
    if holdout:
        hold_list, _, w, _ = dg.measured_features(holdout, holdout_test)
        warnings += w
    cal = (card.data.get("provenance") or {}).get("calibration") or {}
    if not cal.get("targets"):
        warnings.append("the card has no hopper targets (not a card from calib fit): a fitted effect "
                        "cannot be checked against the hopper calibration")
    diag = dg.Diagnosis(card, test, effects, holdout_test if holdout else None, sim_seeds, fingerprint_seeds)
    store = open_store(storage, out_dir)
    before = set(store.results())
    results = run_all(store, diag.fingerprint_setups(), jobs, threads, progress, "gap fingerprints")
    results = dg.with_matched_noise(results, diag.fingerprint_setups(), noise_sd)
    analysis = dg.analyse(diag, results, meas_list, surface is not None, hold_list)
    verify = dg.verification_setups(diag, analysis)
    results.update(dg.with_matched_noise(run_all(store, verify, jobs, threads, progress, "gap verification"),
                                         verify, noise_sd))
    shrink = dg.shrink(diag, analysis, results)
    by_name = {e.name: e for e in diag.effects}
    first = analysis["effects"][0]
    hopper = {"checked": False, "reason": "not asked (--no-hopper-check)"}
    if check_hopper:
        hopper = dg.hopper_check(card, by_name[first["name"]], first["magnitude"])
    hopper["statement"] = _hopper_statement(first, hopper)
    feats = dg.feature_table(analysis["measured"], analysis["sd_used"], analysis["base"],
                             analysis["features_used"])
    for row in feats:
        row["sigma"] = analysis["sigma"][row["name"]]
    all_keys = [s.key() for s in diag.fingerprint_setups() + dg.verification_setups(diag, analysis)]
    gap = {
        "schema": SCHEMA, "test": test.name, "card": card.name,
        "holdout_test": holdout_test.name if holdout else None,
        "measured_files": [os.path.basename(p) for p in measured],
        "holdout_files": [os.path.basename(p) for p in holdout or []],
        "surface": os.path.basename(surface) if surface else None,
        "warnings": warnings, "assumptions": analysis["notes"],
        "sensor_noise_N": noise_sd,
        "features": feats,
        "effects": [{k: v for k, v in e.items() if k != "prediction"} | {"prediction": e["prediction"]}
                    for e in analysis["effects"]],
        "ranking": {"first": first["name"], "second": analysis["effects"][1]["name"] if len(analysis["effects"]) > 1 else None,
                    "margin_chi2": analysis["ranked"]["margin_chi2"],
                    "chi2_baseline": analysis["ranked"]["chi2_baseline"],
                    "chi2_scale": analysis["ranked"]["chi2_scale"],
                    "statement": _statement(analysis, diag.skipped)},
        "shrink": shrink, "best_pair": analysis["pair"] and {k: v for k, v in analysis["pair"].items() if k != "prediction"},
        "indistinguishable": analysis["indistinguishable"],
        "detectability": analysis["detectability"],
        "hopper": hopper, "skipped_effects": diag.skipped,
        "runs": {"count": len(set(all_keys)), "new": len(set(all_keys) - before),
                 "particles": sorted({results[k]["particles"] for k in all_keys}),
                 "wall_s": sum(results[k]["wall_s"] for k in set(all_keys)),
                 "storage": store.url.split("@")[-1]},
        "elapsed_s": time.perf_counter() - t0,
    }
    gap = _clean(gap)
    write_json(os.path.join(out_dir, "gap.json"), gap)
    from calib.gap.report import write_report
    first_key = diag.at([first["name"]], [first["magnitude"]], seed=0).key()
    write_report(out_dir, gap, frames, results[diag.base[0].key()]["series"],
                 results[first_key]["series"], phase_bounds(anchor_config_for(test)))
    return gap


def _hopper_statement(first, hopper) -> str:
    if not hopper.get("checked"):
        return f"hopper match not checked: {hopper.get('reason')}"
    if hopper["meets_targets"]:
        return (f"with {first['name']} at {first['magnitude']:.3g} {first['magnitude_unit']} the card still "
                f"meets its hopper targets (angle {hopper.get('angle_deg')})")
    return (f"{first['name']} at {first['magnitude']:.3g} {first['magnitude_unit']} closes the anchor gap but "
            f"BREAKS the hopper match (angle {hopper.get('angle_deg')}, flowed {hopper.get('flowed')}): it "
            f"is not an explanation unless the card is recalibrated with it")

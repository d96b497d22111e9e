"""``calib gap selfcheck``: the diagnosis run blind on data whose effect is known.

First the fingerprint runs, and a screen (:func:`screen`): the sides of effects whose weakest
case would not stand out of the bed's scatter at all (chi2 below what noise alone exceeds once in
a thousand) are not drawn with ``draw="detectable"`` (the default; "all" draws them too), and
are listed in the output. For each case (drawn from ``--seed``: the same seed gives the same
cases): an effect and a magnitude between 50 % and 100 % of the way from the baseline to the far
end of its design range (on either side of the baseline when it has two); the card is the given one with only the particle classes the test's layers use (the micro test:
the seed card's coarse class), so the time step follows those grains. The diagnosis uses
``sim_seeds`` (3) bed seeds for its baseline and for every fingerprint (averaged). "Measured"
data = ``repeats`` (5, as the seed's tests) simulated runs with the effect on, each on its own bed
(seeds 1000 + 10 case + repeat, never the diagnosis' own seeds 0, 1, 2), with white measurement
noise of ``noise_rel`` x the run's largest force added to every 200 Hz sample, and a surface
scan after the pass (the run's trench depth and mound height, m, with white noise of ``scan_sd_m``,
0.5 mm by default; None: forces only); a held-out condition
(the same test at ``holdout_depth`` x its depth, by default 0.6, and/or ``holdout_drag_speed`` x
its drag speed) made the same way on the same beds.
The diagnosis gets the baseline card only and the fitting condition's data, ranks the effects,
fits the first one's magnitude, and the gap it closes is measured on the held-out condition by a
run at that magnitude.

Output ``DIR/selfcheck.json``: ``cases`` (true effect and magnitude, first ranked, recovered
magnitude, held-out gap closed, indistinguishable flags), the confusion matrix, ``accuracy``
(share of cases whose first-ranked effect is the true one), the mean held-out gap closed (and
the mean share of the held-out gap beyond the noise closed, :func:`calib.gap.diagnose.excess_closed`).
"""
from __future__ import annotations

import json
import math
import os
import time

import numpy as np
import pandas as pd

from calib.gap import diagnose as dg
from calib.gap.command import _clean, open_store
from calib.gap.effects.base import RunSetup
from calib.gap.features import ALL_FEATURES, SURFACE_FEATURES, add_noise, force_features, sensor_noise
from calib.gap.measured import phase_bounds
from calib.gap.model import side_ends, toward
from calib.gap.runs import run_all
from dem.util.files import write_json
from dem.trials.replay import anchor_config_for


def draw_case(effects, card: dict, rng: np.random.Generator, allowed: dict | None = None) -> tuple:
    """(effect, magnitude) of one case (module docstring). ``allowed``: effect name -> the far
    design ends a case may lie towards (the detectable sides); None: every side of every effect."""
    if allowed is not None:
        effects = [e for e in effects if allowed.get(e.name)]
        if not effects:
            raise ValueError("no effect of the library is detectable on this test: nothing to draw")
    e = effects[int(rng.integers(len(effects)))]
    design = e.design(card)
    if e.discrete:
        return e, float(design[-1])
    ends = side_ends(e.baseline, design)
    if allowed is not None:
        ends = [d for d in ends if d in allowed[e.name]]
    end = ends[int(rng.integers(len(ends)))]
    return e, toward(e, end, float(rng.uniform(0.5, 1.0)))


def screen(diag, results: dict, repeats: int) -> tuple[dict, list]:
    """Which sides of which effects the test can show at all: a side is drawable when the
    effect's fingerprint half-way to the design end (the weakest case :func:`draw_case` makes)
    reaches :func:`calib.gap.model.detection_threshold`, with the uncertainty a diagnosis of
    ``repeats`` measured repeats would have (the simulation's own pooled scatter standing in for
    the measured one). The screen takes the fingerprint as measured, its seed noise included
    (``chi2``; ``chi2_debiased`` has the expected noise part removed, as ``calib gap``'s
    ``detectability``): it errs towards drawing an effect, and a case on an effect that is in
    truth invisible is left to the diagnosis to flag. Returns (effect name -> drawable ends,
    one row per side)."""
    from calib.gap import model
    names = [f.name for f in ALL_FEATURES]
    groups = dg.seed_groups(diag, results)
    base = model.stats(groups[0], names)[0]
    rel, _ = model.pooled_relative_sd(groups, names)
    feats = [n for n in names if math.isfinite(base[n]) and math.isfinite(rel[n])]
    sd = {n: rel[n] * abs(base[n]) for n in feats}
    sigma, _, _ = model.sigmas({n: base[n] for n in feats}, sd, repeats, sd, diag.fp_seeds, base)
    corr = model.pooled_correlation(groups, feats)
    thr = model.detection_threshold(len(feats))
    allowed, rows = {}, []
    for r in diag.responses(results):
        for end in side_ends(r.effect.baseline, r.m):
            m = end if r.effect.discrete else toward(r.effect, end, 0.5)
            debiased, noise = model.fingerprint_chi2(r, m, sigma, feats, corr)
            c = debiased + noise
            rows.append({"effect": r.effect.name, "end": end, "weakest_drawn": m, "chi2": c,
                         "noise_chi2": noise, "chi2_debiased": debiased,
                         "threshold_chi2": thr, "drawable": c >= thr})
            if c >= thr:
                allowed.setdefault(r.effect.name, []).append(end)
    return allowed, rows


def noisy_frame(series: dict, noise_rel: float, rng: np.random.Generator) -> pd.DataFrame:
    """A measured-like table from a stored 200 Hz series, with white noise of ``noise_rel`` x
    the run's largest force on both forces (in the air too, where the diagnosis reads it)."""
    peak = max(np.abs(series["holding_N"]).max(), np.abs(series["perpendicular_N"]).max(), 1e-9)
    return pd.DataFrame(add_noise(series, noise_rel * float(peak), rng))


def _magnitude_error(e, true_m: float, got: float) -> float:
    """|recovered - true| / |true - baseline| (in log m for log effects): 0 = exact, 1 = as far
    off as no effect at all."""
    if e.scale == "log":
        return abs(math.log(got) - math.log(true_m)) / max(abs(math.log(true_m) - math.log(e.baseline)), 1e-12)
    return abs(got - true_m) / max(abs(true_m - e.baseline), 1e-12)


def card_for_test(card, test):
    """The card with only the particle classes the test's layers use (its time step then
    follows those grains, not a finer class the bed does not hold)."""
    from dem.io.card import card_from_dict
    used = {layer["class"] for layer in test.data.get("layers") or []} or {card.classes[0].name}
    d = json.loads(json.dumps(card.data))
    d["classes"] = [c for c in d["classes"] if c["name"] in used]
    d["name"] = (card.name + "-" + "-".join(sorted(used)))[:80]
    return card_from_dict(d)


def with_scan(features: dict, run_features: dict, scan_sd_m: float, rng: np.random.Generator) -> dict:
    """The measured features plus the surface ones of the run (trench depth, mound height, m),
    each with white scan noise of ``scan_sd_m``."""
    out = dict(features)
    for f in SURFACE_FEATURES:
        out[f.name] = float(run_features[f.name] + scan_sd_m * rng.standard_normal())
    return out


def holdout_condition(test, depth: float, drag_speed: float):
    """The test at ``depth`` x its depth and ``drag_speed`` x its drag speed (factors; at least
    one not 1)."""
    motion = {"depth_m": depth * test.motion["depth_m"]} if depth != 1.0 else {}
    if drag_speed != 1.0:
        motion["drag_speed_m_s"] = drag_speed * test.motion["drag_speed_m_s"]
    if not motion:
        raise ValueError("the held-out condition must differ from the test: give a holdout depth or "
                         "drag speed factor other than 1")
    return test.with_motion(**motion)


def summary(rows: list[dict], names: list[str]) -> dict:
    """The self-check's figures over its cases: accuracy (all, unflagged), flags, held-out
    shares closed, magnitude error, confusion matrix (true effect -> first ranked -> count)."""
    right = [r for r in rows if r["true_effect"] == r["first_ranked"]]
    unflagged = [r for r in rows if not r["indistinguishable_from"]]
    closed = [r["holdout_gap_closed"] for r in rows if r["holdout_gap_closed"] is not None]
    excess = [r["holdout_excess_closed"] for r in rows if r["holdout_excess_closed"] is not None]
    return {
        "accuracy": len(right) / len(rows) if rows else None,
        "accuracy_unflagged": (sum(1 for r in unflagged if r["true_effect"] == r["first_ranked"]) /
                               len(unflagged)) if unflagged else None,
        "flagged_indistinguishable": len(rows) - len(unflagged),
        "flagged_and_true_in_set": sum(1 for r in rows if r["indistinguishable_from"] and
                                       (r["true_effect"] == r["first_ranked"] or
                                        r["true_effect"] in r["indistinguishable_from"])),
        "mean_holdout_gap_closed": float(np.mean(closed)) if closed else None,
        "mean_holdout_excess_closed": float(np.mean(excess)) if excess else None,
        "holdout_gap_within_noise": sum(1 for r in rows if r["holdout_excess_closed"] is None),
        "median_magnitude_error": float(np.median([r["magnitude_error"] for r in right])) if right else None,
        "confusion": {t: {p: sum(1 for r in rows if r["true_effect"] == t and r["first_ranked"] == p)
                          for p in names} for t in names},
    }


def run_selfcheck(cases: int, seed: int, out_dir: str, test, card, effects, storage=None,
                  repeats: int = 5, noise_rel: float = 0.03, holdout_depth: float = 0.6,
                  sim_seeds: int = 3, jobs: int = 1, threads: int = 1, progress: bool = True,
                  draw: str = "detectable", scan_sd_m: float | None = 5e-4,
                  holdout_drag_speed: float = 1.0) -> dict:
    """``holdout_depth``, ``holdout_drag_speed``: factors on the test's depth and drag speed that
    make the held-out condition. ``draw``: "detectable" (cases only on the sides of effects that :func:`screen` finds the
    test can show) or "all"; ``scan_sd_m``: the "measured" data include a surface scan with this
    height noise (m), None: forces only."""
    if draw not in ("detectable", "all"):
        raise ValueError(f"draw must be 'detectable' or 'all', got {draw!r}")
    t0 = time.perf_counter()
    card = card_for_test(card, test)
    holdout_test = holdout_condition(test, holdout_depth, holdout_drag_speed)
    diag = dg.Diagnosis(card, test, effects, holdout_test, sim_seeds=sim_seeds, fingerprint_seeds=sim_seeds)
    usable = [e for e in diag.effects if e.name not in diag.skipped]
    store = open_store(storage, out_dir)
    fp = run_all(store, diag.fingerprint_setups(), jobs, threads, progress, "selfcheck fingerprints")
    allowed, screened = screen(diag, fp, repeats)
    rng = np.random.default_rng(seed)
    drawn = [draw_case(usable, card.data, rng, allowed if draw == "detectable" else None)
             for _ in range(cases)]
    measured_setups = []
    for i, (e, m) in enumerate(drawn):
        reps = [e.apply(RunSetup(card=card.data, test=test.data, seed=1000 + 10 * i + r), m)
                for r in range(repeats)]
        hold = [e.apply(RunSetup(card=card.data, test=holdout_test.data, seed=1000 + 10 * i + r), m)
                for r in range(repeats)]
        measured_setups.append((reps, hold))
    everything = diag.fingerprint_setups() + [s for reps, h in measured_setups for s in reps + h]
    results = run_all(store, everything, jobs, threads, progress, "selfcheck runs")
    bounds, hbounds = phase_bounds(anchor_config_for(test)), phase_bounds(anchor_config_for(holdout_test))
    analyses, matched = [], []
    cfg = anchor_config_for(test)
    for i, (reps, hold) in enumerate(measured_setups):
        nrng = np.random.default_rng([seed, i])
        frames = [noisy_frame(results[s.key()]["series"], noise_rel, nrng) for s in reps]
        meas = [force_features(f, bounds) for f in frames]
        hmeas = [force_features(noisy_frame(results[s.key()]["series"], noise_rel, nrng), hbounds) for s in hold]
        if scan_sd_m is not None:
            srng = np.random.default_rng([seed, i, 1])
            meas = [with_scan(d, results[s.key()]["features"], scan_sd_m, srng) for d, s in zip(meas, reps)]
            hmeas = [with_scan(d, results[s.key()]["features"], scan_sd_m, srng) for d, s in zip(hmeas, hold)]
        noise_sd = sensor_noise(frames, bounds, cfg)          # as the diagnosis of real data does
        case_results = dg.with_matched_noise(results, diag.fingerprint_setups(), noise_sd)
        analyses.append(dg.analyse(diag, case_results, meas, scan_sd_m is not None, hmeas))
        matched.append((noise_sd, case_results))
    verify = [s for a in analyses for s in dg.verification_setups(diag, a, pair=False)]
    results.update(run_all(store, verify, jobs, threads, progress, "selfcheck verification"))
    rows = []
    for (e, m), a, (noise_sd, case_results) in zip(drawn, analyses, matched):
        first = a["effects"][0]
        mine = dg.verification_setups(diag, a, pair=False)
        case_results = {**case_results, **dg.with_matched_noise({s.key(): results[s.key()] for s in mine},
                                                                 mine, noise_sd)}
        sh = dg.shrink(diag, a, case_results, pair=False)["first"]
        tied = [d["effects"][1] for d in a["indistinguishable"]]
        seen = next((d["detectable"] for d in a["detectability"] if d["name"] == e.name), None)
        verdict = ("right" if first["name"] == e.name else "wrong") + \
            (f", flagged indistinguishable from {', '.join(tied)}" if tied else "")
        rows.append({"true_effect": e.name, "true_magnitude": m, "first_ranked": first["name"],
                     "recovered_magnitude": first["magnitude"], "magnitude_unit": e.unit,
                     "magnitude_error": _magnitude_error(e, m, first["magnitude"]) if first["name"] == e.name else None,
                     "score": first["score"], "margin_chi2": a["ranked"]["margin_chi2"],
                     "indistinguishable_from": tied, "verdict": verdict,
                     "true_effect_detectable": seen, "gap_chi2": a["ranked"]["chi2_baseline"],
                     "fit_gap_closed": sh["fit_gap_closed"], "holdout_gap_closed": sh.get("holdout_gap_closed"),
                     "fit_excess_closed": sh["fit_excess_closed"],
                     "holdout_excess_closed": sh.get("holdout_excess_closed"),
                     "ranking": [f["name"] for f in a["effects"]]})
    names = [e.name for e in usable]
    out = {"schema": "calib-gap-selfcheck-1", "seed": seed, "test": test.name, "holdout_test": holdout_test.name,
           "card": card.name, "repeats": repeats, "noise_rel": noise_rel, "effects": names,
           "draw": draw, "scan_sd_m": scan_sd_m, "screen": screened,
           "drawable_effects": sorted(allowed),
           "skipped_effects": diag.skipped, "cases": rows, **summary(rows, names),
           "runs": {"count": len({s.key() for s in everything + verify}),
                    "wall_s": sum(results[k]["wall_s"] for k in {s.key() for s in everything + verify}),
                    "particles": sorted({results[s.key()]["particles"] for s in everything})},
           "elapsed_s": time.perf_counter() - t0}
    out = _clean(out)
    write_json(os.path.join(out_dir, "selfcheck.json"), out)
    return out

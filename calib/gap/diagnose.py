"""``calib gap``: compare measured anchor forces with the simulation of the same test, find
which effect of the library explains the gap, fit its magnitude, check it on held-out data.

Runs it makes (each a bed fill when new, plus an anchor run of the test spec, cached in the
storage, :mod:`calib.gap.runs`): the baseline card on ``sim_seeds`` bed seeds; every effect at
its design magnitudes (seed 0; effects that need another bed fill one); the baseline on the
held-out test; then, to measure the shrink rather than predict it, the leading effect at its
fitted magnitude on the test and the held-out test, and the best pair likewise. With the card's
hopper targets (a card from ``calib fit``), a hopper trial checks the leading effect's fitted
card still meets them (effects that change the hopper only).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd

from calib.gap import model
from calib.gap.effects import select
from calib.gap.effects.base import RunSetup
from calib.gap.features import (ALL_FEATURES, BY_NAME, FORCE_FEATURES, add_noise, force_features, resample,
                                sensor_noise, surface_features)
from calib.gap.measured import GapInputError, load_measured, phase_bounds, read_surface
from dem.trials.replay import anchor_config_for


def measured_features(paths, test, surface=None) -> tuple[list[dict], list, list[str], float]:
    """Features of each measured repeat on 200 Hz interval means (+ the surface map's, with the
    first repeat), the frames, warnings, and the sensor noise (N, :func:`features.sensor_noise`)."""
    cfg = anchor_config_for(test)
    frames, warnings = load_measured(paths, cfg)
    bounds = phase_bounds(cfg)
    feats = [force_features(pd.DataFrame(resample(f)), bounds) for f in frames]
    noise = sensor_noise(frames, bounds, cfg)
    if surface is not None:
        hm, x, y = read_surface(surface, test)
        s = surface_features(hm, x, y, test)
        feats[0].update(s)          # one map: its scatter is assumed, not read from copies
    return feats, frames, warnings, noise


def with_matched_noise(results: dict, setups: list, noise_sd: float) -> dict:
    """``results`` with the force features of ``setups``' runs computed again from their 200 Hz
    series with white noise of ``noise_sd`` (N) added (seeded by the run's key), so simulated
    peaks carry the same noise as measured ones; surface features are kept."""
    if noise_sd <= 0:
        return results
    from dem.io.test_spec import test_spec_from_dict
    out = dict(results)
    bounds_of = {}
    for s in setups:
        k = s.key()
        if k not in results:
            continue
        tk = json.dumps(s.test, sort_keys=True)
        if tk not in bounds_of:
            bounds_of[tk] = phase_bounds(anchor_config_for(test_spec_from_dict(s.test)))
        rng = np.random.default_rng(int(k[:12], 16))
        f = force_features(pd.DataFrame(add_noise(results[k]["series"], noise_sd, rng)), bounds_of[tk])
        out[k] = {**results[k], "features": {**results[k]["features"], **f}}
    return out


def _used_features(measured: dict, base: dict, surface: bool) -> list[str]:
    names = [f.name for f in FORCE_FEATURES] + (["trench_depth_m", "mound_height_m"] if surface else [])
    return [n for n in names if math.isfinite(measured.get(n, float("nan")))
            and math.isfinite(base.get(n, float("nan")))]


def feature_table(measured, sd_used, base, feats) -> list[dict]:
    rows = []
    for n in feats:
        f = BY_NAME[n]
        m, s, b = measured[n], sd_used[n], base[n]
        rows.append({"name": n, "phase": f.phase, "unit": f.unit, "measured": m, "measured_sd": s,
                     "simulated": b, "ratio": m / b if b else float("nan"),
                     "z": (m - b) / s if s > 0 else float("nan")})
    return rows


def excess_closed(rows: list[dict]) -> float | None:
    """Share of the gap beyond the noise that is closed: 1 - sqrt(max(ms_after - 1, 0) /
    (ms_before - 1)), ms = mean z^2 over the features (1 is what noise alone gives when sigma is
    right, so a perfect model cannot take ms below ~1 and :func:`shrink_rows`' share cannot
    reach 100 % on a gap of a few sigma). None when the gap before is within the noise."""
    if not rows:
        return None
    msb = float(np.mean([r["z_before"] ** 2 for r in rows]))
    msa = float(np.mean([r["z_after"] ** 2 for r in rows]))
    if not (math.isfinite(msb) and math.isfinite(msa)) or msb <= 1.0:
        return None
    return 1.0 - math.sqrt(max(msa - 1.0, 0.0) / (msb - 1.0))


def shrink_rows(measured, sigma, before, after, feats) -> tuple[list[dict], float]:
    """Per feature the gap (measured - simulated) before and after, and the share closed:
    1 - rms(z after) / rms(z before) (z = gap / sigma)."""
    rows, zb, za = [], [], []
    for n in feats:
        gb, ga = measured[n] - before[n], measured[n] - after[n]
        rows.append({"name": n, "gap_before": gb, "gap_after": ga, "z_before": gb / sigma[n],
                     "z_after": ga / sigma[n]})
        zb.append(gb / sigma[n])
        za.append(ga / sigma[n])
    rb = float(np.sqrt(np.mean(np.square(zb)))) if zb else float("nan")
    ra = float(np.sqrt(np.mean(np.square(za)))) if za else float("nan")
    return rows, (1.0 - ra / rb) if rb > 0 else float("nan")


class Diagnosis:
    """Set-ups, runs and analysis of one ``calib gap`` (see the module docstring)."""

    def __init__(self, card, test, effects=None, holdout_test=None, sim_seeds: int = 2,
                 fingerprint_seeds: int = 1):
        self.card, self.test, self.holdout_test = card, test, holdout_test
        self.effects = effects if effects is not None else select(None)
        self.sim_seeds = int(sim_seeds)
        self.fp_seeds = min(int(fingerprint_seeds), self.sim_seeds)
        self.base = [RunSetup(card=card.data, test=test.data, seed=s) for s in range(self.sim_seeds)]
        self.skipped = {}
        self.designs = {}     # effect name -> [[set-up per fingerprint seed] per design magnitude]
        for e in self.effects:
            why = e.applicable(self.base[0])
            if why:
                self.skipped[e.name] = why
                continue
            self.designs[e.name] = [[e.apply(b, m) for b in self.base[:self.fp_seeds]]
                                    for m in e.design(card.data)]
        self.holdout_base = [RunSetup(card=card.data, test=holdout_test.data, seed=s)
                             for s in range(self.fp_seeds)] if holdout_test else []

    def fingerprint_setups(self) -> list[RunSetup]:
        out = list(self.base) + [s for v in self.designs.values() for seeds in v for s in seeds]
        return out + self.holdout_base

    def responses(self, results) -> list:
        """Each effect's response: features averaged over the fingerprint seeds, at the
        baseline (the same seeds' baseline runs) and at each design magnitude, with the variance
        of each mean paired change (effect run minus baseline run on the same seed) when two or
        more seeds give one."""
        from calib.gap.model import stats
        names = list(results[self.base[0].key()]["features"])
        base_runs = [results[b.key()]["features"] for b in self.base[:self.fp_seeds]]
        base = stats(base_runs, names)[0]
        out = []
        for e in self.effects:
            if e.name in self.skipped:
                continue
            pts, noise = [(e.baseline, base)], {}
            for m, seeds in zip(e.design(self.card.data), self.designs[e.name]):
                runs = [results[s.key()]["features"] for s in seeds]
                pts.append((m, stats(runs, names)[0]))
                if len(runs) > 1:
                    diffs = [{n: r[n] - b[n] for n in names} for r, b in zip(runs, base_runs)]
                    sd = stats(diffs, names)[1]
                    noise[float(m)] = {n: sd[n] ** 2 / len(runs) for n in names}
            out.append(model.Response(e, pts, noise))
        return out

    def at(self, names, magnitudes, test=None, seed: int = 0) -> RunSetup:
        """The set-up with effects ``names`` at ``magnitudes`` on bed ``seed``, on ``test``."""
        setup = RunSetup(card=self.card.data, test=(test or self.test).data, seed=seed)
        by_name = {e.name: e for e in self.effects}
        for n, m in zip(names, magnitudes):
            setup = by_name[n].apply(setup, m)
        return setup


def seed_groups(diag: Diagnosis, results: dict) -> list[list[dict]]:
    """Feature dicts of the runs that differ by bed seed only: the baseline's, then each design
    magnitude's of each effect (what the pooled scatter and correlation are taken over)."""
    return [[results[s.key()]["features"] for s in diag.base]] + \
        [[results[s.key()]["features"] for s in seeds] for v in diag.designs.values() for seeds in v]


def analyse(diag: Diagnosis, results: dict, measured_list: list[dict], surface: bool,
            holdout_list: list[dict] | None = None) -> dict:
    """Rank the effects on the measured features (no runs): the gap.json parts that do not need
    the verification runs, and what those runs must be (``verify``)."""
    names = [f.name for f in ALL_FEATURES]
    measured, sd_meas = model.stats(measured_list, names)
    base = model.stats([results[s.key()]["features"] for s in diag.base], names)[0]
    groups = seed_groups(diag, results)
    rel, dof = model.pooled_relative_sd(groups, names)
    sd_sim = {n: rel[n] * abs(base[n]) for n in names}
    feats = _used_features(measured, base, surface)
    if not feats:
        raise GapInputError("no feature could be computed from both the measured and the simulated runs")
    n_meas = {f: sum(1 for d in measured_list if math.isfinite(d.get(f, float("nan")))) for f in feats}
    sigma, sd_used, notes = model.sigmas({f: measured[f] for f in feats}, sd_meas, n_meas,
                                         sd_sim, diag.fp_seeds, base)
    corr = model.pooled_correlation(groups, feats)
    if corr is None:
        notes.append("too few simulated runs for the features' noise correlation: chi2 treats them as independent")
    responses = diag.responses(results)
    ranked = model.rank(responses, measured, base, sigma, feats, corr)
    pair = model.best_pair(responses, ranked, measured, base, sigma, feats, corr=corr)
    # uncertainty of every feature the runs give (measured or not), for separating measurements
    sigma_any = dict(sigma)
    for n in names:
        if n not in sigma_any and math.isfinite(base.get(n, float("nan"))):
            s = sd_sim.get(n, float("nan"))
            sigma_any[n] = max(s if math.isfinite(s) else model.ASSUMED_REL_SD * abs(base[n]), 1e-9)
    detect = [model.detectability(r, sigma, feats, corr) for r in responses]
    if diag.fp_seeds < 2:
        notes.append("one fingerprint seed: 'detectability' takes each fingerprint from the one pair of runs that "
                     "measured it, and that pair's seed-to-seed noise can make an effect look "
                     "detectable (--fingerprint-seeds 3 gives a screen to trust)")
    by_name = {r.effect.name: r for r in responses}
    fits = {f["name"]: f for f in ranked["fits"]}
    first = ranked["fits"][0]
    indist = []
    for other in ranked["tied_with_first"]:
        sep = model.separating_feature(by_name[first["name"]], first["magnitude"], by_name[other],
                                       fits[other]["magnitude"], sigma_any, names)
        indist.append({"effects": [first["name"], other],
                       "delta_chi2": fits[other]["chi2"] - first["chi2"],
                       "separate_by": _separation_advice(sep, feats)})
    effects = [{"name": f["name"], "rank": f["rank"], "score": f["score"], "chi2": f["chi2"],
                "magnitude": f["magnitude"], "magnitude_unit": f["unit"], "explains": f["explains"],
                "prediction": f["prediction"]} for f in ranked["fits"]]
    return {"measured": measured, "sd_used": sd_used, "sigma": sigma, "base": base, "sd_sim": sd_sim,
            "sd_sim_rel": rel, "sd_sim_dof": dof, "correlation": None if corr is None else corr.tolist(),
            "features_used": feats, "notes": notes, "ranked": ranked, "pair": pair,
            "effects": effects, "indistinguishable": indist, "detectability": detect,
            "gap_threshold_chi2": model.detection_threshold(len(feats)),
            "holdout_measured": model.stats(holdout_list, names) if holdout_list else None,
            "holdout_n": len(holdout_list or [])}


def _separation_advice(sep: dict | None, measured_feats: list[str]) -> dict:
    if sep is None or sep["separation_sigma"] < 2.0:
        return {"feature": None, "advice": "no feature of these runs separates them by 2 sigma; "
                "a test at another depth, speed or orientation may (--holdout-test)"}
    f = BY_NAME[sep["feature"]]
    how = ("measure the surface after the pass (--surface)" if f.phase == "surface" and
           sep["feature"] not in measured_feats else f"compare {f.name} more precisely (more repeats)")
    return {"feature": f.name, "phase": f.phase, "unit": f.unit,
            "predicted_change": sep["delta_a"], "predicted_change_other": sep["delta_b"],
            "separation_sigma": sep["separation_sigma"], "advice": how}


def verification_setups(diag: Diagnosis, analysis: dict, pair: bool = True) -> list[RunSetup]:
    """The runs that measure the shrink: the leading effect (and the best pair) at their fitted
    magnitudes on the test and, when given, the held-out test."""
    first = analysis["effects"][0]
    entries = [([first["name"]], [first["magnitude"]])]
    if pair and analysis["pair"] is not None:
        entries.append((analysis["pair"]["effects"], analysis["pair"]["magnitudes"]))
    out = []
    for names, mags in entries:
        for seed in range(diag.fp_seeds):
            out.append(diag.at(names, mags, seed=seed))
            if diag.holdout_test is not None:
                out.append(diag.at(names, mags, diag.holdout_test, seed))
    return out


def _mean_features(results, setups) -> dict:
    names = list(results[setups[0].key()]["features"])
    return model.stats([results[s.key()]["features"] for s in setups], names)[0]


def shrink(diag: Diagnosis, analysis: dict, results: dict, pair: bool = True) -> dict:
    """Each feature's gap before and after the leading effect (and the best pair) is added at
    its fitted magnitude, from the verification runs, on the fitting and held-out data."""
    feats, measured, sigma = analysis["features_used"], analysis["measured"], analysis["sigma"]
    first = analysis["effects"][0]
    out = {}
    entries = [("first", [first["name"]], [first["magnitude"]])]
    if pair and analysis["pair"] is not None:
        entries.append(("pair", analysis["pair"]["effects"], analysis["pair"]["magnitudes"]))
    seeds = range(diag.fp_seeds)
    base = _mean_features(results, diag.base[:diag.fp_seeds])
    for label, names, mags in entries:
        after = _mean_features(results, [diag.at(names, mags, seed=k) for k in seeds])
        rows, closed = shrink_rows(measured, sigma, base, after, feats)
        item = {"effects": names, "magnitudes": mags, "fit": rows, "fit_gap_closed": closed,
                "fit_excess_closed": excess_closed(rows),
                "predicted_fit_gap_closed": shrink_rows(
                    measured, sigma, analysis["base"],
                    (analysis["pair"]["prediction"] if label == "pair" else first["prediction"]), feats)[1]}
        if diag.holdout_test is not None and analysis["holdout_measured"] is not None:
            hm, hsd = analysis["holdout_measured"]
            hbase = _mean_features(results, diag.holdout_base)
            hfeats = [f for f in feats if math.isfinite(hm.get(f, float("nan")))
                      and math.isfinite(hbase.get(f, float("nan")))]
            hsig, _, _ = model.sigmas({f: hm[f] for f in hfeats}, hsd, analysis["holdout_n"],
                                      {f: analysis["sd_sim_rel"][f] * abs(hbase[f]) for f in hfeats},
                                      diag.fp_seeds, hbase)
            hafter = _mean_features(results, [diag.at(names, mags, diag.holdout_test, k) for k in seeds])
            hrows, hclosed = shrink_rows(hm, hsig, hbase, hafter, hfeats)
            item.update(holdout=hrows, holdout_gap_closed=hclosed, holdout_excess_closed=excess_closed(hrows))
        out[label] = item
    return out


def hopper_check(card, effect, magnitude: float) -> dict:
    """Whether the card with ``effect`` at ``magnitude`` still meets the card's hopper targets
    (``provenance.calibration`` of a card from ``calib fit``); {"checked": False, ...} otherwise."""
    cal = (card.data.get("provenance") or {}).get("calibration") or {}
    if not effect.changes_hopper:
        return {"checked": False, "reason": f"{effect.name} does not change a hopper trial"}
    if not cal.get("targets"):
        return {"checked": False, "reason": "the card has no hopper targets (not a card from calib "
                "fit): the hopper match could not be checked"}
    from dem.io.card import card_from_dict
    from calib.fit.objective import score
    from calib.fit.targets import TargetSet
    from calib.fit.trial import SimConfig, simulate
    setup = effect.apply(RunSetup(card=card.data, test={}, seed=0), magnitude)
    targets = TargetSet.from_dict(cal["targets"])
    rec = simulate(card_from_dict(setup.card), targets, SimConfig(scale=cal.get("scale", "quick"), repeats=1))
    rec = score(rec, targets)
    return {"checked": True, "meets_targets": bool(rec.get("meets_targets")),
            "angle_deg": rec.get("angle_deg"), "flowed": rec.get("flowed"),
            "targets": cal["targets"], "scale": cal.get("scale")}

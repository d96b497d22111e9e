"""Fingerprints, ranking and magnitude fits of the gap diagnosis (pure arithmetic, no runs).

Notation: for a feature f, ``measured[f]`` is the mean over measured repeats and ``sd_meas[f]``
their sample standard deviation (one repeat: ``ASSUMED_REL_SD`` x |measured|, stated in the
output). The simulation's baseline ``base[f]`` is the mean over its seeds; its scatter
``sd_sim[f]`` (one seed everywhere: taken equal to the measured scatter). ``sd_sim`` is pooled over every group of runs that differ by bed seed only (the baseline's
and each fingerprint's, :func:`pooled_relative_sd`, as a fraction of the feature), so that two or
three seeds per group still give a usable estimate. The uncertainty of a gap is
``sigma[f] = sqrt(sd_meas^2 / n_meas + sd_sim^2 / n_pred)`` (n_pred: seeds a prediction averages),
floored at 2 % of the larger of |measured| and |simulated| and at a resolution floor per
unit (``UNIT_FLOOR``).

An effect's fingerprint is its response curve: for each design magnitude m_k (and the baseline
m_0), the change ``delta_f(m_k) = run_f(m_k) - run_f(m_0)`` of every feature against the
baseline run on the same bed seed (common random numbers: the difference carries less of the
seed's chaos than the runs themselves). Between design points the response is interpolated
linearly in m (or in log m for a "log" effect); no fit goes beyond the design points.

Ranking: each effect's magnitude is fitted by minimising chi2(m) = z' C^-1 z on a fine grid,
z_f = (measured_f - base_f - delta_f(m)) / sigma_f and C the correlation of the features'
seed-to-seed scatter (:func:`pooled_correlation`; the identity when there are too few runs); effects are ranked by chi2 at their best magnitude;
``score`` = 1 - chi2(best) / chi2(baseline), the share of the squared gap the effect explains.
Two effects are indistinguishable when their chi2 differ by less than ``DISTINCT_CHI2`` (4, about
two standard deviations) after scaling by the leading effect's reduced chi2 (when above 1: a
fingerprint model that leaves more than noise makes small differences meaningless).
"""
from __future__ import annotations

import itertools
import math

import numpy as np

from calib.gap.features import BY_NAME

ASSUMED_REL_SD = 0.15
#: resolution floors of sigma by unit (a load cell's ~1 mN, a surface scan's 0.1 mm): a feature
#: that is ~0 in both the data and the simulation must not get a vanishing uncertainty
UNIT_FLOOR = {"N": 1e-3, "J": 1e-5, "N/m": 0.05, "m": 1e-4}
DISTINCT_CHI2 = 4.0
#: an effect is detectable on a test when the gap it makes alone reaches the chi2 that pure
#: noise exceeds with this probability (chi2 distribution, one degree of freedom per feature)
DETECT_P = 1e-3
FLOOR_REL = 0.02
GRID = 121


def stats(values: list[dict], names: list[str]) -> tuple[dict, dict]:
    """(mean, sample sd) per feature over a list of feature dicts; sd NaN for one value."""
    mean, sd = {}, {}
    for n in names:
        v = np.array([d[n] for d in values if d.get(n) is not None and math.isfinite(d[n])], float)
        mean[n] = float(v.mean()) if v.size else float("nan")
        sd[n] = float(v.std(ddof=1)) if v.size > 1 else float("nan")
    return mean, sd


def pooled_relative_sd(groups: list[list[dict]], names: list[str]) -> tuple[dict, int]:
    """Seed-to-seed scatter of the simulation as a fraction of each feature's mean, pooled over
    groups of runs that differ by bed seed only (the baseline's and each fingerprint's):
    sqrt(sum (n_g - 1) s_g^2 / sum (n_g - 1)) with s_g = sd_g / |mean_g|; (dict, degrees of freedom)."""
    out, dof = {}, 0
    for n in names:
        num, den = 0.0, 0
        for g in groups:
            v = np.array([d[n] for d in g if d.get(n) is not None and math.isfinite(d[n])], float)
            if v.size > 1 and abs(v.mean()) > 0:
                num += (v.size - 1) * (v.std(ddof=1) / abs(v.mean())) ** 2
                den += v.size - 1
        out[n] = math.sqrt(num / den) if den else float("nan")
        dof = max(dof, den)
    return out, dof


def sigmas(measured: dict, sd_meas: dict, n_meas: int, sd_sim: dict, n_pred: int = 1,
           base: dict | None = None) -> tuple[dict, dict, list]:
    """(sigma per feature, measured sd used, notes on what was assumed). ``sd_sim`` is one
    run's seed-to-seed scatter; the prediction is a mean over ``n_pred`` seeds."""
    notes = []
    sd_used, sig = {}, {}
    for f, m in measured.items():
        s = sd_meas.get(f, float("nan"))
        if not math.isfinite(s):
            s = ASSUMED_REL_SD * max(abs(m), abs(base.get(f, 0.0)) if base else 0.0)
        sd_used[f] = s
        ss = sd_sim.get(f, float("nan"))
        if not math.isfinite(ss):
            ss = s
        floor = max(FLOOR_REL * max(abs(m), abs(base.get(f, 0.0)) if base else 0.0),
                    UNIT_FLOOR.get(BY_NAME[f].unit, 0.0) if f in BY_NAME else 0.0)
        n = n_meas.get(f, 1) if isinstance(n_meas, dict) else n_meas
        sig[f] = max(math.sqrt(s * s / max(n, 1) + ss * ss / max(n_pred, 1)), floor, 1e-12)
    single = [f for f in measured if (n_meas.get(f, 1) if isinstance(n_meas, dict) else n_meas) < 2]
    if single:
        notes.append(f"one measured value of {', '.join(single)}: its scatter is assumed to be "
                     f"{ASSUMED_REL_SD:.0%} of the feature (z = gap / that)")
    if not any(math.isfinite(v) for v in sd_sim.values()):
        notes.append("one simulated seed: the simulation's scatter is taken equal to the measured one")
    return sig, sd_used, notes


class Response:
    """An effect's fingerprint: features at the baseline and design magnitudes (same seed)."""

    def __init__(self, effect, points: list[tuple[float, dict]], noise: dict | None = None):
        """``noise``: design magnitude -> {feature: variance of the mean paired change}, from the
        per-seed changes (run with the effect minus the baseline run on the same seed) when a
        fingerprint averages two or more seeds; None: unknown."""
        self.effect = effect
        self.points = sorted(points, key=lambda p: p[0])
        self.m = np.array([p[0] for p in self.points], float)
        self.noise = noise or {}

    def _coord(self, m):
        return np.log(m) if self.effect.scale == "log" else m

    @property
    def lo(self) -> float:
        return float(self.m.min())

    @property
    def hi(self) -> float:
        return float(self.m.max())

    def delta(self, m: float, feature: str) -> float:
        """Change of ``feature`` at magnitude m against the baseline (interpolated)."""
        base = dict(self.points)[self.effect.baseline][feature]
        y = np.array([p[1][feature] - base for p in self.points], float)
        if not np.isfinite(y).all():
            return float("nan")
        return float(np.interp(self._coord(m), self._coord(self.m), y))

    def delta_var(self, m: float, feature: str) -> float:
        """Variance of :meth:`delta` at m from the fingerprint's own seed noise (interpolation
        weights squared; the baseline point has none); NaN when unknown."""
        x, xs = self._coord(m), self._coord(self.m)
        v = np.array([0.0 if mk == self.effect.baseline else
                      self.noise.get(float(mk), {}).get(feature, float("nan")) for mk in self.m], float)
        k = int(np.clip(np.searchsorted(xs, x), 1, len(xs) - 1))
        w = float(np.clip((x - xs[k - 1]) / (xs[k] - xs[k - 1]), 0.0, 1.0)) if xs[k] > xs[k - 1] else 1.0
        return float((1 - w) ** 2 * v[k - 1] + w ** 2 * v[k])

    def candidates(self) -> np.ndarray:
        if self.effect.discrete:
            return self.m.copy()
        if self.effect.scale == "log":
            return np.exp(np.linspace(math.log(self.lo), math.log(self.hi), GRID))
        return np.linspace(self.lo, self.hi, GRID)


SHRINK = 0.2   #: weight of the identity in the shrunk correlation matrix


def pooled_correlation(groups: list[list[dict]], feats: list[str]) -> np.ndarray | None:
    """Correlation between features of the seed-to-seed scatter (relative deviations from each
    group's mean, pooled over groups), shrunk towards the identity by ``SHRINK``; None with
    too few runs. The scatter of a bed is largely common-mode (a stronger bed raises every
    force), and a chi2 that ignores it counts one bed's strength several times."""
    rows = []
    for g in groups:
        x = np.array([[d.get(f, np.nan) for f in feats] for d in g], float)
        if len(g) < 2 or not np.isfinite(x).all():
            continue
        m = x.mean(axis=0)
        rows.append((x - m) / np.where(np.abs(m) > 0, np.abs(m), 1.0))
    if not rows:
        return None
    r = np.vstack(rows)
    if r.shape[0] < len(feats) + 2:
        return None
    c = np.corrcoef(r.T)
    if not np.isfinite(c).all():
        return None
    return (1 - SHRINK) * c + SHRINK * np.eye(len(feats))


def chi2(residual: dict, sigma: dict, feats: list[str], corr: np.ndarray | None = None) -> float:
    """sum of squared z (``corr`` None) or the Mahalanobis form z' C^-1 z with C the features'
    noise correlation."""
    z = np.array([residual[f] / sigma[f] for f in feats], float)
    if corr is None:
        return float(z @ z)
    return float(z @ np.linalg.solve(corr, z))


def detection_threshold(n_features: int) -> float:
    """chi2 that noise alone exceeds with probability ``DETECT_P`` over ``n_features`` features."""
    from scipy.stats import chi2 as chi2_dist
    return float(chi2_dist.ppf(1.0 - DETECT_P, max(int(n_features), 1)))


def fingerprint_chi2(resp: "Response", m: float, sigma: dict, feats: list[str], corr=None) -> tuple[float, float]:
    """(chi2, noise part) of the gap the effect alone makes at magnitude m (its interpolated
    fingerprint against the diagnosis' uncertainties): how clearly the test shows it. A
    fingerprint averaged over a few seeds carries their noise, which adds tr(W V) to the chi2 on
    average (W the chi2's weight matrix, V the fingerprint's noise variances): that expected
    noise part is subtracted (and returned), so that chance does not make an effect look
    visible; with one fingerprint seed V is unknown and nothing is subtracted."""
    raw = chi2({f: resp.delta(m, f) for f in feats}, sigma, feats, corr)
    var = np.array([resp.delta_var(m, f) for f in feats], float)
    if not np.isfinite(var).all():
        return raw, 0.0
    s = np.array([sigma[f] for f in feats], float)
    w_diag = (np.diag(np.linalg.inv(corr)) if corr is not None else np.ones(len(feats))) / s ** 2
    noise = float(w_diag @ var)
    return raw - noise, noise


def side_ends(baseline: float, magnitudes) -> list[float]:
    """The far magnitude on each side of ``baseline`` among ``magnitudes`` (below first)."""
    below = [float(m) for m in magnitudes if m < baseline]
    above = [float(m) for m in magnitudes if m > baseline]
    return ([min(below)] if below else []) + ([max(above)] if above else [])


def toward(effect, end: float, u: float) -> float:
    """The magnitude a share u of the way from the effect's baseline to ``end`` (in log m for a
    log effect)."""
    b = effect.baseline
    if effect.scale == "log":
        return float(math.exp(math.log(b) + u * (math.log(end) - math.log(b))))
    return float(b + u * (end - b))


def detectability(resp: "Response", sigma: dict, feats: list[str], corr=None) -> dict:
    """Whether the test (with the given uncertainties) can see the effect at all: per side of
    the baseline, chi2 of the effect's fingerprint at the design range's end (its expected
    seed-noise part removed, :func:`fingerprint_chi2`) and the smallest magnitude from which it
    reaches :func:`detection_threshold` (None: nowhere in the design range). An effect that is
    not detectable cannot be told from noise, whatever the ranking."""
    thr = detection_threshold(len(feats))
    sides = []
    for end in side_ends(resp.effect.baseline, resp.m):
        grid = [end] if resp.effect.discrete else [toward(resp.effect, end, u) for u in np.linspace(0, 1, 41)[1:]]
        c = [fingerprint_chi2(resp, m, sigma, feats, corr) for m in grid]
        hit = next((m for m, ci in zip(grid, c) if ci[0] >= thr), None)
        sides.append({"end": end, "chi2_at_end": c[-1][0], "noise_chi2_removed": c[-1][1],
                      "detectable_from": hit})
    return {"name": resp.effect.name, "unit": resp.effect.unit, "threshold_chi2": thr,
            "p_noise": DETECT_P, "sides": sides,
            "detectable": any(s["detectable_from"] is not None for s in sides)}


def predict(base: dict, responses: list, magnitudes: list, feats: list[str]) -> dict:
    """Baseline plus the (additive) deltas of several effects at their magnitudes."""
    return {f: base[f] + sum(r.delta(m, f) for r, m in zip(responses, magnitudes)) for f in feats}


def fit_effect(resp: Response, measured: dict, base: dict, sigma: dict, feats: list[str],
               corr=None) -> dict:
    """The magnitude of one effect that minimises chi2, and what it explains."""
    best = None
    for m in resp.candidates():
        pred = predict(base, [resp], [m], feats)
        c = chi2({f: measured[f] - pred[f] for f in feats}, sigma, feats, corr)
        if math.isfinite(c) and (best is None or c < best[1]):
            best = (float(m), c, pred)
    if best is None:
        return {"magnitude": float("nan"), "chi2": float("inf"), "prediction": {}}
    m, c, pred = best
    explains = [f for f in feats
                if abs(measured[f] - pred[f]) < abs(measured[f] - base[f]) - 0.25 * sigma[f]]
    return {"magnitude": m, "chi2": c, "prediction": pred, "explains": explains}


def rank(responses: list, measured: dict, base: dict, sigma: dict, feats: list[str], corr=None) -> dict:
    """Fit every effect, rank them, find the indistinguishable ones and the best pair."""
    chi0 = chi2({f: measured[f] - base[f] for f in feats}, sigma, feats, corr)
    fits = []
    for r in responses:
        fit = fit_effect(r, measured, base, sigma, feats, corr)
        fit.update(name=r.effect.name, unit=r.effect.unit,
                   score=1.0 - fit["chi2"] / chi0 if chi0 > 0 else 0.0)
        fits.append(fit)
    fits.sort(key=lambda d: d["chi2"])
    for k, fit in enumerate(fits):
        fit["rank"] = k + 1
    dof = max(len(feats) - 1, 1)
    scale = max(1.0, fits[0]["chi2"] / dof) if fits else 1.0
    tied = [f for f in fits[1:] if (f["chi2"] - fits[0]["chi2"]) / scale < DISTINCT_CHI2] if fits else []
    margin = (fits[1]["chi2"] - fits[0]["chi2"]) / scale if len(fits) > 1 else float("inf")
    return {"chi2_baseline": chi0, "fits": fits, "tied_with_first": [f["name"] for f in tied],
            "margin_chi2": margin, "chi2_scale": scale, "features_used": feats}


def best_pair(responses: list, ranked: dict, measured: dict, base: dict, sigma: dict,
              feats: list[str], top: int = 3, corr=None) -> dict | None:
    """The pair among the ``top`` first-ranked effects whose summed fingerprints (assumed
    additive) fit best, with its magnitudes; None with fewer than two effects."""
    by_name = {r.effect.name: r for r in responses}
    names = [f["name"] for f in ranked["fits"][:top]]
    best = None
    for a, b in itertools.combinations(names, 2):
        ra, rb = by_name[a], by_name[b]
        for ma in ra.candidates()[::4] if not ra.effect.discrete else ra.candidates():
            for mb in rb.candidates()[::4] if not rb.effect.discrete else rb.candidates():
                pred = predict(base, [ra, rb], [ma, mb], feats)
                c = chi2({f: measured[f] - pred[f] for f in feats}, sigma, feats, corr)
                if math.isfinite(c) and (best is None or c < best["chi2"]):
                    best = {"effects": [a, b], "magnitudes": [float(ma), float(mb)], "chi2": c,
                            "prediction": pred}
    return best


def separating_feature(ra: Response, ma: float, rb: Response, mb: float, sigma_any: dict,
                       feats_all: list[str]) -> dict | None:
    """The feature (of all the runs give, measured or not) whose predictions differ most between
    effect a at ma and effect b at mb, in units of its uncertainty."""
    best = None
    for f in feats_all:
        da, db = ra.delta(ma, f), rb.delta(mb, f)
        s = sigma_any.get(f)
        if not (math.isfinite(da) and math.isfinite(db) and s):
            continue
        sep = abs(da - db) / s
        if best is None or sep > best["separation_sigma"]:
            best = {"feature": f, "delta_a": da, "delta_b": db, "separation_sigma": sep}
    return best

"""Reachability before the hour: can the search space produce the filmed pile at all?

:func:`check_reach` runs, before the optuna study, a few trials at the corners of the space that
bound the repose angle, through the fit's own trial path (:func:`calib.fit.trial.simulate`, same
card, scale, seed, opening and camera, so the angle is measured as the fit measures it), and
raises :class:`calib.errors.MeasurementError` (one line, exit 2) when the target angle is outside
what they reach.

The corners move every angle-raising parameter of the space (``calib.fit.space.ANGLE_RAISING``:
friction, rolling resistance, SJKR cohesion; for ``--model bonded`` that is friction, with the
card's bonds and stiffness) together: the *low* corner puts each at its range's low end, the
*high* corner at its high end; the other parameters keep the card's values. A point counts as
flowing only when it empties the hopper (``EMPTIED_FRACTION`` of the mass out, as the filmed test
did): a discharge that arches after 10-30 % leaves a small steep pile that is not the filmed
outcome (the fit's own "flowed" is 10 %). When the high corner jams at the opening that must flow, the largest flowing pile is searched by bisection along the
diagonal between the corners (``BISECT_STEPS`` trials), since a steeper pile there is only
reached by a card that still flows.  When the target is still above every pile found and more
than one parameter moves, the steepest emptying point is pushed off the diagonal, one parameter
at a time toward its high end (its end first, then ``PUSH_STEPS`` bisection trials while it
jams), each push starting from the steepest emptying point so far: a pile that needs strong
rolling resistance with moderate cohesion lies off the diagonal (studies/known_card_fits: the
diagonal of ``--model cohesive`` at the paper scale reached 22.8 deg, the card the film was made
from, inside the space, 30 deg).

Each point is one fill (``repeats = flow_votes = 1``) and the no-flow opening is not run: the check
is a cheap bound, not a fit. The pile of a few hundred grains scatters by a few degrees from fill
to fill (studies/hopper_reach: 6 deg between seeds at one paper-scale point), so the target is
refused only when it is more than its tolerance plus ``MARGIN_DEG`` outside the range. The range
is sampled, not proven: a point off the sampled lines may be steeper than any point on them,
and the refusal says so (``--no-reach-check`` runs the fit anyway).

Results are cached per point in a JSON file beside the sqlite database (``<db stem>_reach.json``;
``./calib_reach.json`` for other storages; ``$CALIB_REACH_CACHE`` overrides), keyed by the
trial card, the scale, seed, opening and trial settings, so a rerun (or a resumed fit) does not
repeat them. The check runs before the storage is opened: a refused fit leaves no study database,
only the cache.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import time
from types import SimpleNamespace

from calib.errors import MeasurementError

__all__ = ["check_reach", "corner_points", "cache_path_for", "MARGIN_DEG", "BISECT_STEPS", "PUSH_STEPS",
           "EMPTIED_FRACTION"]

EMPTIED_FRACTION = 0.9   #: a point "flows" for the reach when this much of the mass left the hopper
MARGIN_DEG = 2.0     #: fill-to-fill scatter of a single-fill corner angle allowed beyond the tolerance
BISECT_STEPS = 3     #: trials spent finding the largest flowing pile when the high corner jams
PUSH_STEPS = 2       #: bisection trials per parameter when pushing one at a time off the diagonal
_CACHE_VERSION = 1


class ReachError(MeasurementError):
    """The target is outside what the model can reach (or nothing in the space flows)."""


def cache_path_for(url: str) -> str:
    if os.environ.get("CALIB_REACH_CACHE"):
        return os.environ["CALIB_REACH_CACHE"]
    from calib.fit.storage import sqlite_path

    db = sqlite_path(url)
    if db:
        return os.path.splitext(os.path.abspath(db))[0] + "_reach.json"
    return os.path.abspath("calib_reach.json")


def corner_points(space) -> list[tuple[str, dict]]:
    """[("low", values), ("high", values)] over the space's angle-raising parameters."""
    from calib.fit.space import ANGLE_RAISING

    moved = [p for p in space if p.name in ANGLE_RAISING]
    if not moved:
        return []
    return [("low", {p.name: p.at(0.0) for p in moved}), ("high", {p.name: p.at(1.0) for p in moved})]


def _on_diagonal(space, t: float) -> dict:
    from calib.fit.space import ANGLE_RAISING

    return {p.name: p.at(t) for p in space if p.name in ANGLE_RAISING}


def _describe(vals: dict) -> str:
    short = {"friction": "friction", "rolling_friction": "rolling",
             "cohesion_energy_density_J_per_m3": "cohesion"}
    unit = {"cohesion_energy_density_J_per_m3": " J/m3"}
    return ", ".join(f"{short.get(k, k)} {v:.3g}{unit.get(k, '')}" for k, v in vals.items())


def _key(card, sim_cfg, opening_m: float) -> str:
    d = json.loads(json.dumps(card.data))
    d.pop("provenance", None)
    d.pop("name", None)
    blob = {"v": _CACHE_VERSION, "card": d, "sim": sim_cfg.to_dict(), "opening_m": opening_m,
            "simulator": os.environ.get("CALIB_SIMULATOR") or "dem"}
    return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()[:20]


def _load_cache(path: str) -> dict:
    try:
        with open(path) as fh:
            d = json.load(fh)
        return d if isinstance(d, dict) else {}
    except (OSError, ValueError):
        return {}


def _save_cache(path: str, cache: dict) -> None:
    from calib.vision.measure import atomic_write_bytes

    if not os.path.isdir(os.path.dirname(os.path.abspath(path))):
        return
    try:
        atomic_write_bytes(path, (json.dumps(cache, indent=1, sort_keys=True) + "\n").encode())
    except OSError:
        pass   # a read-only folder costs a rerun, not the fit


def _angle(rec: dict):
    if not rec.get("flowed"):
        return None
    for k in ("vision_deg", "geometric_deg"):
        v = rec.get(k)
        if v is not None and math.isfinite(v):
            return float(v)
    return None


class _Runner:
    def __init__(self, card_in, targets, sim_cfg, model, cache_path, log):
        from calib.fit.trial import SimConfig

        d = sim_cfg.to_dict()
        d.update(repeats=1, flow_votes=1)
        self.cfg = SimConfig.from_dict(d)
        self.card_in, self.model, self.log = card_in, model, log
        self.targets = SimpleNamespace(opening_m=targets.opening_m, no_flow_opening_m=None,
                                       repose_deg=targets.repose_deg, repose_tol_deg=targets.repose_tol_deg)
        self.cache_path = cache_path
        self.cache = _load_cache(cache_path)
        self.n_run = 0      # trials simulated (the others came from the cache)
        self.n_calls = 0    # points asked for

    def __call__(self, label: str, vals: dict) -> dict:
        from calib.fit.trial import simulate

        self.n_calls += 1
        card = self.card_in.with_values(**vals)
        key = _key(card, self.cfg, self.targets.opening_m)
        hit = key in self.cache
        if hit:
            r = self.cache[key]
        else:
            t0 = time.perf_counter()
            try:
                rec = simulate(card, self.targets, self.cfg)
                r = {"flowed": bool(rec.get("flowed")), "angle_deg": _angle(rec),
                     "discharged_fraction": rec.get("discharged_fraction"),
                     "mass_flow_rate_kg_s": rec.get("mass_flow_rate_kg_s"), "failure": None}
            except (FloatingPointError, ValueError, RuntimeError) as e:
                r = {"flowed": False, "angle_deg": None, "discharged_fraction": None,
                     "mass_flow_rate_kg_s": None, "failure": " ".join(str(e).split())[:200]}
            r.update(wall_s=round(time.perf_counter() - t0, 2), values=vals, model=self.model,
                     scale=self.cfg.scale, seed=self.cfg.seed, opening_m=self.targets.opening_m)
            self.cache[key] = r
            _save_cache(self.cache_path, self.cache)
            self.n_run += 1
        ang = r["angle_deg"]
        flow = r.get("mass_flow_rate_kg_s")
        wall = "cached" if hit else f"{r['wall_s']:.1f} s"
        self.log(f"reach {label} ({_describe(vals)}): angle={'-' if ang is None else f'{ang:.1f}'} deg "
                 f"flowed={r['flowed']} out={_pct(r.get('discharged_fraction'))} "
                 f"flow={'-' if not flow else f'{flow:.3f} kg/s'} "
                 f"({wall})"
                 + (f" {r['failure']}" if r.get("failure") else ""))
        return r


def _empties(r: dict) -> bool:
    return bool(r["flowed"]) and (r.get("discharged_fraction") or 0.0) >= EMPTIED_FRACTION


def _pct(v):
    return "-" if v is None else f"{100 * v:.0f}%"


def _angles(flowing) -> list:
    return [(r["angle_deg"], label, vals) for label, vals, r in flowing if r["angle_deg"] is not None]


def _push_each(run, space, flowing) -> None:
    """From the steepest emptying point, raise each angle-raising parameter in turn toward its
    high end (the end first, then bisection while it jams), keeping the steepest emptying point
    found as the next start; emptying points are appended to ``flowing``."""
    from calib.fit.space import ANGLE_RAISING

    best = max(_angles(flowing), key=lambda x: x[0])
    start, top = dict(best[2]), best[0]
    for p in [q for q in space if q.name in ANGLE_RAISING]:
        lo, hi = p.normalised(start[p.name]), 1.0
        if lo >= 1.0:
            continue
        t = 1.0
        for _ in range(1 + PUSH_STEPS):
            vals = dict(start, **{p.name: p.at(t)})
            r = run(f"push {_describe({p.name: p.at(t)})}", vals)
            if _empties(r):
                flowing.append((f"push {p.name}", vals, r))
                if r["angle_deg"] is not None and r["angle_deg"] > top:
                    start, top = vals, r["angle_deg"]
                if t >= 1.0:
                    break
                lo = t
            else:
                hi = t
            t = 0.5 * (lo + hi)


def check_reach(card_in, space, targets, sim_cfg, model: str, cache_path: str, log=print) -> dict:
    """Run (or reuse) the corner trials and refuse a target outside their range; returns a
    summary dict (range, trials) for the log and the study's user attributes."""
    points = corner_points(space)
    if not points:
        log("reach check skipped: the space moves none of friction, rolling, cohesion")
        return {"skipped": True}
    t0 = time.perf_counter()
    run = _Runner(card_in, targets, sim_cfg, model, cache_path, log)
    where = f"--model {model} at --scale {sim_cfg.scale}"
    opening = f"{targets.opening_m * 100:g} cm"
    low = run("low corner", points[0][1])
    if not _empties(low):
        raise ReachError(f"nothing flows in {where}: even the low corner ({_describe(points[0][1])}) jams at "
                         f"the {opening} opening that must flow; lower the low ends of the ranges "
                         f"(--param NAME=LO:HI) or try --scale paper (studies/hopper_reach/)")
    flowing = [("low corner", points[0][1], low)]
    high = run("high corner", points[1][1])
    jam_note = ""
    high_empties = _empties(high)
    if high_empties:
        flowing.append(("high corner", points[1][1], high))
    else:
        t_lo, t_hi = 0.0, 1.0
        for _ in range(BISECT_STEPS):
            t = 0.5 * (t_lo + t_hi)
            vals = _on_diagonal(space, t)
            r = run(f"diagonal t={t:.3g}", vals)
            if _empties(r):
                flowing.append((f"diagonal t={t:.3g}", vals, r))
                t_lo = t
            else:
                t_hi = t
        jam_note = (f"; the high corner ({_describe(points[1][1])}) jams at the {opening} opening that must "
                    f"flow (the hopper does not empty), and along the diagonal it jams from "
                    f"{_describe(_on_diagonal(space, t_hi))}")
    angles = _angles(flowing)
    if (not high_empties and angles and len(points[0][1]) > 1
            and targets.repose_deg - targets.repose_tol_deg - MARGIN_DEG > max(a for a, _, _ in angles)):
        _push_each(run, space, flowing)
        angles = _angles(flowing)
    n = run.n_run
    n_total = run.n_calls
    summary = {"model": model, "scale": sim_cfg.scale, "trials": n_total, "run": n,
               "wall_s": round(time.perf_counter() - t0, 1), "high_corner_empties": high_empties,
               "cache": cache_path}
    if not angles:
        log(f"reach: no flowing point left a measurable pile ({n_total} trials); not checking the angle")
        return summary
    a_min, a_max = min(a for a, _, _ in angles), max(a for a, _, _ in angles)
    summary.update(angle_min_deg=a_min, angle_max_deg=a_max)
    tgt, tol = targets.repose_deg, targets.repose_tol_deg
    trials_txt = f"from {n_total} {'corner ' if high_empties else ''}trials"
    head = (f"target repose angle {tgt:.1f} +- {tol:.1f} deg is outside what --model {model} reaches "
            f"at --scale {sim_cfg.scale} "
            f"({a_min:.1f}-{a_max:.1f} deg {trials_txt}")
    if tgt - tol - MARGIN_DEG > a_max:
        steeper = max(angles, key=lambda x: x[0])
        tries = []
        if model != "cohesive":
            tries.append("--model cohesive")
        if sim_cfg.scale == "quick":
            tries.append("--scale paper")
        if high_empties:
            tries.append("higher upper ends of " + ", ".join(points[1][1]) + " (--param NAME=LO:HI)")
        need = ("the high corner empties the hopper, so the ranges stop short" if high_empties else
                f"the steepest flowing pile is at {_describe(steeper[2])}")
        raise ReachError(f"{head}; {need}{jam_note}); try {' or '.join(tries) or 'another card'} "
                         f"(studies/hopper_reach/; the range is sampled: --no-reach-check runs the fit anyway)")
    if tgt + tol + MARGIN_DEG < a_min:
        raise ReachError(f"{head}; the low corner ({_describe(points[0][1])}) is already steeper); try lower "
                         f"low ends of {', '.join(points[0][1])} (--param NAME=LO:HI) (studies/hopper_reach/)")
    log(f"reach: {where} gives {a_min:.1f}-{a_max:.1f} deg {trials_txt} ({n} run, "
        f"{n_total - n} cached; {summary['wall_s']:.1f} s): target {tgt:.1f} +- {tol:.1f} deg is within reach"
        + (" (the high corner does not empty the hopper: the top of the range is the steepest emptying pile found)"
           if not high_empties else ""))
    return summary

"""``calib fit`` and ``calib worker``: fit DEM contact parameters to a filmed hopper test.

``calib fit`` builds the targets (video and/or given values, :mod:`calib.targets`), the search
space (:mod:`calib.space`) and the trial settings, creates or resumes the optuna study in the
storage (:mod:`calib.storage`), runs trials until the study holds ``--trials`` finished ones or
``--timeout`` s have passed, and writes the fitted card (``--card-out``).  ``calib worker``
joins an existing study (its definition comes from the storage) and runs trials until the
study's budget is reached; many workers on many machines can share a PostgreSQL study.

Rerunning the same ``calib fit`` resumes: finished trials are kept and counted against the
budget; a trial interrupted by Ctrl-C is marked failed (and not counted); one whose worker was
killed is failed by the heartbeat check of the next worker and retried with the same
parameters.
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import os
import subprocess
import sys
import time

from calib.errors import MeasurementError

__all__ = ["add_fit_arguments", "run_fit", "add_worker_arguments", "run_worker", "acceptable_trials",
           "result_card", "default_card_in"]

DEFAULT_TRIALS = 40
# stop starting trials after this (s): the last trial still runs (paper trials took up to 465 s,
# quick up to ~50 s on 2 cores, 2026-12-12), so the whole fit stays within 60 and 10 min
DEFAULT_TIMEOUT = {"paper": 2700.0, "quick": 540.0}


# ----------------------------------------------------------------------------- arguments
def add_fit_arguments(p):
    p.add_argument("--video", metavar="FILE", help="hopper-test video: the targets are measured on it")
    p.add_argument("--target", action="append", default=[], metavar="NAME=V[+-TOL]",
                   help="a target given directly (repose_deg, discharge_s, opening_m, no_flow_opening_m); repeatable")
    p.add_argument("--targets", metavar="JSON", help="targets from a JSON file")
    p.add_argument("--opening", type=float, default=0.032, metavar="M", help="outlet at which it flowed (m, default 0.032)")
    p.add_argument("--no-flow-opening", type=float, default=None, metavar="M",
                   help="outlet at which it did not flow (m; the seed: 0.013)")
    p.add_argument("--tolerance", type=float, default=1.0, metavar="DEG",
                   help="base tolerance on the repose angle (deg, default 1); the video's uncertainty adds to it")
    p.add_argument("--card-in", metavar="F", help="input card (sizes, density, fixed values); default: "
                   "<video stem>_card_in.json beside the video if present, else the seed card")
    p.add_argument("--card-out", metavar="F", help="write the fitted card here")
    _common(p)
    p.add_argument("--study", metavar="NAME", default=None, help="study name (default: derived from the targets)")
    p.add_argument("--scale", choices=["paper", "quick"], default="paper")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--repeats", type=int, default=3, help="seeds (fills) averaged for promising trials (default 3)")
    p.add_argument("--flow-votes", type=int, default=5, metavar="N",
                   help="fills that vote on 'flows' when the first one jams (odd, default 5)")
    p.add_argument("--sampler", choices=["tpe", "cmaes", "random"], default="tpe")
    p.add_argument("--param", action="append", default=[], metavar="NAME=LO:HI[:log]",
                   help="override a range, or NAME=fixed to keep the card value; repeatable")
    p.add_argument("--rolling", action="store_true", help="also search the rolling resistance")
    p.add_argument("--enqueue", action="append", default=[], metavar="CARD",
                   help="try this card's contact values first (e.g. a previous calibration); repeatable")


def _common(p):
    p.add_argument("--storage", metavar="URL", default=None,
                   help="optuna RDB URL (default sqlite:///calibration.db); postgresql://... to share")
    p.add_argument("--trials", type=int, default=None, help=f"finished trials the study should hold (default {DEFAULT_TRIALS})")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="stop starting trials after S seconds (default 2700 paper, 540 quick)")
    p.add_argument("--heartbeat", type=int, default=30, metavar="S", help="trial heartbeat interval (s)")
    p.add_argument("--grace", type=int, default=None, metavar="S", help="heartbeat grace period (s, default 2x heartbeat)")
    p.add_argument("--quiet", action="store_true")


def add_worker_arguments(p):
    _common(p)
    p.add_argument("--study", metavar="NAME", default=None, help="study to join (default: the only one)")
    p.add_argument("--seed", type=int, default=None, help="sampler seed (default: from the process id)")


# ----------------------------------------------------------------------------- helpers
def default_card_in(video):
    if video:
        cand = os.path.join(os.path.dirname(os.path.abspath(video)),
                            os.path.splitext(os.path.basename(video))[0] + "_card_in.json")
        if os.path.exists(cand):
            return cand
    return None


def _load_card(path):
    from dem.io.card import load_card

    try:
        return load_card(path)
    except ValueError as e:
        raise MeasurementError(f"--card-in: {e}") from None


def _code_version() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        rev = subprocess.run(["git", "-C", here, "describe", "--always", "--dirty"], capture_output=True,
                             text=True, timeout=10)
        if rev.returncode == 0 and rev.stdout.strip():
            return rev.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        from importlib.metadata import version

        return "regolith-anchor " + version("regolith-anchor")
    except Exception:
        return "unknown"


def make_sampler(kind: str, seed: int | None, n_startup: int = 10):
    import optuna

    from calib.fit.objective import constraints_of

    if kind == "cmaes":
        try:
            import cmaes  # noqa: F401
        except ImportError:
            raise MeasurementError("--sampler cmaes needs the cmaes package (pip install cmaes)") from None
        return optuna.samplers.CmaEsSampler(seed=seed, n_startup_trials=n_startup, warn_independent_sampling=False)
    if kind == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed, n_startup_trials=n_startup, constraints_func=constraints_of,
                                      multivariate=True, warn_independent_sampling=False)


def _card_without_contact(card) -> dict:
    d = json.loads(json.dumps(card.data))
    d.pop("provenance", None)
    d.pop("name", None)
    return d


def _finished(study):
    import optuna

    return [t for t in study.get_trials(deepcopy=False) if t.state == optuna.trial.TrialState.COMPLETE]


def acceptable_trials(study) -> list:
    return [t for t in _finished(study) if t.user_attrs.get("meets_targets")]


def best_trial(study):
    fin = _finished(study)
    if not fin:
        return None
    feas = [t for t in fin if t.user_attrs.get("feasible")]
    pool = feas or fin
    return min(pool, key=lambda t: (t.value if t.value is not None else math.inf))


def _log(quiet, msg):
    if not quiet:
        print(msg, flush=True)


# ----------------------------------------------------------------------------- running
def _optimize(study, objective, budget, timeout, quiet):
    import optuna
    from optuna.study import MaxTrialsCallback

    done = len(_finished(study))
    if done >= budget:
        _log(quiet, f"study {study.study_name!r} already holds {done} finished trials (budget {budget}): nothing to run")
        return
    _log(quiet, f"study {study.study_name!r}: {done} finished trials, running up to {budget - done} more"
         + (f" (timeout {timeout:.0f} s)" if timeout else ""))
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    t0 = time.time()

    def progress(st, tr):
        if quiet:
            return
        a = tr.user_attrs
        ang = a.get("angle_deg")
        print(f"trial {tr.number}: {tr.state.name.lower()} value={tr.value if tr.value is None else round(tr.value, 3)} "
              f"angle={'-' if ang is None else round(ang, 2)} flowed={a.get('flowed')} "
              f"noflow_ok={None if 'noflow_flowed' not in a else not a['noflow_flowed']} "
              f"meets={a.get('meets_targets')} {a.get('failure') or ''} ({a.get('wall_s', 0):.1f} s; "
              f"{time.time() - t0:.0f} s elapsed)", flush=True)

    study.optimize(objective, n_trials=budget - done, timeout=timeout, catch=(),
                   callbacks=[MaxTrialsCallback(budget, states=(optuna.trial.TrialState.COMPLETE,)), progress],
                   gc_after_trial=False)


def _definition_parts(a, targets, space, cfg, card_in):
    from calib.fit.space import space_to_dict

    return {"targets_core": targets.core(), "space": space_to_dict(space), "sim": cfg.to_dict(),
            "card_in_contact_free": _card_without_contact(card_in), "sampler": a.sampler}


def _quiet_optuna():
    import warnings

    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    for cat in (FutureWarning, getattr(optuna.exceptions, "ExperimentalWarning", FutureWarning)):
        warnings.filterwarnings("ignore", category=cat, module="optuna")
    warnings.filterwarnings("ignore", message=".*(deprecated|experimental).*")


def run_fit(a) -> int:
    _quiet_optuna()
    from calib.fit.objective import make_objective
    from calib.fit.trial import SimConfig, camera_for
    from calib.fit.space import build_space
    from calib.fit.storage import create_or_load, frames_dir, open_storage, redact, resolve_url
    from calib.fit.targets import build_targets

    if a.trials is not None and a.trials < 1:
        raise MeasurementError("--trials must be >= 1")
    if a.repeats < 1:
        raise MeasurementError("--repeats must be >= 1")
    if a.flow_votes < 1 or a.flow_votes % 2 == 0:
        raise MeasurementError(f"--flow-votes must be an odd number >= 1, got {a.flow_votes}")
    url = resolve_url(a.storage)
    storage = open_storage(url, a.heartbeat, a.grace)          # fail fast on a bad URL
    targets, meas = build_targets(a.video, a.opening, a.no_flow_opening, a.target, a.targets,
                                  a.tolerance)
    card_path = a.card_in or default_card_in(a.video)
    card_in = _load_card(card_path)
    space = build_space(a.param, a.rolling, card_in)
    cfg = SimConfig(scale=a.scale, seed=a.seed, repeats=a.repeats, flow_votes=a.flow_votes,
                    camera=camera_for(a.video, targets.opening_m))
    name = a.study or f"hopper-{targets.fingerprint()}-{a.scale}"
    definition = _definition_parts(a, targets, space, cfg, card_in)
    definition.update(targets=targets.to_dict(), card_in=card_in.data, card_in_path=card_path,
                      measurement=None if meas is None else _meas_summary(meas))
    sampler = make_sampler(a.sampler, a.seed)
    study, created = create_or_load(storage, name, definition, sampler)
    _log(a.quiet, f"targets: {targets.describe()}")
    _log(a.quiet, f"card in: {card_path or 'seed card (dem/cards/seed_table1.json)'}; scale {a.scale}; "
         f"storage {redact(url)}; study {name} ({'new' if created else 'resumed'})")
    for path in a.enqueue:
        c = _load_card(path).data["contact"]
        vals = {p.name: float(min(max(c[p.name], p.lo), p.hi)) for p in space}
        study.enqueue_trial(vals, skip_if_exists=True)
    budget = a.trials or DEFAULT_TRIALS
    study.set_user_attr("budget", budget)        # what `calib worker` aims at
    timeout = a.timeout if a.timeout is not None else DEFAULT_TIMEOUT[a.scale]
    fdir = frames_dir(url, name)
    objective = make_objective(card_in, space, targets, cfg, fdir, fold_constraints=(a.sampler == "cmaes"))
    interrupted = False
    try:
        _optimize(study, objective, budget, timeout, a.quiet)
    except KeyboardInterrupt:
        interrupted = True
        sys.stderr.write(f"calib fit: interrupted; {len(_finished(study))} finished trials are kept in "
                         f"{redact(url)} (study {name}); rerun the same command to resume\n")
    if a.card_out:
        card = result_card(study, card_in, targets, space, url, a.video)
        if card is not None:
            card.save(a.card_out)
            _log(a.quiet, f"wrote {a.card_out}")
    _summary(study, targets, space, a.quiet)
    if interrupted:
        return 130
    if not _finished(study):
        raise MeasurementError("no trial finished")
    return 0


def run_worker(a) -> int:
    from calib.fit.objective import make_objective
    from calib.fit.trial import SimConfig
    from calib.fit.space import space_from_dict
    from calib.fit.storage import frames_dir, load_existing, open_storage, redact, resolve_url
    from calib.fit.targets import TargetSet
    from dem.io.card import card_from_dict

    _quiet_optuna()
    url = resolve_url(a.storage)
    storage = open_storage(url, a.heartbeat, a.grace)
    study0 = load_existing(storage, a.study)
    d = study0.user_attrs["definition"]
    seed = a.seed if a.seed is not None else (os.getpid() * 7919) % (2**31)
    import optuna

    study = optuna.load_study(study_name=study0.study_name, storage=storage,
                              sampler=make_sampler(d["sampler"], seed))
    targets = TargetSet.from_dict(d["targets"])
    space = space_from_dict(d["space"])
    cfg = SimConfig.from_dict(d["sim"])
    card_in = card_from_dict(d["card_in"])
    budget = a.trials or study0.user_attrs.get("budget") or DEFAULT_TRIALS
    timeout = a.timeout if a.timeout is not None else DEFAULT_TIMEOUT.get(cfg.scale, 2700.0)
    _log(a.quiet, f"worker pid {os.getpid()} joined study {study.study_name} on {redact(url)}")
    objective = make_objective(card_in, space, targets, cfg, frames_dir(url, study.study_name),
                               fold_constraints=(d["sampler"] == "cmaes"))
    try:
        _optimize(study, objective, budget, timeout, a.quiet)
    except KeyboardInterrupt:
        sys.stderr.write("calib worker: interrupted; finished trials are kept\n")
        return 130
    return 0


def _meas_summary(m):
    d = m.to_dict()
    return {k: d[k] for k in ("repose_angle_deg", "repose_angle_uncertainty_deg", "repose_angle_left_deg",
                              "repose_angle_right_deg", "flowed", "flow_onset_s", "flow_end_s",
                              "discharge_duration_s", "fps", "frame_count", "source")}


# ----------------------------------------------------------------------------- result
def result_card(study, card_in, targets, space, url, video):
    from dem.io.card import card_from_dict

    from calib.fit.storage import redact
    from calib.fit.targets import file_sha256

    best = best_trial(study)
    if best is None:
        return None
    params = {p.name: float(best.params[p.name]) for p in space if p.name in best.params}
    card = card_in.with_values(**params)
    d = json.loads(json.dumps(card.data))
    acc = acceptable_trials(study)
    a = best.user_attrs
    ranges = {}
    for p in space:
        vals = [t.params[p.name] for t in acc if p.name in t.params]
        if vals:
            ranges[p.name] = {"min": min(vals), "max": max(vals),
                              "fraction_of_search_range": round(abs(p.normalised(max(vals)) - p.normalised(min(vals))), 3)}
    unique_note = ("the calibration is not unique: %d parameter combinations meet every target within "
                   "tolerance (see acceptable_set); the hopper test does not pin down %s" % (
                       len(acc), ", ".join(k for k, r in ranges.items() if r["fraction_of_search_range"] > 0.3) or "nothing")) \
        if len(acc) > 1 else ("only the best trial meets the targets" if acc else
                              "no trial met every target within tolerance: the card holds the closest trial")
    cal = {
        "method": "optuna study of DEM hopper trials measured by the calib vision pipeline",
        "study": study.study_name, "storage": redact(url),
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "code_version": _code_version(),
        "video": None if not video else os.path.basename(video),
        "video_sha256": None if not video else file_sha256(video),
        "targets": targets.to_dict(),
        "achieved": {"trial": best.number, "angle_deg": a.get("angle_deg"), "angle_source": a.get("angle_source"),
                     "vision_deg": a.get("vision_deg"), "geometric_deg": a.get("geometric_deg"),
                     "flowed": a.get("flowed"), "no_flow_opening_flowed": a.get("noflow_flowed"),
                     "discharge_s": a.get("discharge_s"), "n_seeds": a.get("n_seeds"),
                     "meets_targets": a.get("meets_targets"), "objective": best.value},
        "fitted": params,
        "search_space": {p.name: {"lo": p.lo, "hi": p.hi, "log": p.log} for p in space},
        "scale": study.user_attrs["definition"]["sim"]["scale"],
        "trials_finished": len(_finished(study)),
        "unique": len(acc) <= 1,
        "note": unique_note,
        "acceptable_ranges": ranges,
        "acceptable_set": [{"trial": t.number, **{k: float(v) for k, v in t.params.items()},
                            "angle_deg": t.user_attrs.get("angle_deg")} for t in acc][:200],
    }
    d["provenance"] = dict(d.get("provenance") or {})
    d["provenance"]["calibration"] = cal
    d["name"] = (card_in.name + "-fitted")[:80]
    return card_from_dict(d)


def _summary(study, targets, space, quiet):
    if quiet:
        return
    fin = _finished(study)
    acc = acceptable_trials(study)
    best = best_trial(study)
    print(f"{len(fin)} finished trials, {len(acc)} meet the targets ({targets.describe()})")
    if best is not None:
        a = best.user_attrs
        vals = ", ".join(f"{k}={v:.4g}" for k, v in best.params.items())
        ang, geo = a.get("angle_deg"), a.get("geometric_deg")
        print(f"best trial {best.number}: angle {'-' if ang is None else f'{ang:.2f}'} deg ({a.get('angle_source')}), "
              f"geometric {'-' if geo is None else f'{geo:.2f}'}, flowed {a.get('flowed')}, "
              f"no-flow opening flowed {a.get('noflow_flowed')}; {vals}")
        if len(acc) > 1:
            print("the calibration is not unique: several parameter sets meet the targets (calib report shows them)")

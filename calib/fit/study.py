"""``calib fit`` and ``calib worker``: fit DEM contact parameters to a filmed hopper test.

:func:`run_fit` builds the targets (video and/or given values, :mod:`calib.fit.targets`), the
search space (:mod:`calib.fit.space`) and the trial settings, creates or resumes the optuna study
in the storage (:mod:`calib.fit.storage`), runs trials until the study holds the budget of
finished ones or the timeout has passed, and writes the fitted card. :func:`run_worker` joins an
existing study (its definition comes from the storage) and runs trials until the study's budget
is reached; many workers on many machines can share a PostgreSQL study.

Rerunning the same fit resumes: finished trials are kept and counted against the budget; a
trial interrupted by Ctrl-C is marked failed (and not counted); one whose worker was killed is
failed by the heartbeat check of the next worker and retried with the same parameters.
"""
from __future__ import annotations

import json
import os
import sys
import time

from calib.errors import MeasurementError
from calib.fit.config import DEFAULT_TIMEOUT_S, DEFAULT_TRIALS, FitConfig, WorkerConfig
from calib.fit.results import (best_trial, finished_trials, fit_summary, measurement_summary, print_summary,
                               result_card)
from calib.fit.storage import quiet_optuna

__all__ = ["run_fit", "run_worker", "make_sampler", "default_card_in"]


def default_card_in(video: str | None) -> str | None:
    """``<video stem>_card_in.json`` beside the video, if there is one."""
    if video:
        cand = os.path.join(os.path.dirname(os.path.abspath(video)),
                            os.path.splitext(os.path.basename(video))[0] + "_card_in.json")
        if os.path.exists(cand):
            return cand
    return None


def _load_card(path: str | None, option: str = "--card-in"):
    from dem.io.card import load_card

    try:
        return load_card(path)
    except ValueError as e:
        raise MeasurementError(f"{option}: {e}") from None


def make_sampler(kind: str, seed: int | None, n_startup: int = 10):
    """The optuna sampler ``kind`` (tpe, cmaes, random), seeded; TPE honours the constraints."""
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


def _stream(cfg):
    """Where a fit's progress lines go: nowhere (``--quiet``), stderr (``--json``: stdout
    carries the result alone) or stdout."""
    return None if cfg.quiet else (sys.stderr if getattr(cfg, "json", False) else sys.stdout)


def _log(out, msg: str) -> None:
    if out is not None:
        print(msg, file=out, flush=True)


def _eta(durations: list, remaining: int, deadline: float) -> str:
    """``ETA ~N s`` (or min) for ``remaining`` trials at the mean of ``durations`` (s), no later
    than the timeout's ``deadline`` (epoch s; the last trial started before it still runs)."""
    if remaining <= 0:
        return "ETA 0 s"
    est = remaining * sum(durations) / len(durations)
    left = deadline - time.time()
    capped = est > left > 0
    est = min(est, max(left, 0.0)) if capped else est
    txt = f"{est / 60:.1f} min" if est >= 120 else f"{est:.0f} s"
    return f"ETA ~{txt}" + (" (timeout)" if capped else "")


def _progress_printer(out, t0: float, budget: int, deadline: float):
    """A line per finished trial: its values, elapsed time and the ETA of the rest."""
    durations = []

    def progress(study, trial):
        if out is None:
            return
        a = trial.user_attrs
        durations.append(float(a.get("wall_s") or 0.0))
        done = len(finished_trials(study))
        ang = a.get("angle_deg")
        value = trial.value if trial.value is None else round(trial.value, 3)
        noflow_ok = None if "noflow_flowed" not in a else not a["noflow_flowed"]
        print(f"trial {trial.number}: {trial.state.name.lower()} value={value} "
              f"angle={'-' if ang is None else round(ang, 2)} flowed={a.get('flowed')} "
              f"noflow_ok={noflow_ok} meets={a.get('meets_targets')} {a.get('failure') or ''} "
              f"({a.get('wall_s', 0):.1f} s; {done}/{budget} finished; {time.time() - t0:.0f} s elapsed, "
              f"{_eta(durations, budget - done, deadline)})", file=out, flush=True)
    return progress


def _optimize(study, objective, budget: int, timeout: float, out) -> None:
    import optuna
    from optuna.study import MaxTrialsCallback

    done = len(finished_trials(study))
    if done >= budget:
        _log(out, f"study {study.study_name!r} already holds {done} finished trials (budget {budget}): nothing to run")
        return
    _log(out, f"study {study.study_name!r}: {done} finished trials, running up to {budget - done} more"
         + (f" (timeout {timeout:.0f} s)" if timeout else ""))
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    stop = MaxTrialsCallback(budget, states=(optuna.trial.TrialState.COMPLETE,))
    study.optimize(objective, n_trials=budget - done, timeout=timeout, catch=(),
                   callbacks=[stop, _progress_printer(out, time.time(), budget, time.time() + timeout)],
                   gc_after_trial=False)


def _definition(cfg: FitConfig, targets, space, sim_cfg, card_in, card_path, meas) -> dict:
    """What identifies the study (a resumed fit must ask the same question) and what a worker needs."""
    from calib.fit.space import space_to_dict

    return {"targets_core": targets.core(), "model": cfg.model, "space": space_to_dict(space),
            "sim": sim_cfg.to_dict(),
            "card_in_contact_free": _card_without_contact(card_in), "sampler": cfg.sampler,
            "targets": targets.to_dict(), "card_in": card_in.data, "card_in_path": card_path,
            "measurement": None if meas is None else measurement_summary(meas)}


def _enqueue_cards(study, paths, space) -> None:
    for path in paths:
        c = _load_card(path, "--enqueue").data["contact"]
        vals = {p.name: float(min(max(c[p.name], p.lo), p.hi)) for p in space}
        study.enqueue_trial(vals, skip_if_exists=True)


def run_fit(cfg: FitConfig) -> int:
    """Create or resume the study of ``cfg`` and run it; returns the exit code (0, or 130 if
    interrupted). Bad input raises :class:`MeasurementError` before any trial runs."""
    from calib.fit.objective import make_objective
    from calib.fit.space import build_space, model_fixed
    from calib.fit.storage import (check_sqlite, create_or_load, frames_dir, open_storage, redact, resolve_url,
                                   sqlite_path)
    from calib.fit.targets import build_targets
    from calib.fit.trial import SimConfig, camera_for

    quiet_optuna()
    cfg.check()
    url = resolve_url(cfg.storage)
    card_path = cfg.card_in or default_card_in(cfg.video)
    card_in = _load_card(card_path)
    for path in cfg.enqueue:
        _load_card(path, "--enqueue")
    space = build_space(cfg.params, cfg.rolling, card_in, cfg.model)
    fixed = model_fixed(cfg.model, cfg.params)
    if fixed:   # the preset's fixed values (cohesive: no bonds) are part of the study's input card
        card_in = card_in.with_values(**fixed)
    targets, meas = build_targets(cfg.video, cfg.opening, cfg.no_flow_opening, cfg.targets,
                                  cfg.targets_file, cfg.tolerance)
    if cfg.charge_mass_kg is not None:
        targets.with_charge(cfg.charge_mass_kg, card_in)
    sim_cfg = SimConfig(scale=cfg.scale, seed=cfg.seed, repeats=cfg.repeats, flow_votes=cfg.flow_votes,
                        camera=camera_for(cfg.video, targets.opening_m))
    # a bad storage is refused before the corner trials; a sqlite file is created only after them
    # (a refused fit leaves no study database behind), a server is connected to first
    storage = None
    if sqlite_path(url) is None:
        storage = open_storage(url, cfg.heartbeat_s, cfg.grace_s)
    check_sqlite(url)
    reach = None
    if not cfg.no_reach_check:
        from calib.fit.reach import cache_path_for, check_reach

        reach = check_reach(card_in, space, targets, sim_cfg, cfg.model, cache_path_for(url),
                            log=lambda m: _log(_stream(cfg), m))
    if storage is None:
        storage = open_storage(url, cfg.heartbeat_s, cfg.grace_s)   # only once the input is good
    name = cfg.study or (f"hopper-{targets.fingerprint()}-{cfg.scale}"
                         + ("" if cfg.model == "bonded" else f"-{cfg.model}"))
    definition = _definition(cfg, targets, space, sim_cfg, card_in, card_path, meas)
    study, created = create_or_load(storage, name, definition, make_sampler(cfg.sampler, cfg.seed))
    _log(_stream(cfg), f"targets: {targets.describe()}")
    _log(_stream(cfg), f"card in: {card_path or 'seed card (dem/cards/seed_table1.json)'}; scale {cfg.scale}; "
         f"storage {redact(url)}; study {name} ({'new' if created else 'resumed'})")
    _enqueue_cards(study, cfg.enqueue, space)
    study.set_user_attr("budget", cfg.budget())        # what `calib worker` aims at
    if reach is not None:
        study.set_user_attr("reach", reach)
    objective = make_objective(card_in, space, targets, sim_cfg, frames_dir(url, name),
                               fold_constraints=(cfg.sampler == "cmaes"))
    interrupted = False
    try:
        # the timeout counts from the fit's start: the corner trials run just now are inside it
        spent = reach.get("wall_s", 0.0) if reach and reach.get("run") else 0.0
        _optimize(study, objective, cfg.budget(), max(cfg.timeout() - spent, 1.0), _stream(cfg))
    except KeyboardInterrupt:
        interrupted = True
        sys.stderr.write(f"calib fit: interrupted; {len(finished_trials(study))} finished trials are kept in "
                         f"{redact(url)} (study {name}); rerun the same command to resume\n")
    if cfg.card_out:
        card = result_card(study, card_in, targets, space, url, cfg.video)
        if card is not None:
            card.save(cfg.card_out)
            _log(_stream(cfg), f"wrote {cfg.card_out}")
    print_summary(study, targets, space, _stream(cfg))
    if cfg.json:
        print(json.dumps(fit_summary(study, url, cfg.card_out if cfg.card_out and best_trial(study) else None,
                                     interrupted), indent=2))
    if interrupted:
        return 130
    if not finished_trials(study):
        raise MeasurementError("no trial finished")
    return 0


def run_worker(cfg: WorkerConfig) -> int:
    """Join the study of ``cfg`` and run trials until its budget; returns the exit code."""
    import optuna

    from calib.fit.objective import make_objective
    from calib.fit.space import space_from_dict
    from calib.fit.storage import frames_dir, load_existing, open_storage, redact, resolve_url
    from calib.fit.targets import TargetSet
    from calib.fit.trial import SimConfig
    from dem.io.card import card_from_dict

    quiet_optuna()
    cfg.check()
    url = resolve_url(cfg.storage)
    storage = open_storage(url, cfg.heartbeat_s, cfg.grace_s)
    study0 = load_existing(storage, cfg.study)
    d = study0.user_attrs["definition"]
    seed = cfg.seed if cfg.seed is not None else (os.getpid() * 7919) % (2**31)
    study = optuna.load_study(study_name=study0.study_name, storage=storage,
                              sampler=make_sampler(d["sampler"], seed))
    sim_cfg = SimConfig.from_dict(d["sim"])
    space = space_from_dict(d["space"])
    budget = cfg.trials or study0.user_attrs.get("budget") or DEFAULT_TRIALS
    timeout = cfg.timeout_s if cfg.timeout_s is not None else DEFAULT_TIMEOUT_S.get(sim_cfg.scale, 2700.0)
    _log(_stream(cfg), f"worker pid {os.getpid()} joined study {study.study_name} on {redact(url)}")
    objective = make_objective(card_from_dict(d["card_in"]), space, TargetSet.from_dict(d["targets"]), sim_cfg,
                               frames_dir(url, study.study_name), fold_constraints=(d["sampler"] == "cmaes"))
    interrupted = False
    try:
        _optimize(study, objective, budget, timeout, _stream(cfg))
    except KeyboardInterrupt:
        sys.stderr.write("calib worker: interrupted; finished trials are kept\n")
        interrupted = True
    if cfg.json:
        print(json.dumps(fit_summary(study, url, None, interrupted), indent=2))
    return 130 if interrupted else 0

"""Simulated anchor runs of the gap diagnosis: execute a :class:`RunSetup`, cache its result.

A run = a bed (``dem fill`` of the set-up's test spec and card, with ``fill_contact`` while
settling; cached as ``<beds>/<bed key>.npz``) and an anchor run on it (``dem anchor``'s
``run_anchor``, no plots, no checkpoints). Its result (JSON) holds the features, the surface
features, a 200 Hz copy of the force history (interval means, the samples the diagnosis compares) for the report, the particle count, the bed's solid
fraction and the wall time.

Results go to the study storage (:class:`RunStore`, an optuna study ``gap-runs`` in the same
storage as calibration trials, SQLite by default): a run found there is not simulated again, so
an interrupted diagnosis resumes where it stopped, and ``calib gap worker`` processes on other
machines pointed at the same ``--storage`` take runs of the published plan and share results.
"""
from __future__ import annotations

import math
import os
import time

import numpy as np

from calib.gap.effects.base import RunSetup
from calib.gap.features import force_features, resample, surface_features
from calib.gap.measured import phase_bounds

STUDY = "gap-runs"


def _quiet(msg: str) -> None:
    pass


def execute(setup: RunSetup, beds_dir: str, threads: int | None = 1) -> dict:
    """Fill (or reuse) the bed and run the anchor test of ``setup``; the result dict."""
    from dem.io.card import card_from_dict
    from dem.io.test_spec import test_spec_from_dict
    from dem.trials.anchor import run_anchor
    from dem.trials.bed import load_bed
    from dem.trials.fill import run_fill
    from dem.trials.replay import anchor_config_for, fill_spec_for
    import tempfile

    t0 = time.perf_counter()
    card = card_from_dict(setup.card)
    test = test_spec_from_dict(setup.test)
    os.makedirs(beds_dir, exist_ok=True)
    bed_path = os.path.join(beds_dir, f"{setup.bed_key()}.npz")
    fill_card = card.with_values(**setup.fill_contact) if setup.fill_contact else card
    fill = run_fill(bed_path, card=fill_card, spec=fill_spec_for(test, card), seed=setup.seed,
                    threads=threads, progress=False, log=_quiet)
    bed = load_bed(bed_path, card)
    cfg = anchor_config_for(test, checkpoint_every_s=0.0, **setup.anchor)
    with tempfile.TemporaryDirectory(prefix="gap-run-") as tmp:
        summary = run_anchor(tmp, bed, card=card, tool=test.tool, cfg=cfg, threads=threads,
                             progress=False, plots=False, log=_quiet)
        import pandas as pd
        frame = pd.read_csv(os.path.join(tmp, "forces.csv"))
        surf = np.load(os.path.join(tmp, "surface.npz"))
        after, x, y = surf["after_m"], surf["x_m"], surf["y_m"]
    bounds = phase_bounds(cfg)
    feats = force_features(frame, bounds)
    feats.update(surface_features(after, x, y, test))
    volume = float(np.sum(4.0 / 3.0 * math.pi * bed.rad ** 3))
    solid = volume / (bed.length * bed.width * summary["surface_z_m"])
    return {"key": setup.key(), "features": feats, "series": resample(frame),
            "particles": int(summary["particles"]), "surface_z_m": summary["surface_z_m"],
            "solid_fraction": solid, "dt_s": summary["dt_s"], "steps": summary["steps"],
            "fill_wall_s": float(fill.get("wall_s_layers", 0.0)), "run_wall_s": summary["run_wall_s"],
            "wall_s": time.perf_counter() - t0, "particles_lost": summary["particles_lost"]}


class RunStore:
    """Results of simulated runs by set-up key, kept in an optuna study (``gap-runs``) of the
    given storage: each finished run is a COMPLETE trial with user attributes ``run_key`` and
    ``result``; a run in progress is a RUNNING trial with its ``run_key`` (other workers skip it
    while its heartbeat lasts). The run plan is the study's user attribute ``plan``."""

    def __init__(self, url: str, beds_dir: str):
        from calib.fit.storage import open_storage, quiet_optuna
        import optuna
        quiet_optuna()
        self.url = url
        self.beds_dir = beds_dir
        self.storage = open_storage(url, heartbeat_s=None)   # runs are not Study.optimize trials
        self.study = optuna.create_study(study_name=STUDY, storage=self.storage, load_if_exists=True)

    def _trials(self):
        return self.study.get_trials(deepcopy=False)

    def results(self) -> dict:
        import optuna
        return {t.user_attrs["run_key"]: t.user_attrs["result"] for t in self._trials()
                if t.state == optuna.trial.TrialState.COMPLETE and "result" in t.user_attrs}

    def running(self) -> set:
        import optuna
        return {t.user_attrs.get("run_key") for t in self._trials()
                if t.state == optuna.trial.TrialState.RUNNING}

    def publish(self, setups: list[RunSetup]) -> None:
        """Add ``setups`` to the plan workers read (kept unique by key)."""
        plan = {s["key"]: s for s in self.study.user_attrs.get("plan", [])}
        for s in setups:
            plan.setdefault(s.key(), {"key": s.key(), **_setup_dict(s)})
        self.study.set_user_attr("plan", list(plan.values()))

    def plan(self) -> list[RunSetup]:
        return [_setup_from(d) for d in self.study.user_attrs.get("plan", [])]

    def run(self, setup: RunSetup, threads: int | None = 1) -> dict:
        """The result of ``setup``: from the store, or simulated now and stored."""
        key = setup.key()
        done = self.results()
        if key in done:
            return done[key]
        trial = self.claim(setup)
        try:
            result = execute(setup, self.beds_dir, threads)
        except BaseException:
            self.fail(trial)
            raise
        self.store(trial, result)
        return result

    def claim(self, setup: RunSetup):
        """A RUNNING trial that marks ``setup`` as taken."""
        trial = self.study.ask()
        trial.set_user_attr("run_key", setup.key())
        return trial

    def store(self, trial, result: dict) -> None:
        trial.set_user_attr("result", result)
        self.study.tell(trial, 0.0)

    def fail(self, trial) -> None:
        import optuna
        self.study.tell(trial, state=optuna.trial.TrialState.FAIL)


def _setup_dict(s: RunSetup) -> dict:
    return {"card": s.card, "test": s.test, "fill_contact": s.fill_contact, "anchor": s.anchor,
            "seed": s.seed}


def _setup_from(d: dict) -> RunSetup:
    return RunSetup(card=d["card"], test=d["test"], fill_contact=d.get("fill_contact", {}),
                    anchor=d.get("anchor", {}), seed=int(d.get("seed", 0)))


def run_all(store: RunStore, setups: list[RunSetup], jobs: int = 1, threads: int = 1,
            progress: bool = True, desc: str = "gap runs") -> dict:
    """Results of every set-up (key -> result), simulating the missing ones, ``jobs`` at a time
    in separate processes (each with ``threads`` threads). Results do not depend on ``jobs``."""
    store.publish(setups)
    unique = {}
    for s in setups:
        unique.setdefault(s.key(), s)
    done = store.results()
    todo = [s for k, s in unique.items() if k not in done]
    bar = None
    if progress and todo:
        from tqdm import tqdm
        bar = tqdm(total=len(todo), desc=desc, unit="run")
    try:
        if jobs <= 1 or len(todo) <= 1:
            for s in todo:
                done[s.key()] = store.run(s, threads)
                if bar is not None:
                    bar.update(1)
        else:
            _run_parallel(store, todo, jobs, threads, done, bar)
    finally:
        if bar is not None:
            bar.close()
    return {k: done[k] for k in unique}


def _execute_dict(setup_d: dict, beds_dir: str, threads: int) -> dict:
    return execute(_setup_from(setup_d), beds_dir, threads)


def _run_parallel(store, todo, jobs, threads, done, bar) -> None:
    """Simulate ``todo`` in ``jobs`` processes; this process claims and stores every run (one
    writer to the storage). Distinct beds are filled first, so two processes never fill the
    same bed at once."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor
    first_of_bed, rest = {}, []
    for s in todo:
        if s.bed_key() in first_of_bed:
            rest.append(s)
        else:
            first_of_bed[s.bed_key()] = s
    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        for batch in (list(first_of_bed.values()), rest):
            claims = [(s, store.claim(s), pool.submit(_execute_dict, _setup_dict(s), store.beds_dir, threads))
                      for s in batch]
            for s, trial, fut in claims:
                try:
                    result = fut.result()
                except BaseException:
                    store.fail(trial)
                    raise
                store.store(trial, result)
                done[s.key()] = result
                if bar is not None:
                    bar.update(1)


def work(store: RunStore, threads: int = 1, progress: bool = True, log=None) -> int:
    """``calib gap worker``: run the published plan's missing runs not taken by another worker;
    returns how many this worker ran."""
    log = log or (lambda m: None)
    n = 0
    while True:
        done, busy = store.results(), store.running()
        todo = [s for s in store.plan() if s.key() not in done and s.key() not in busy]
        if not todo:
            return n
        s = todo[0]
        log(f"run {s.key()} ({len(todo)} left)")
        store.run(s, threads)
        n += 1

"""``calib report``: a self-contained HTML page (``DIR/index.html`` + PNG figures) of a study.

Sections: the filmed frame beside the best simulated frame (both with the fitted flank lines of
the vision pipeline); targets against achieved values; the filmed against the simulated
discharge curve; the input card against the fitted card; optimisation history; parameter
importance; each parameter against the objective (slice plots); the parameter combinations that
meet the targets (scatter matrix, showing trade-offs); which parameters the targets pin down (a
response surface over all trials, :mod:`calib.fit.identify`); which extra measurement would pin down
what the hopper cannot; a table of the trials; trial counts and where the time went.  Every link
and image is a relative file in ``DIR``.  :mod:`calib.report.figures` draws, :mod:`calib.report.page`
writes the HTML.
"""
from __future__ import annotations

import json
import os

from calib.errors import MeasurementError
from calib.report.figures import (discharge_figure, frames_figure, history_figure, importance, importance_figure,
                                  scatter_matrix, slice_figure, time_figure)
from calib.report.page import (html_cards, html_counts, html_discharge, html_extra, html_frames_and_targets,
                               html_head, html_identified, html_search, html_tail, html_trials_table,
                               identification)

__all__ = ["run_report", "write_report"]


def run_report(storage: str | None, study_name: str | None, out: str, as_json: bool = False) -> int:
    """Write the report of study ``study_name`` (None: the only one) in ``storage`` (an optuna
    RDB URL; None: sqlite:///calibration.db) into the folder ``out``; print its path (as JSON
    with the study and the trial count when ``as_json``); returns the exit code."""
    from calib.fit.storage import load_existing, open_storage, quiet_optuna, resolve_url, sqlite_path

    quiet_optuna()
    url = resolve_url(storage)
    p = sqlite_path(url)
    if p is not None and not os.path.exists(p):
        raise MeasurementError(f"storage file {p!r} does not exist")
    study = load_existing(open_storage(url, heartbeat_s=60), study_name)
    path = write_report(study, url, out)
    if as_json:
        print(json.dumps({"study": study.study_name, "report": os.path.abspath(path),
                          "trials": len(study.get_trials(deepcopy=False))}, indent=2))
    else:
        print(f"wrote {path}")
    return 0


def write_report(study, url, out) -> str:
    """Write ``out/index.html``, its PNG figures and ``out/trials.json``; returns the page's path."""
    import optuna

    from calib.fit.results import acceptable_trials, best_trial
    from calib.fit.space import Param
    from dem.util.files import write_text

    os.makedirs(out, exist_ok=True)
    d = study.user_attrs["definition"]
    targets, space = d["targets"], d["space"]
    all_trials = study.get_trials(deepcopy=False)
    trials = [t for t in all_trials if t.state == optuna.trial.TrialState.COMPLETE]
    acc, best = acceptable_trials(study), best_trial(study)
    figs = {"frames": frames_figure(study, url, best, d, out)}
    how, wall = "", 0.0
    if trials:
        figs["history"] = history_figure(trials, targets, out)
        imp, how = importance(study, trials, space, targets)
        figs["importance"] = importance_figure(imp, how, out)
        figs["acceptable"] = scatter_matrix(trials, acc, space, out)
        figs["time"], _, wall = time_figure(trials, out)
        figs["slices"] = slice_figure(trials, space, out)
    figs["discharge"] = discharge_figure(d.get("measurement"), best, out)
    params = [Param(**p) for p in space]
    ident = identification(params, acc)
    from calib.fit.identify import identified_ranges

    surf = identified_ranges(trials, params, targets)
    h = []
    html_head(h.append, study, url, d)
    html_frames_and_targets(h.append, figs, best, targets)
    html_discharge(h.append, figs, d.get("measurement"))
    html_cards(h.append, d.get("card_in"), best, space)
    html_search(h.append, figs, trials, acc, ident, how)
    html_identified(h.append, surf, params)
    html_extra(h.append, acc, params, surf)
    html_trials_table(h.append, all_trials, space)
    html_counts(h.append, figs, all_trials, trials, wall)
    html_tail(h.append)
    write_text(os.path.join(out, "trials.json"), json.dumps(
        [{"number": t.number, "state": t.state.name, "value": t.value, "params": t.params,
          "user_attrs": t.user_attrs} for t in all_trials], indent=1, default=str))
    path = os.path.join(out, "index.html")
    write_text(path, "\n".join(h))
    return path



"""A study's results: its finished, acceptable and best trials, the fitted card, a summary."""
from __future__ import annotations

import datetime as _dt
import json
import math
import os
import subprocess

__all__ = ["finished_trials", "acceptable_trials", "best_trial", "result_card", "print_summary", "fit_summary",
           "measurement_summary", "code_version"]


def finished_trials(study) -> list:
    """The study's completed trials."""
    import optuna

    return [t for t in study.get_trials(deepcopy=False) if t.state == optuna.trial.TrialState.COMPLETE]


def acceptable_trials(study) -> list:
    """Completed trials that meet every target within tolerance."""
    return [t for t in finished_trials(study) if t.user_attrs.get("meets_targets")]


def best_trial(study):
    """The lowest-objective feasible trial (any completed one if none is feasible); None if none."""
    fin = finished_trials(study)
    if not fin:
        return None
    feas = [t for t in fin if t.user_attrs.get("feasible")]
    pool = feas or fin
    return min(pool, key=lambda t: (t.value if t.value is not None else math.inf))


def code_version() -> str:
    """git describe of this checkout, else the installed package version, else 'unknown'."""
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


def measurement_summary(m) -> dict:
    """The film's measurement, as stored with the study (angles deg, times s)."""
    d = m.to_dict()
    return {k: d[k] for k in ("repose_angle_deg", "repose_angle_uncertainty_deg", "repose_angle_left_deg",
                              "repose_angle_right_deg", "flowed", "flow_onset_s", "flow_end_s",
                              "discharge_duration_s", "discharge_curve", "fps", "frame_count", "source")}


def result_card(study, card_in, targets, space, url, video):
    """The fitted card: the best trial's values on the input card, with the calibration's
    provenance (targets, achieved values, acceptable ranges); None when no trial finished."""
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
    from calib.fit.identify import identified_ranges

    ident = identified_ranges(finished_trials(study), space, targets)
    # a parameter counts as pinned only where the response surfaces show it: the acceptable set
    # shows where the sampler went, and a converged sampler makes every range look narrow
    loose = [k for k, r in ident["params"].items() if not r["pinned"]] if ident["ok"] else [p.name for p in space]
    pinned_note = (f"the hopper test does not pin down {', '.join(loose) or 'nothing'} (see identified)"
                   if ident["ok"] else f"which parameters the hopper test pins was not assessed ({ident['reason']}): "
                                       f"take none of {', '.join(loose)} as identified")
    unique_note = (f"the calibration is not unique: {len(acc)} parameter combinations meet every target within "
                   f"tolerance (see acceptable_set); {pinned_note}") \
        if len(acc) > 1 else ("only the best trial meets the targets; " + pinned_note if acc else
                              "no trial met every target within tolerance: the card holds the closest trial")
    cal = {
        "method": "optuna study of DEM hopper trials measured by the calib vision pipeline",
        "study": study.study_name, "storage": redact(url),
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "code_version": code_version(),
        "video": None if not video else os.path.basename(video),
        "video_sha256": None if not video else file_sha256(video),
        "targets": targets.to_dict(),
        "achieved": {"trial": best.number, "angle_deg": a.get("angle_deg"), "angle_source": a.get("angle_source"),
                     "vision_deg": a.get("vision_deg"), "geometric_deg": a.get("geometric_deg"),
                     "flowed": a.get("flowed"), "no_flow_opening_flowed": a.get("noflow_flowed"),
                     "discharge_s": a.get("discharge_s"), "mean_rate_kg_s": a.get("mean_rate_kg_s"),
                     "n_seeds": a.get("n_seeds"),
                     "meets_targets": a.get("meets_targets"), "objective": best.value},
        "fitted": params,
        "search_space": {p.name: {"lo": p.lo, "hi": p.hi, "log": p.log} for p in space},
        "scale": study.user_attrs["definition"]["sim"]["scale"],
        "trials_finished": len(finished_trials(study)),
        "unique": len(acc) <= 1,
        "note": unique_note,
        "acceptable_ranges": ranges,
        "identified": ident,
        "not_identified": loose,
        "acceptable_set": [{"trial": t.number, **{k: float(v) for k, v in t.params.items()},
                            "angle_deg": t.user_attrs.get("angle_deg")} for t in acc][:200],
    }
    d["provenance"] = dict(d.get("provenance") or {})
    d["provenance"]["calibration"] = cal
    d["name"] = (card_in.name + "-fitted")[:80]
    return card_from_dict(d)


def print_summary(study, targets, space, out):
    """A few lines on ``out`` (None: nothing): trials finished, how many meet the targets, the best one."""
    if out is None:
        return
    fin = finished_trials(study)
    acc = acceptable_trials(study)
    best = best_trial(study)
    print(f"{len(fin)} finished trials, {len(acc)} meet the targets ({targets.describe()})", file=out)
    if best is not None:
        a = best.user_attrs
        vals = ", ".join(f"{k}={v:.4g}" for k, v in best.params.items())
        ang, geo = a.get("angle_deg"), a.get("geometric_deg")
        print(f"best trial {best.number}: angle {'-' if ang is None else f'{ang:.2f}'} deg ({a.get('angle_source')}), "
              f"geometric {'-' if geo is None else f'{geo:.2f}'}, flowed {a.get('flowed')}, "
              f"no-flow opening flowed {a.get('noflow_flowed')}; {vals}", file=out)
        if len(acc) > 1:
            print("the calibration is not unique: several parameter sets meet the targets (calib report shows them)",
                  file=out)


def fit_summary(study, url, card_out, interrupted: bool) -> dict:
    """``calib fit --json``: the study, its counts and the best trial (angles deg, times s,
    parameters in the card's units)."""
    from calib.fit.storage import redact

    best = best_trial(study)
    a = best.user_attrs if best is not None else {}
    return {"study": study.study_name, "storage": redact(url), "interrupted": interrupted,
            "trials_finished": len(finished_trials(study)), "trials_meeting_targets": len(acceptable_trials(study)),
            "card_out": card_out,
            "best": None if best is None else {
                "trial": best.number, "objective": best.value, "params": dict(best.params),
                "angle_deg": a.get("angle_deg"), "angle_source": a.get("angle_source"),
                "geometric_deg": a.get("geometric_deg"), "flowed": a.get("flowed"),
                "no_flow_opening_flowed": a.get("noflow_flowed"), "discharge_s": a.get("discharge_s"),
                "mean_rate_kg_s": a.get("mean_rate_kg_s"),
                "meets_targets": a.get("meets_targets")}}

"""``calib report``: a self-contained HTML page (``DIR/index.html`` + PNG figures) of a study.

Sections: the filmed frame beside the best simulated frame (both with the fitted flank lines of
the vision pipeline); targets against achieved values; optimisation history; parameter
importance; the parameter combinations that meet the targets (scatter matrix, showing
trade-offs); which extra measurement would pin down what the hopper cannot; trial counts and
where the time went.  Every link and image is a relative file in ``DIR``.
"""
from __future__ import annotations

import html
import json
import math
import os
import time

import numpy as np

from calib.errors import MeasurementError

__all__ = ["run_report", "write_report"]

#: what extra laboratory measurement constrains a parameter the hopper leaves open
EXTRA_MEASUREMENT = {
    "kn_N_per_m": "a stiffness measurement: oedometer (confined compression) modulus or a wave-speed "
                  "(bender element) test gives the contact stiffness the hopper hardly feels",
    "ks_N_per_m": "the shear stiffness: a small-strain shear-modulus measurement (bender elements, resonant "
                  "column) or the initial slope of a direct-shear curve",
    "bond_tensile_N": "a tensile-strength test of the cemented soil (Brazilian disc or unconfined "
                      "compression at low confinement) fixes the bond tensile strength",
    "bond_shear_N": "a direct-shear (shear box) test at low normal stress: the cohesion intercept "
                    "fixes the bond shear strength",
    "friction": "a direct-shear or triaxial test at several normal stresses: the friction angle of the "
                "failure envelope separates friction from cohesion",
    "cohesion_energy_density_J_per_m3": "an unconfined-compression or tensile test of the material as "
                                         "filmed (moisture, fines), or the cohesion intercept of a "
                                         "shear-box test at low normal stress",
    "rolling_friction": "a rotating-drum (dynamic angle) or a tilting-plane test, which weigh rolling "
                        "resistance differently from a static pile",
}


def run_report(storage: str | None, study_name: str | None, out: str) -> int:
    """Write the report of study ``study_name`` (None: the only one) in ``storage`` (an optuna
    RDB URL; None: sqlite:///calibration.db) into the folder ``out``; returns the exit code."""
    from calib.fit.storage import load_existing, open_storage, quiet_optuna, resolve_url, sqlite_path

    quiet_optuna()
    url = resolve_url(storage)
    p = sqlite_path(url)
    if p is not None and not os.path.exists(p):
        raise MeasurementError(f"storage file {p!r} does not exist")
    study = load_existing(open_storage(url, heartbeat_s=60), study_name)
    path = write_report(study, url, out)
    print(f"wrote {path}")
    return 0


# ----------------------------------------------------------------------------- figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out, name):
    fig.savefig(os.path.join(out, name), dpi=90, bbox_inches="tight")
    _plt().close(fig)
    return name


def _audit_of_image(img, px_per_m=None):
    from calib.vision.measure import measure_image, render_audit

    try:
        r = measure_image(img, px_per_m=px_per_m)
        return render_audit(r), r
    except MeasurementError:
        return img, None


def _frames_figure(study, url, best, definition, out):
    import cv2

    from calib.fit.storage import frames_dir

    plt = _plt()
    panels = []
    video = (definition.get("targets") or {}).get("source", {}).get("video")
    if video and os.path.exists(video):
        try:
            from calib.vision.measure import measure_video, render_audit

            r = measure_video(video)
            panels.append(("filmed (video, last frame, fitted flanks)", render_audit(r)))
        except MeasurementError as e:
            panels.append((f"filmed: {e}", None))
    else:
        panels.append(("filmed: no video (targets given directly)" if not video else f"filmed: {video} not found", None))
    sim_img = None
    if best is not None and best.user_attrs.get("frame"):
        f = os.path.join(frames_dir(url, study.study_name), best.user_attrs["frame"])
        if os.path.exists(f):
            sim_img = cv2.imread(f)
    if sim_img is not None:
        aud, _ = _audit_of_image(sim_img)
        panels.append((f"best simulated (trial {best.number}, fitted flanks)", aud))
    else:
        panels.append(("best simulated frame: not available on this machine", None))
    fig, axs = plt.subplots(1, 2, figsize=(12, 4.6))
    for ax, (title, img) in zip(axs, panels):
        ax.set_title(title, fontsize=10)
        ax.axis("off")
        if img is not None:
            ax.imshow(img[:, :, ::-1])
        else:
            ax.text(0.5, 0.5, "no image", ha="center", va="center")
    return _save(fig, out, "frames.png")


def _history_figure(trials, targets, out):
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4))
    n = [t.number for t in trials]
    v = [t.value for t in trials]
    feas = [bool(t.user_attrs.get("feasible")) for t in trials]
    col = ["tab:green" if t.user_attrs.get("meets_targets") else ("tab:blue" if f else "tab:red")
           for t, f in zip(trials, feas)]
    a1.scatter(n, v, c=col, s=18)
    best, run = [], math.inf
    for t, f in zip(trials, feas):
        if f and t.value is not None:
            run = min(run, t.value)
        best.append(run if math.isfinite(run) else np.nan)
    a1.plot(n, best, "k-", lw=1, label="best feasible so far")
    a1.set_yscale("symlog", linthresh=1.0)
    a1.set_xlabel("trial")
    a1.set_ylabel("objective ((angle - target)/tol)^2")
    a1.legend(fontsize=8)
    a1.set_title("optimisation history (green: meets targets, blue: feasible, red: flow constraint violated)", fontsize=9)
    ang = [t.user_attrs.get("angle_deg") for t in trials]
    geo = [t.user_attrs.get("geometric_deg") for t in trials]
    a2.scatter(n, [np.nan if x is None else x for x in ang], c=col, s=18, label="vision angle (objective)")
    a2.scatter(n, [np.nan if x is None else x for x in geo], marker="x", c="grey", s=14, label="geometric angle")
    a2.axhspan(targets["repose_deg"] - targets["repose_tol_deg"], targets["repose_deg"] + targets["repose_tol_deg"],
               color="tab:green", alpha=0.15, label="target +- tolerance")
    a2.set_xlabel("trial")
    a2.set_ylabel("repose angle (deg)")
    a2.legend(fontsize=8)
    return _save(fig, out, "history.png")


def _importance_evaluators():
    """optuna's fANOVA seeded at 0 (needs scikit-learn), else PED-ANOVA (deterministic)."""
    import optuna

    return (("fANOVA (seed 0)", lambda: optuna.importance.FanovaImportanceEvaluator(seed=0)),
            ("PED-ANOVA (deterministic)", lambda: optuna.importance.PedAnovaImportanceEvaluator()))


def _importance(study, trials, space, targets):
    """Importance of each parameter for the angle error |angle - target| (deg) of the feasible
    trials, on a study of those trials alone (so the penalties given to failed trials do not
    weigh): :func:`_importance_evaluators` in turn; |Spearman rho| when fewer than 4 qualify."""
    import optuna

    feasible = [t for t in trials if t.user_attrs.get("feasible") and t.user_attrs.get("angle_deg") is not None]
    errors = [abs(float(t.user_attrs["angle_deg"]) - float(targets["repose_deg"])) for t in feasible]
    if len(feasible) >= 4:
        scratch = optuna.create_study(direction="minimize")
        scratch.add_trials([optuna.trial.create_trial(params=t.params, distributions=t.distributions, value=e)
                            for t, e in zip(feasible, errors)])
        for how, evaluator in _importance_evaluators():
            try:
                imp = optuna.importance.get_param_importances(scratch, evaluator=evaluator())
            except (ImportError, ValueError, RuntimeError):
                continue
            if imp:
                return dict(imp), f"{how} on the angle error of {len(feasible)} feasible trials"
    from scipy.stats import spearmanr

    out = {}
    v = np.array(errors, float)
    for p in space:
        x = np.array([t.params.get(p["name"], np.nan) for t in feasible], float)
        ok = np.isfinite(x) & np.isfinite(v)
        out[p["name"]] = float(abs(spearmanr(x[ok], v[ok])[0])) if ok.sum() > 3 else 0.0
    return out, f"|Spearman rho| with the angle error of {len(feasible)} feasible trials"


def _importance_figure(imp, how, out):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3))
    names = list(imp)
    ax.barh(names, [imp[k] if np.isfinite(imp[k]) else 0 for k in names], color="tab:blue")
    ax.invert_yaxis()
    ax.set_xlabel(f"importance ({how})")
    return _save(fig, out, "importance.png")


def _scatter_matrix(trials, acc, space, out):
    plt = _plt()
    names = [p["name"] for p in space]
    logs = {p["name"]: p["log"] for p in space}
    k = len(names)
    fig, axs = plt.subplots(k, k, figsize=(2.1 * k, 2.1 * k), squeeze=False)
    accn = {t.number for t in acc}
    for i, yi in enumerate(names):
        for j, xj in enumerate(names):
            ax = axs[i][j]
            if i == j:
                vals = [t.params[xj] for t in acc if xj in t.params]
                allv = [t.params[xj] for t in trials if xj in t.params]
                bins = np.geomspace(min(allv), max(allv), 12) if logs[xj] and allv else 12
                if allv:
                    ax.hist(allv, bins=bins, color="lightgrey")
                if vals:
                    ax.hist(vals, bins=bins, color="tab:green")
            else:
                o = [t for t in trials if t.number not in accn and xj in t.params and yi in t.params]
                ax.scatter([t.params[xj] for t in o], [t.params[yi] for t in o], s=6, c="lightgrey")
                ax.scatter([t.params[xj] for t in acc], [t.params[yi] for t in acc], s=12, c="tab:green")
                if logs[yi]:
                    ax.set_yscale("log")
            if logs[xj]:
                ax.set_xscale("log")
            ax.tick_params(labelsize=5)
            from matplotlib.ticker import MaxNLocator, NullFormatter
            if logs[xj]:
                ax.xaxis.set_minor_formatter(NullFormatter())
            else:
                ax.xaxis.set_major_locator(MaxNLocator(3))
            if i != j and logs[yi]:
                ax.yaxis.set_minor_formatter(NullFormatter())
            if i != k - 1:
                ax.set_xticklabels([])
            if j != 0 and i != j:
                ax.set_yticklabels([])
            if i == k - 1:
                ax.set_xlabel(xj, fontsize=7)
            if j == 0:
                ax.set_ylabel(yi, fontsize=7)
    fig.suptitle("parameter combinations that meet the targets (green) among all finished trials (grey)", fontsize=9)
    return _save(fig, out, "acceptable.png")


def _time_figure(trials, out):
    plt = _plt()
    keys = ["fill_s", "flow_run_s", "noflow_run_s", "render_vision_s"]
    tot = {k: sum((t.user_attrs.get("times") or {}).get(k, 0.0) or 0.0 for t in trials) for k in keys}
    wall = sum(t.user_attrs.get("wall_s") or 0.0 for t in trials)
    tot["other_s"] = max(wall - sum(tot.values()), 0.0)
    fig, ax = plt.subplots(figsize=(6, 2.6))
    ax.barh(list(tot), list(tot.values()), color="tab:orange")
    ax.invert_yaxis()
    ax.set_xlabel("wall seconds, all finished trials")
    return _save(fig, out, "time.png"), tot, wall


# ----------------------------------------------------------------------------- page
def _fmt(v, nd=4):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{nd}g}"
    return html.escape(str(v))


def _trial_states(all_trials) -> dict:
    states = {}
    for t in all_trials:
        states[t.state.name.lower()] = states.get(t.state.name.lower(), 0) + 1
    return states


def _identification(params, acc) -> list:
    """Per parameter: (Param, values among acceptable trials, fraction of the range they span)."""
    ident = []
    for p in params:
        vals = [t.params[p.name] for t in acc if p.name in t.params]
        span = abs(p.normalised(max(vals)) - p.normalised(min(vals))) if len(vals) > 1 else None
        ident.append((p, vals, span))
    return ident


def _target_rows(targets, best) -> list:
    ba = best.user_attrs if best is not None else {}
    rows = [("repose angle (deg)", f"{targets['repose_deg']:.2f} +- {targets['repose_tol_deg']:.2f}",
             _fmt(ba.get("angle_deg")), _fmt(ba.get("angle_within"))),
            ("geometric angle of the same pile (deg)", "(records only)", _fmt(ba.get("geometric_deg")), ""),
            (f"flows at {targets['opening_m'] * 100:g} cm", "yes", _fmt(ba.get("flowed")),
             _fmt(bool(ba.get("flowed")) if ba else None))]
    if targets.get("no_flow_opening_m") is not None:
        nf = ba.get("noflow_flowed")
        rows.append((f"no flow at {targets['no_flow_opening_m'] * 100:g} cm", "no flow",
                     "-" if nf is None else ("flowed" if nf else "no flow"), _fmt(None if nf is None else not nf)))
    if targets.get("discharge_s") is not None:
        rows.append(("discharge duration (s)", f"{targets['discharge_s']:.3f} +- {targets['discharge_tol_s']:.3f}",
                     _fmt(ba.get("discharge_s")), _fmt(ba.get("discharge_within"))))
    return rows


def _html_head(w, study, url, d) -> None:
    name = html.escape(study.study_name)
    w("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>")
    w(f"<title>Calibration report: {name}</title>")
    w("<style>body{font-family:sans-serif;max-width:1200px;margin:1em auto;padding:0 1em}"
      "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:3px 8px;text-align:left}"
      "img{max-width:100%}.warn{color:#a40}</style></head><body>")
    w(f"<h1>Calibration report: {name}</h1>")
    w(f"<p>Storage {html.escape(_redact(url))}; scale <b>{html.escape(d['sim']['scale'])}</b>; sampler "
      f"{html.escape(d['sampler'])}; generated {time.strftime('%Y-%m-%d %H:%M:%S')}.</p>")
    w("<nav><a href='#frames'>frames</a> | <a href='#targets'>targets</a> | <a href='#history'>history</a> | "
      "<a href='#importance'>importance</a> | <a href='#acceptable'>acceptable set</a> | "
      "<a href='#extra'>extra measurement</a> | <a href='#counts'>trials and time</a></nav>")


def _html_frames_and_targets(w, figs, best, targets) -> None:
    w("<h2 id='frames'>Filmed and best simulated pile</h2>")
    w(f"<img src='{figs['frames']}' alt='filmed frame beside the best simulated frame'>")
    n_seeds = (best.user_attrs.get("n_seeds") or 1) if best is not None else 1
    if n_seeds > 1:
        w("<p>The simulated frame is the best trial's first fill (its first flowing fill when the first one jammed); the angle printed on it is that "
          f"fill's alone. The achieved values below are the mean over the trial's {n_seeds} fills "
          "(seeds).</p>")
    w("<h2 id='targets'>Targets and achieved values (best trial)</h2><table>"
      "<tr><th>quantity</th><th>target</th><th>achieved</th><th>within</th></tr>")
    for r in _target_rows(targets, best):
        w("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>")
    w("</table>")
    if best is not None:
        w("<p>Fitted values (best trial %d): %s</p>" % (best.number, ", ".join(
            f"{html.escape(k)} = {v:.4g}" for k, v in best.params.items())))


def _html_search(w, figs, trials, acc, ident, how) -> None:
    if "history" not in figs:
        w("<p class='warn'>No finished trial yet.</p>")
        return
    w(f"<h2 id='history'>Optimisation history</h2><img src='{figs['history']}' alt='optimisation history'>")
    w(f"<h2 id='importance'>Parameter importance</h2><p>Evaluator: {html.escape(how)}.</p>"
      f"<img src='{figs['importance']}' alt='parameter importance'>")
    w("<h2 id='acceptable'>Parameter combinations that meet the targets</h2>")
    if not acc:
        w(f"<p class='warn'><b>No trial met the targets</b> ({len(trials)} finished). The best trial above is the "
          "closest; its achieved values show which target it misses. The trials searched so far:</p>")
        w(f"<img src='{figs['acceptable']}' alt='scatter matrix of the trials searched'>")
        return
    w(f"<p>{len(acc)} of {len(trials)} finished trials meet every target within tolerance. "
      + ("<b>The calibration is not unique</b>: the scatter matrix shows the trade-offs (e.g. friction "
         "against bond strength) along which the hopper test cannot tell the combinations apart.</p>"
         if len(acc) > 1 else "</p>"))
    w(f"<img src='{figs['acceptable']}' alt='scatter matrix of acceptable parameter combinations'>")
    w("<table><tr><th>parameter</th><th>search range</th><th>acceptable range</th><th>fraction of range</th></tr>")
    for p, vals, span in ident:
        w(f"<tr><td>{p.name}</td><td>{p.lo:.3g} - {p.hi:.3g}{' (log)' if p.log else ''}</td>"
          f"<td>{(f'{min(vals):.3g} - {max(vals):.3g}') if vals else '-'}</td><td>{_fmt(span, 2)}</td></tr>")
    w("</table>")


def _html_extra(w, acc, ident, params) -> None:
    w("<h2 id='extra'>Which extra measurement would pin down what the hopper cannot</h2><ul>")
    if not acc:
        w("<li>Nothing met the targets, so nothing is pinned yet: widen the search space or check the "
          "targets before asking for extra measurements.</li></ul>")
        return
    loose = [p.name for p, v, s in ident if s is not None and s > 0.3] or \
        ([p.name for p in params] if len(acc) <= 1 else [])
    for name in loose:
        w(f"<li><b>{html.escape(name)}</b> (acceptable values span much of its range): "
          f"{html.escape(EXTRA_MEASUREMENT.get(name, 'an independent test sensitive to it'))}</li>")
    if not loose:
        w("<li>Every searched parameter is confined to a narrow part of its range by the hopper test.</li>")
    w("</ul>")


def _html_counts(w, figs, all_trials, trials, wall) -> None:
    walls = [t.user_attrs.get("wall_s") or 0.0 for t in trials]
    t_first = min((t.datetime_start for t in all_trials if t.datetime_start), default=None)
    t_last = max((t.datetime_complete for t in all_trials if t.datetime_complete), default=None)
    span_s = (t_last - t_first).total_seconds() if t_first and t_last else 0.0
    per_hour = (len(trials) / span_s * 3600.0) if span_s > 0 else None
    w("<h2 id='counts'>Trial counts and times</h2><table>")
    for k, v in sorted(_trial_states(all_trials).items()):
        w(f"<tr><td>{html.escape(k)}</td><td>{v}</td></tr>")
    w(f"<tr><td>wall time per finished trial (mean / max, s)</td><td>{_fmt(float(np.mean(walls)) if walls else None)} / "
      f"{_fmt(float(np.max(walls)) if walls else None)}</td></tr>")
    w(f"<tr><td>study span (s) / finished trials per hour</td><td>{span_s:.0f} / {_fmt(per_hour, 3)}</td></tr>")
    fails = [t for t in trials if t.user_attrs.get("failure")]
    w(f"<tr><td>runs that failed or went unstable (scored, kept)</td><td>{len(fails)}</td></tr></table>")
    for t in fails[:10]:
        w(f"<p class='warn'>trial {t.number}: {html.escape(str(t.user_attrs.get('failure')))}</p>")
    if "time" in figs:
        w(f"<p>Where the time goes (sum over finished trials, {wall:.0f} s in all):</p><img src='{figs['time']}' alt='time split'>")


def _html_tail(w) -> None:
    w("<h2>All finished trials</h2><p><a href='trials.json'>trials.json</a> holds every trial's parameters and records.</p>")
    w("<script>window.addEventListener('load',function(){var im=document.images,ok=0,bad=0;"
      "for(var i=0;i<im.length;i++){if(im[i].complete&&im[i].naturalWidth>0)ok++;else bad++;}"
      "document.body.setAttribute('data-images-ok',ok);document.body.setAttribute('data-images-broken',bad);});</script>")
    w("</body></html>")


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
    figs = {"frames": _frames_figure(study, url, best, d, out)}
    how, wall = "", 0.0
    if trials:
        figs["history"] = _history_figure(trials, targets, out)
        imp, how = _importance(study, trials, space, targets)
        figs["importance"] = _importance_figure(imp, how, out)
        figs["acceptable"] = _scatter_matrix(trials, acc, space, out)
        figs["time"], _, wall = _time_figure(trials, out)
    params = [Param(**p) for p in space]
    ident = _identification(params, acc)
    h = []
    _html_head(h.append, study, url, d)
    _html_frames_and_targets(h.append, figs, best, targets)
    _html_search(h.append, figs, trials, acc, ident, how)
    _html_extra(h.append, acc, ident, params)
    _html_counts(h.append, figs, all_trials, trials, wall)
    _html_tail(h.append)
    write_text(os.path.join(out, "trials.json"), json.dumps(
        [{"number": t.number, "state": t.state.name, "value": t.value, "params": t.params,
          "user_attrs": t.user_attrs} for t in all_trials], indent=1, default=str))
    path = os.path.join(out, "index.html")
    write_text(path, "\n".join(h))
    return path


def _redact(url):
    from calib.fit.storage import redact

    return redact(url)

"""The report's figures (PNG files in the report folder); each function returns the file's name
(or None where it has nothing to draw).

Angles in degrees, times in seconds, parameters in the card's SI units.
"""
from __future__ import annotations

import math
import os

import numpy as np

from calib.errors import MeasurementError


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


def frames_figure(study, url, best, definition, out):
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


def history_figure(trials, targets, out):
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


def importance_evaluators():
    """optuna's fANOVA seeded at 0 (needs scikit-learn), else PED-ANOVA (deterministic)."""
    import optuna

    return (("fANOVA (seed 0)", lambda: optuna.importance.FanovaImportanceEvaluator(seed=0)),
            ("PED-ANOVA (deterministic)", lambda: optuna.importance.PedAnovaImportanceEvaluator()))


def importance(study, trials, space, targets):
    """Importance of each parameter for the angle error |angle - target| (deg) of the feasible
    trials, on a study of those trials alone (so the penalties given to failed trials do not
    weigh): :func:`importance_evaluators` in turn; |Spearman rho| when fewer than 4 qualify."""
    import optuna

    feasible = [t for t in trials if t.user_attrs.get("feasible") and t.user_attrs.get("angle_deg") is not None]
    errors = [abs(float(t.user_attrs["angle_deg"]) - float(targets["repose_deg"])) for t in feasible]
    if len(feasible) >= 4:
        scratch = optuna.create_study(direction="minimize")
        scratch.add_trials([optuna.trial.create_trial(params=t.params, distributions=t.distributions, value=e)
                            for t, e in zip(feasible, errors)])
        for how, evaluator in importance_evaluators():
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


def importance_figure(imp, how, out):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3))
    names = list(imp)
    ax.barh(names, [imp[k] if np.isfinite(imp[k]) else 0 for k in names], color="tab:blue")
    ax.invert_yaxis()
    ax.set_xlabel(f"importance ({how})")
    return _save(fig, out, "importance.png")


def scatter_matrix(trials, acc, space, out):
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


def time_figure(trials, out):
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


def slice_figure(trials, space, out):
    """Each searched parameter against the objective, one panel each (optuna's slice plot):
    green meets the targets, blue feasible, red violates the flow constraints."""
    plt = _plt()
    k = len(space)
    cols = min(k, 3)
    rows = (k + cols - 1) // cols
    fig, axs = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
    col = ["tab:green" if t.user_attrs.get("meets_targets") else
           ("tab:blue" if t.user_attrs.get("feasible") else "tab:red") for t in trials]
    for ax, p in zip(axs.ravel(), space):
        x = [t.params.get(p["name"], np.nan) for t in trials]
        ax.scatter(x, [t.value for t in trials], c=col, s=14)
        ax.set_yscale("symlog", linthresh=1.0)
        if p["log"]:
            from matplotlib.ticker import NullFormatter

            ax.set_xscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlim(p["lo"], p["hi"])
        ax.set_xlabel(p["name"], fontsize=8)
        ax.set_ylabel("objective", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axs.ravel()[k:]:
        ax.axis("off")
    fig.suptitle("each parameter against the objective ((angle - target)/tol)^2 + penalties; "
                 "green: meets targets, blue: feasible, red: flow constraint violated", fontsize=9)
    fig.tight_layout()
    return _save(fig, out, "slices.png")


def discharge_figure(measurement, best, out):
    """The film's relative discharge curve (pile area grown, from the video) beside the best
    trial's discharged mass fraction, both from the flow's onset (s).  None when neither exists."""
    filmed = (measurement or {}).get("discharge_curve")
    sim = best.user_attrs.get("discharge_curve") if best is not None else None
    if not filmed and not sim:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 3.4))
    if filmed:
        t0 = (measurement or {}).get("flow_onset_s") or 0.0
        ax.plot(np.asarray(filmed["t_s"]) - t0, filmed["relative"], "k-", lw=1.5,
                label="filmed: pile area grown (vision, relative)")
    if sim:
        ax.plot(sim["t_s"], sim["relative"], "-", color="tab:blue", lw=1.5,
                label=f"simulated, trial {best.number}: mass out of the hopper (relative)")
    ax.set_xlabel("time from the flow's onset (s)")
    ax.set_ylabel("fraction of the final value")
    ax.set_ylim(-0.05, 1.1)
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    return _save(fig, out, "discharge.png")

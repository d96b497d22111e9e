"""The report's HTML page: one function per section, each writing through ``w`` (a line sink).

Units: angles in degrees, times in seconds, parameters in the card's SI units (named in the
parameter's name, e.g. ``kn_N_per_m``).
"""
from __future__ import annotations

import html
import time

import numpy as np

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


def fmt(v, nd=4):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{nd}g}"
    return html.escape(str(v))


def trial_states(all_trials) -> dict:
    states = {}
    for t in all_trials:
        states[t.state.name.lower()] = states.get(t.state.name.lower(), 0) + 1
    return states


def identification(params, acc) -> list:
    """Per parameter: (Param, values among acceptable trials, fraction of the range they span)."""
    ident = []
    for p in params:
        vals = [t.params[p.name] for t in acc if p.name in t.params]
        span = abs(p.normalised(max(vals)) - p.normalised(min(vals))) if len(vals) > 1 else None
        ident.append((p, vals, span))
    return ident


def target_rows(targets, best) -> list:
    ba = best.user_attrs if best is not None else {}
    rows = [("repose angle (deg)", f"{targets['repose_deg']:.2f} +- {targets['repose_tol_deg']:.2f}",
             fmt(ba.get("angle_deg")), fmt(ba.get("angle_within"))),
            ("geometric angle of the same pile (deg)", "(records only)", fmt(ba.get("geometric_deg")), ""),
            (f"flows at {targets['opening_m'] * 100:g} cm", "yes", fmt(ba.get("flowed")),
             fmt(bool(ba.get("flowed")) if ba else None))]
    if targets.get("no_flow_opening_m") is not None:
        nf = ba.get("noflow_flowed")
        rows.append((f"no flow at {targets['no_flow_opening_m'] * 100:g} cm", "no flow",
                     "-" if nf is None else ("flowed" if nf else "no flow"), fmt(None if nf is None else not nf)))
    if targets.get("discharge_s") is not None:
        rows.append(("discharge duration (s)", f"{targets['discharge_s']:.3f} +- {targets['discharge_tol_s']:.3f}",
                     fmt(ba.get("discharge_s")), fmt(ba.get("discharge_within"))))
    if targets.get("mean_rate_kg_s") is not None:
        rows.append(("mean discharge rate (kg/s; charge / duration)",
                     f"{targets['mean_rate_kg_s']:.4g} +- {targets['mean_rate_tol_kg_s']:.2g}",
                     fmt(ba.get("mean_rate_kg_s")), fmt(ba.get("mean_rate_within"))))
    return rows


def html_head(w, study, url, d) -> None:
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
      "<a href='#discharge'>discharge</a> | <a href='#cards'>cards</a> | "
      "<a href='#importance'>importance</a> | <a href='#slices'>slices</a> | <a href='#acceptable'>acceptable set</a> | "
      "<a href='#identified'>identified</a> | "
      "<a href='#extra'>extra measurement</a> | <a href='#trials'>trials</a> | <a href='#counts'>counts and time</a></nav>")


def html_frames_and_targets(w, figs, best, targets) -> None:
    w("<h2 id='frames'>Filmed and best simulated pile</h2>")
    w(f"<img src='{figs['frames']}' alt='filmed frame beside the best simulated frame'>")
    n_seeds = (best.user_attrs.get("n_seeds") or 1) if best is not None else 1
    if n_seeds > 1:
        w("<p>The simulated frame is the best trial's first fill (its first flowing fill when the first one jammed); the angle printed on it is that "
          f"fill's alone. The achieved values below are the mean over the trial's {n_seeds} fills "
          "(seeds).</p>")
    w("<h2 id='targets'>Targets and achieved values (best trial)</h2><table>"
      "<tr><th>quantity</th><th>target</th><th>achieved</th><th>within</th></tr>")
    for r in target_rows(targets, best):
        w("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>")
    w("</table>")
    if best is not None:
        w("<p>Fitted values (best trial %d): %s</p>" % (best.number, ", ".join(
            f"{html.escape(k)} = {v:.4g}" for k, v in best.params.items())))


def html_search(w, figs, trials, acc, ident, how) -> None:
    if "history" not in figs:
        w("<p class='warn'>No finished trial yet.</p>")
        return
    w(f"<h2 id='history'>Optimisation history</h2><img src='{figs['history']}' alt='optimisation history'>")
    w(f"<h2 id='importance'>Parameter importance</h2><p>Evaluator: {html.escape(how)}.</p>"
      f"<img src='{figs['importance']}' alt='parameter importance'>")
    w(f"<h2 id='slices'>Each parameter against the objective</h2><img src='{figs['slices']}' alt='slice plots'>")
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
    w("<p>The acceptable ranges below show where the sampler went, not where else the targets could be met "
      "(a sampler that settled in one corner of a trade-off makes every range look narrow): "
      "<a href='#identified'>which parameters the targets pin down</a> answers that.</p>")
    w("<table><tr><th>parameter</th><th>search range</th><th>acceptable range</th><th>fraction of range</th></tr>")
    for p, vals, span in ident:
        w(f"<tr><td>{p.name}</td><td>{p.lo:.3g} - {p.hi:.3g}{' (log)' if p.log else ''}</td>"
          f"<td>{(f'{min(vals):.3g} - {max(vals):.3g}') if vals else '-'}</td><td>{fmt(span, 2)}</td></tr>")
    w("</table>")


def html_identified(w, surf, params) -> None:
    """Per parameter, where the targets could be met (:mod:`calib.fit.identify`)."""
    from calib.fit.identify import PINNED_FRACTION

    w("<h2 id='identified'>Which parameters the targets pin down</h2>")
    if not surf["ok"]:
        w(f"<p class='warn'>Not assessed: {html.escape(surf['reason'])}.</p>")
        return
    w(f"<p>From {html.escape(surf['reason'])}: the part of each parameter's search range where some "
      "combination of the others still meets every target used within its tolerance (widened by each "
      f"surface's residual). Pinned: at most {PINNED_FRACTION:.0%} of the range. Unlike the acceptable set "
      "above, this does not depend on where the sampler went; the flow constraints are not in it.</p>")
    w("<table><tr><th>parameter</th><th>search range</th><th>identified range</th><th>fraction of range</th>"
      "<th>angle change over the range (deg)</th><th>verdict</th></tr>")
    for p in params:
        r = surf["params"].get(p.name)
        if r is None:
            continue
        rng = "-" if r["lo"] is None else f"{r['lo']:.3g} - {r['hi']:.3g}"
        verdict = "pinned" if r["pinned"] else "<b class='warn'>not pinned</b>"
        w(f"<tr><td>{html.escape(p.name)}</td><td>{p.lo:.3g} - {p.hi:.3g}{' (log)' if p.log else ''}</td>"
          f"<td>{rng}</td><td>{fmt(r['fraction_of_search_range'], 2)}</td><td>{fmt(r['slope_deg'], 3)}</td>"
          f"<td>{verdict}</td></tr>")
    w("</table>")


def html_extra(w, acc, params, surf) -> None:
    w("<h2 id='extra'>Which extra measurement would pin down what the hopper cannot</h2><ul>")
    if not acc:
        w("<li>Nothing met the targets, so nothing is pinned yet: widen the search space or check the "
          "targets before asking for extra measurements.</li></ul>")
        return
    if surf["ok"]:
        loose = [name for name, r in surf["params"].items() if not r["pinned"]]
    else:   # not assessed: the acceptable set's spans show where the sampler went, not what is pinned
        loose = [p.name for p in params]
    for name in loose:
        why = "not pinned by the targets" if surf["ok"] else "not shown to be pinned"
        w(f"<li><b>{html.escape(name)}</b> ({why}): "
          f"{html.escape(EXTRA_MEASUREMENT.get(name, 'an independent test sensitive to it'))}</li>")
    if not loose:
        w("<li>Every searched parameter is confined to a narrow part of its range by the hopper test.</li>")
    w("</ul>")


def html_counts(w, figs, all_trials, trials, wall) -> None:
    walls = [t.user_attrs.get("wall_s") or 0.0 for t in trials]
    t_first = min((t.datetime_start for t in all_trials if t.datetime_start), default=None)
    t_last = max((t.datetime_complete for t in all_trials if t.datetime_complete), default=None)
    span_s = (t_last - t_first).total_seconds() if t_first and t_last else 0.0
    per_hour = (len(trials) / span_s * 3600.0) if span_s > 0 else None
    w("<h2 id='counts'>Trial counts and times</h2><table>")
    for k, v in sorted(trial_states(all_trials).items()):
        w(f"<tr><td>{html.escape(k)}</td><td>{v}</td></tr>")
    w(f"<tr><td>wall time per finished trial (mean / max, s)</td><td>{fmt(float(np.mean(walls)) if walls else None)} / "
      f"{fmt(float(np.max(walls)) if walls else None)}</td></tr>")
    w(f"<tr><td>study span (s) / finished trials per hour</td><td>{span_s:.0f} / {fmt(per_hour, 3)}</td></tr>")
    fails = [t for t in trials if t.user_attrs.get("failure")]
    w(f"<tr><td>runs that failed or went unstable (scored, kept)</td><td>{len(fails)}</td></tr></table>")
    for t in fails[:10]:
        w(f"<p class='warn'>trial {t.number}: {html.escape(str(t.user_attrs.get('failure')))}</p>")
    if "time" in figs:
        w(f"<p>Where the time goes (sum over finished trials, {wall:.0f} s in all):</p><img src='{figs['time']}' alt='time split'>")


def html_tail(w) -> None:
    w("<script>window.addEventListener('load',function(){var im=document.images,ok=0,bad=0;"
      "for(var i=0;i<im.length;i++){if(im[i].complete&&im[i].naturalWidth>0)ok++;else bad++;}"
      "document.body.setAttribute('data-images-ok',ok);document.body.setAttribute('data-images-broken',bad);});</script>")
    w("</body></html>")


def html_discharge(w, figs, measurement) -> None:
    w("<h2 id='discharge'>Filmed and simulated discharge</h2>")
    if not figs.get("discharge"):
        w("<p>No discharge curve: the targets were given without a video and no trial flowed.</p>")
        return
    w("<p>The film's curve is the pile's area grown (vision, relative to its final area); the "
      "simulation's is the mass out of the hopper (relative to its final value); both from the flow's "
      "onset. They are different observables of one discharge: compare their shapes and "
      "durations, not their values point by point.</p>")
    m = measurement or {}
    if m.get("discharge_duration_s") is not None:
        w(f"<p>Filmed discharge duration {m['discharge_duration_s']:.3f} s.</p>")
    w(f"<img src='{figs['discharge']}' alt='filmed against simulated discharge curve'>")


def html_cards(w, card_in: dict, best, space) -> None:
    """The input card's value of each searched parameter beside the fitted (best trial's) one."""
    w("<h2 id='cards'>Input card and fitted card</h2>")
    if best is None:
        w("<p class='warn'>No trial finished: there is no fitted card.</p>")
        return
    contact = (card_in or {}).get("contact", {})
    w("<table><tr><th>parameter</th><th>input card</th><th>fitted (trial %d)</th><th>change</th>"
      "<th>search range</th></tr>" % best.number)
    for p in space:
        a, b = contact.get(p["name"]), best.params.get(p["name"])
        ch = "-" if not a or b is None else (f"x {b / a:.3g}" if p["log"] else f"{100 * (b / a - 1):+.1f} %")
        w(f"<tr><td>{html.escape(p['name'])}</td><td>{fmt(a)}</td><td>{fmt(b)}</td><td>{ch}</td>"
          f"<td>{p['lo']:.3g} - {p['hi']:.3g}{' (log)' if p['log'] else ''}</td></tr>")
    w("</table><p>Parameters not searched keep the input card's values; the fitted card "
      "(<code>calib fit --card-out</code>) records the calibration's provenance.</p>")


def html_trials_table(w, all_trials, space) -> None:
    """Every trial: state, objective, angles (deg), flow, targets met, parameters."""
    names = [p["name"] for p in space]
    w("<h2 id='trials'>All trials</h2><p><a href='trials.json'>trials.json</a> holds every trial's "
      "parameters and records.</p><table><tr><th>trial</th><th>state</th><th>objective</th>"
      "<th>angle (deg)</th><th>geometric (deg)</th><th>flowed</th><th>meets targets</th>"
      + "".join(f"<th>{html.escape(n)}</th>" for n in names) + "</tr>")
    for t in all_trials:
        a = t.user_attrs
        cls = " class='warn'" if a.get("failure") else ""
        w(f"<tr{cls}><td>{t.number}</td><td>{t.state.name.lower()}</td><td>{fmt(t.value)}</td>"
          f"<td>{fmt(a.get('angle_deg'))}</td><td>{fmt(a.get('geometric_deg'))}</td><td>{fmt(a.get('flowed'))}</td>"
          f"<td>{fmt(a.get('meets_targets'))}</td>" + "".join(f"<td>{fmt(t.params.get(n))}</td>" for n in names)
          + "</tr>")
    w("</table>")


def _redact(url):
    from calib.fit.storage import redact

    return redact(url)

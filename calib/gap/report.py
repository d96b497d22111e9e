"""``DIR/index.html`` of ``calib gap``: forces along the path per phase, residuals, fingerprints,
ranking and the before/after table, with PNG figures beside it (no external resources)."""
from __future__ import annotations

import html
import math
import os

import numpy as np

from calib.gap.features import BY_NAME, phase_of
from dem.util.files import write_text


def _fmt(v, unit="") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, (int, float)):
        a = abs(v)
        s = f"{v:.3g}" if (a >= 1e-3 or a == 0) and a < 1e4 else f"{v:.2e}"
        return f"{s} {unit}".strip()
    return html.escape(str(v))


def _table(head: list[str], rows: list[list]) -> str:
    h = "".join(f"<th>{html.escape(c)}</th>" for c in head)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{h}</tr>{body}</table>"


def _force_figure(path, measured_frames, series_base, series_first, bounds, first_name):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    panels = (("insertion", "z_m", "perpendicular_N", "tool depth below start (m)", "perpendicular (N)"),
              ("drag", "x_m", "holding_N", "x (m, drag +x)", "holding (N)"),
              ("retraction", "z_m", "perpendicular_N", "tool height above lowest (m)", "perpendicular (N)"))
    for a, (phase, xcol, ycol, xl, yl) in zip(ax, panels):
        def xy(frame):
            t = np.asarray(frame["t_s"], float)
            sel = phase_of(t, bounds) == phase
            x = np.asarray(frame[xcol], float)[sel]
            if phase == "insertion":
                x = x[0] - x if x.size else x
            elif phase == "retraction" and x.size:
                x = x - x.min()
            return x, np.asarray(frame[ycol], float)[sel]
        for k, f in enumerate(measured_frames):
            a.plot(*xy(f), color="0.55", lw=0.7, label="measured" if k == 0 else None)
        a.plot(*xy(series_base), color="tab:blue", lw=1.2, label="simulated (card)")
        if series_first is not None:
            a.plot(*xy(series_first), color="tab:red", lw=1.2, label=f"+ {first_name}")
        a.set_title(phase)
        a.set_xlabel(xl)
        a.set_ylabel(yl)
        a.axhline(0, color="k", lw=0.4)
    ax[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _residual_figure(path, gap):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = gap["shrink"].get("first", {}).get("fit") or []
    names = [r["name"] for r in rows] or [f["name"] for f in gap["features"]]
    zb = [r["z_before"] for r in rows] if rows else [f["z"] for f in gap["features"]]
    za = [r["z_after"] for r in rows] if rows else None
    y = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(8, 0.4 * len(names) + 1.2))
    ax.barh(y + 0.2, zb, 0.4, label="card", color="tab:blue")
    if za is not None:
        ax.barh(y - 0.2, za, 0.4, label=f"+ {gap['shrink']['first']['effects'][0]}", color="tab:red")
    ax.set_yticks(y, names)
    ax.axvline(0, color="k", lw=0.6)
    ax.set_xlabel("gap (measured - simulated) / sigma")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


_SCRIPT = """<script>window.addEventListener('load',function(){var ok=0,bad=0;
document.querySelectorAll('img').forEach(function(i){(i.complete&&i.naturalWidth>0)?ok++:bad++;});
document.body.setAttribute('data-images-ok',ok);document.body.setAttribute('data-images-broken',bad);});
</script>"""


def write_report(out_dir: str, gap: dict, measured_frames, series_base, series_first, bounds) -> str:
    """Write ``out_dir/index.html`` and its figures; returns the page's path."""
    _force_figure(os.path.join(out_dir, "forces.png"), measured_frames, series_base, series_first,
                  bounds, gap["effects"][0]["name"] if gap["effects"] else "")
    _residual_figure(os.path.join(out_dir, "residuals.png"), gap)
    feats = _table(["feature", "phase", "measured", "sd", "simulated", "ratio", "z"],
                   [[f["name"], f["phase"], _fmt(f["measured"], f["unit"]), _fmt(f["measured_sd"], f["unit"]),
                     _fmt(f["simulated"], f["unit"]), _fmt(f["ratio"]), _fmt(f["z"])] for f in gap["features"]])
    used = [f["name"] for f in gap["features"]]
    sig = {f["name"]: f["sigma"] for f in gap["features"]}
    fp_rows = []
    for e in gap["effects"]:
        pred = e.get("prediction") or {}
        fp_rows.append([e["name"], _fmt(e["magnitude"], e["magnitude_unit"])] +
                       [_fmt((pred.get(n, float("nan")) - f["simulated"]) / sig[n])
                        for n, f in zip(used, gap["features"])])
    fingerprint = _table(["effect", "fitted magnitude"] + used, fp_rows)
    ranking = _table(["rank", "effect", "score", "chi2", "magnitude", "explains"],
                     [[e["rank"], e["name"], _fmt(e["score"]), _fmt(e["chi2"]),
                       _fmt(e["magnitude"], e["magnitude_unit"]), ", ".join(e["explains"])]
                      for e in gap["effects"]])
    parts = []
    for label, item in gap["shrink"].items():
        rows = [[r["name"], _fmt(r["gap_before"], BY_NAME[r["name"]].unit), _fmt(r["gap_after"], BY_NAME[r["name"]].unit),
                 _fmt(r["z_before"]), _fmt(r["z_after"])] for r in item["fit"]]
        parts.append(f"<h3>{html.escape(' + '.join(item['effects']))} at "
                     f"{html.escape(', '.join(_fmt(m) for m in item['magnitudes']))}: "
                     f"{_fmt(100 * item['fit_gap_closed'])} % of the gap closed on the fitting data"
                     + (f", {_fmt(100 * item['holdout_gap_closed'])} % on the held-out test"
                        if "holdout_gap_closed" in item else "") + "</h3>")
        parts.append(_table(["feature", "gap before", "gap after", "z before", "z after"], rows))
        if "holdout" in item:
            parts.append("<p>held-out test</p>" + _table(
                ["feature", "gap before", "gap after", "z before", "z after"],
                [[r["name"], _fmt(r["gap_before"]), _fmt(r["gap_after"]), _fmt(r["z_before"]),
                  _fmt(r["z_after"])] for r in item["holdout"]]))
    indist = "".join(f"<li>{html.escape(' and '.join(d['effects']))}: {html.escape(d['separate_by']['advice'])}"
                     + (f" ({html.escape(d['separate_by']['feature'])}, "
                        f"{_fmt(d['separate_by']['separation_sigma'])} sigma apart)" if d['separate_by'].get('feature') else "")
                     + "</li>" for d in gap["indistinguishable"]) or "<li>none</li>"
    detect_rows = [[d["name"]] + [
        f"{_fmt(sd['end'], d['unit'])}: chi2 {_fmt(sd['chi2_at_end'])}, "
        + (f"seen from {_fmt(sd['detectable_from'], d['unit'])}" if sd["detectable_from"] is not None else "not seen")
        for sd in d["sides"]] + [""] * (2 - len(d["sides"])) + ["yes" if d["detectable"] else "NO"]
        for d in gap.get("detectability", [])]
    detect = _table(["effect", "design end (side 1)", "design end (side 2)", "detectable"], detect_rows)
    thr = gap["detectability"][0]["threshold_chi2"] if gap.get("detectability") else float("nan")
    warn = "".join(f"<li>{html.escape(w)}</li>" for w in gap["warnings"] + gap["assumptions"]) or "<li>none</li>"
    hop = gap.get("hopper") or {}
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>Gap diagnosis</title>
<style>body{{font-family:sans-serif;max-width:1200px;margin:1em auto}}table{{border-collapse:collapse}}
td,th{{border:1px solid #bbb;padding:2px 6px;font-size:13px}}</style></head><body>
<h1>Gap diagnosis: {html.escape(gap['card'])} on test {html.escape(gap['test'])}</h1>
<p>{html.escape(gap['ranking']['statement'])}</p>
<h2 id="forces">Measured and simulated forces along the path</h2><img src="forces.png" alt="forces">
<h2 id="features">Features</h2>{feats}
<h2 id="residuals">Residuals</h2><img src="residuals.png" alt="residuals">
<h2 id="ranking">Ranking</h2>{ranking}
<h2 id="fingerprints">Fingerprints (change of each feature at the fitted magnitude, in sigma)</h2>{fingerprint}
<h2 id="shrink">Before and after</h2>{''.join(parts)}
<h2 id="indistinguishable">Indistinguishable effects</h2><ul>{indist}</ul>
<h2 id="detectability">What this test can detect</h2><p>chi2 of the gap each effect alone would make,
against these data's uncertainties; detectable from the magnitude where it reaches {_fmt(thr)}
(what noise alone exceeds once in a thousand).</p>{detect}
<h2 id="hopper">Hopper calibration</h2><p>{html.escape(str(hop.get('statement', hop)))}</p>
<h2 id="warnings">Warnings and assumptions</h2><ul>{warn}</ul>
<p>Runs: {gap['runs']['count']} simulated anchor runs ({gap['runs']['new']} new this time), {_fmt(gap['runs']['wall_s'], 's')} of simulation in all.</p>
{_SCRIPT}</body></html>"""
    path = os.path.join(out_dir, "index.html")
    write_text(path, page)
    return path

"""Figures and tables of a ``calib gap selfcheck`` result: confusion matrix, recovered vs true
magnitude, held-out gap closed per case (``selfcheck.png``); the screen of drawable effects and
the cases as markdown tables (``tables.md``).

    python studies/gap_selfcheck/plot.py --result DIR/selfcheck.json --out studies/gap_selfcheck
"""
from __future__ import annotations

import argparse
import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _g(v) -> str:
    return "-" if v is None else f"{v:.3g}"


def tables(d: dict) -> str:
    """Markdown: the screen (one row per effect side) and the cases (one row each)."""
    out = []
    if d.get("screen"):
        out += ["| effect | design end | weakest drawn magnitude | chi2 there | of which seed noise (expected) "
                "| chi2 without it | threshold | drawn |", "|---|---|---|---|---|---|---|---|"]
        out += [f"| {r['effect']} | {_g(r['end'])} | {_g(r['weakest_drawn'])} | {r['chi2']:.1f} | "
                f"{r.get('noise_chi2', float('nan')):.1f} | {r.get('chi2_debiased', float('nan')):.1f} | "
                f"{r['threshold_chi2']:.1f} | {'yes' if r['drawable'] else 'no'} |" for r in d["screen"]]
        out.append("")
    out += ["| case | true effect | true magnitude | first ranked | recovered | right | flagged (truth) "
            "| gap chi2 | fit gap closed (%) | held-out closed (%) | held-out excess closed (%) |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    for i, c in enumerate(d["cases"]):
        right = c["first_ranked"] == c["true_effect"]
        tied = c["indistinguishable_from"]
        flag = (f"{len(tied)} ({'truth in' if right or c['true_effect'] in tied else 'truth NOT in'})"
                if tied else "0")
        pct = (lambda v: "-" if v is None else f"{100 * v:.0f}")
        out.append(f"| {i} | {c['true_effect']} | {_g(c['true_magnitude'])} | {c['first_ranked']} | "
                   f"{_g(c['recovered_magnitude'])} | {'yes' if right else 'no'} | {flag} | "
                   f"{_g(c.get('gap_chi2'))} | {pct(c['fit_gap_closed'])} | {pct(c['holdout_gap_closed'])} | "
                   f"{pct(c.get('holdout_excess_closed'))} |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--result", required=True)
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    d = json.load(open(a.result))
    names = d["effects"]
    cases = d["cases"]
    mat = np.array([[d["confusion"][t][q] for q in names] for t in names], float)
    fig, ax = plt.subplots(1, 3, figsize=(17, 5))
    ax[0].imshow(mat, cmap="Blues")
    for i in range(len(names)):
        for j in range(len(names)):
            if mat[i, j]:
                ax[0].text(j, i, int(mat[i, j]), ha="center", va="center")
    ax[0].set_xticks(range(len(names)), names, rotation=60, ha="right", fontsize=8)
    ax[0].set_yticks(range(len(names)), names, fontsize=8)
    ax[0].set_xlabel("first ranked")
    ax[0].set_ylabel("true effect")
    ax[0].set_title(f"confusion ({100 * d['accuracy']:.0f} % right, {len(cases)} cases)")
    right = [c for c in cases if c["first_ranked"] == c["true_effect"]]
    errs = [c["magnitude_error"] for c in right]
    ax[1].bar(range(len(right)), errs, color="tab:green")
    ax[1].set_xticks(range(len(right)), [f"{c['true_effect'][:10]} {c['true_magnitude']:.3g} -> "
                                         f"{c['recovered_magnitude']:.3g}" for c in right],
                     rotation=60, ha="right", fontsize=7)
    ax[1].set_ylabel("|recovered - true| / |true - baseline|")
    ax[1].set_title("magnitude error (cases ranked right; 0 = exact, 1 = no effect)")
    closed = [c["holdout_gap_closed"] if c["holdout_gap_closed"] is not None else np.nan for c in cases]
    colors = ["tab:green" if c["first_ranked"] == c["true_effect"] else "tab:red" for c in cases]
    ax[2].bar(range(len(cases)), np.clip(closed, -1, 1), color=colors)
    ax[2].set_xticks(range(len(cases)), [c["true_effect"][:10] for c in cases], rotation=60, ha="right", fontsize=7)
    ax[2].axhline(0, color="k", lw=0.6)
    ax[2].set_ylabel("held-out gap closed (clipped to [-1, 1])")
    ax[2].set_title(f"held-out (mean {100 * (d['mean_holdout_gap_closed'] or 0):.0f} %); green = ranked right")
    fig.tight_layout()
    os.makedirs(a.out, exist_ok=True)
    fig.savefig(os.path.join(a.out, "selfcheck.png"), dpi=100)
    from dem.util.files import write_text
    write_text(os.path.join(a.out, "tables.md"), tables(d))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The seed's own case: which effects of the library move the seed card's anchor simulation
towards the seed's tests, and how far.

The seed gives no force histories of its tests, only how they differ from its PFC simulation
(``shared/reference/seed_setup.md``): the tests hold about 80 % more (mean holding x 1.8), need
about 4 times less insertion force (x 0.25), build up along the drag where the simulation
plateaus, and leave a clean trench and a growing mound where the simulation refills the trench.
This study runs the seed card (``dem/cards/seed_table1.json``) through the seed's motion on a bin
(``--test``, default the built-in ``quick``: the seed's motion scaled to a 16 x 8 cm section of
its bin), then every effect of the library at one magnitude (``SEED_DESIGN``: the far end of its design,
on the side the seed suspects), one bed seed each (the quick bed's seed-to-seed scatter is
19-43 % on the rod-drag forces, ``studies/liggghts_anchor``: read changes below ~30 % as noise),
and reports

1. per effect and feature, the change against the baseline (%), and whether it is the direction
   the seed's tests need;
2. the share of the seed's holding gap (+80 %) and insertion gap (-75 %) each effect closes at
   that magnitude;
3. the diagnosis' ranking on "measured" features made by applying the seed's ratios to this
   engine's baseline (holding features x 1.8, insertion features x 0.25, the rest as simulated):
   this assumes our baseline stands where the seed's PFC simulation stood.

    python studies/gap_seed/seed_case.py --storage /tmp/gapstore/seed.db --out studies/gap_seed \
        [--test quick] [--jobs 1 --threads 2]

Runs are cached in the storage (rerunning resumes); ``seed_case.json`` and ``seed_case.png``.
"""
from __future__ import annotations

import argparse
import dataclasses
import os

import numpy as np

from calib.gap import diagnose as dg
from calib.gap.command import _clean, open_store
from calib.gap.effects import select
from calib.gap.runs import run_all
from dem.io.card import load_card
from dem.io.test_spec import load_test_spec
from dem.util.files import write_json

#: the one magnitude per effect this study runs: the far end of each design, on the side the
#: seed suspects where it says (finer grains, stiffer contacts than its soft 1e4 N/m)
SEED_DESIGN = {"rolling_resistance": 0.5, "packing_density": 0.9, "particle_size": 0.8,
               "stiffness": 2.5, "tool_friction": 0.5, "tip_shape": 1.0, "local_damping": 0.7}

#: the seed's tests against its simulation: feature -> (ratio tests/simulation or None, direction)
SEED_GAP = {"mean_holding_N": (1.8, +1), "peak_holding_N": (1.8, +1),
            "peak_insertion_N": (0.25, -1), "full_depth_insertion_N": (0.25, -1),
            "insertion_work_J": (0.25, -1), "holding_buildup_N_per_m": (None, +1),
            "trench_depth_m": (None, +1), "mound_height_m": (None, +1)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--test", default="quick")
    p.add_argument("--storage", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--threads", type=int, default=2)
    a = p.parse_args(argv)
    card, test = load_card(None), load_test_spec(a.test)
    effects = [dataclasses.replace(e, design=(lambda c, e=e: (SEED_DESIGN.get(e.name, e.design(c)[-1]),)))
               for e in select(None)]
    diag = dg.Diagnosis(card, test, effects, None, sim_seeds=1, fingerprint_seeds=1)
    store = open_store(a.storage, a.out)
    results = run_all(store, diag.fingerprint_setups(), a.jobs, a.threads, True, "seed case runs")
    base = results[diag.base[0].key()]["features"]
    rows = []
    for e in diag.effects:
        if e.name in diag.skipped:
            continue
        for m, seeds in zip(e.design(card.data), diag.designs[e.name]):
            f = results[seeds[0].key()]["features"]
            change = {n: 100.0 * (f[n] - base[n]) / abs(base[n]) if base[n] else float("nan") for n in SEED_GAP}
            towards = {n: bool(np.sign(f[n] - base[n]) == d) for n, (_, d) in SEED_GAP.items()}
            closed = {n: (f[n] / base[n] - 1.0) / (r - 1.0) for n, (r, _) in SEED_GAP.items() if r}
            rows.append({"effect": e.name, "magnitude": m, "unit": e.unit, "change_pct": change,
                         "towards_tests": towards, "share_of_seed_gap_closed": closed,
                         "particles": results[seeds[0].key()]["particles"]})
    pseudo = {n: base[n] * (SEED_GAP[n][0] or 1.0) if n in SEED_GAP else base[n] for n in base}
    analysis = dg.analyse(diag, results, [pseudo], surface=True)
    out = {"test": test.name, "card": card.name, "baseline": base, "effects": rows,
           "ranking_on_seed_ratios": [{k: v for k, v in f.items() if k != "prediction"}
                                      for f in analysis["effects"]],
           "best_pair_on_seed_ratios": analysis["pair"] and {k: v for k, v in analysis["pair"].items()},
           "chi2_baseline": analysis["ranked"]["chi2_baseline"],
           "indistinguishable": analysis["indistinguishable"], "notes": analysis["notes"],
           "runs": {"count": len(results), "wall_s": sum(r["wall_s"] for r in results.values())}}
    write_json(os.path.join(a.out, "seed_case.json"), _clean(out))
    _figure(os.path.join(a.out, "seed_case.png"), rows)
    for r in rows:
        print(f"{r['effect']:20s} {r['magnitude']:8.3g}  holding {r['change_pct']['mean_holding_N']:+6.0f} %  "
              f"insertion {r['change_pct']['peak_insertion_N']:+6.0f} %  build-up "
              f"{r['change_pct']['holding_buildup_N_per_m']:+6.0f} %")
    print("ranking on the seed's ratios:", [(f["name"], round(f["score"], 2)) for f in analysis["effects"]])
    if analysis["pair"]:
        print("best pair:", analysis["pair"]["effects"], analysis["pair"]["magnitudes"],
              "chi2", round(analysis["pair"]["chi2"], 2), "of", round(analysis["ranked"]["chi2_baseline"], 2))
    return 0


def _figure(path, rows):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    feats = ["mean_holding_N", "holding_buildup_N_per_m", "peak_insertion_N", "trench_depth_m", "mound_height_m"]
    labels = [f"{r['effect']} {r['magnitude']:.3g}" for r in rows]
    mat = np.array([[r["change_pct"][f] for f in feats] for r in rows])
    fig, ax = plt.subplots(figsize=(9, 0.38 * len(rows) + 2))
    im = ax.imshow(np.clip(mat, -150, 150), cmap="RdBu_r", vmin=-150, vmax=150, aspect="auto")
    for i in range(len(rows)):
        for j in range(len(feats)):
            ax.text(j, i, f"{mat[i, j]:+.0f}", ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(feats)), [f + ("  (tests: up)" if SEED_GAP[f][1] > 0 else "  (tests: down)")
                                      for f in feats], rotation=25, ha="right", fontsize=8)
    ax.set_yticks(range(len(rows)), labels, fontsize=8)
    fig.colorbar(im, ax=ax, label="change against the seed card (%)")
    ax.set_title("effects on the seed card's anchor run (quick test)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())

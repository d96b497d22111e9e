"""Fill and anchor throughput, with projections to paper scale (100,000 particles).

    python benchmarks/bench_fill_anchor.py --scale reduced   # runs here in minutes
    python benchmarks/bench_fill_anchor.py --scale quick     # 5,000 particles (~10-20 min)
    python benchmarks/bench_fill_anchor.py --scale paper     # the real thing (hours on 2 cores)

Reports particle-steps/s, dt, wall times, and projects the paper-scale fill and 3 s anchor
run: projected wall = paper particle-steps / measured particle-steps/s, where the paper fill's
particle-steps = sum over layers of (particles in the bin) x (simulated settle time of that
layer in this run / dt) and the anchor's = 100,000 x 3.0 s / dt. Throughput per particle is
assumed to carry over from the measured size (it usually rises with size as threads pay off,
so the projection is conservative for >= 2 threads, optimistic if memory bandwidth binds).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from dem.trials.anchor import AnchorConfig, quick_config, run_anchor  # noqa: E402
from dem.trials.fill import FillSpec, paper_spec, quick_spec, run_fill  # noqa: E402
from dem.io.card import load_card  # noqa: E402

PAPER_LAYERS = [10000, 10000, 40000, 40000]


def reduced_spec():
    return FillSpec(length_m=0.10, width_m=0.08, layers=[("coarse", 200), ("coarse", 200),
                                                         ("fine", 800), ("fine", 800)], scale="reduced")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--scale", choices=["reduced", "quick", "paper"], default="reduced")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--anchor-seconds", type=float, default=None,
                    help="simulate only this long of the anchor run (default: all of it)")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    out = a.out or tempfile.mkdtemp(prefix="bench_fill_anchor_")
    card = load_card(None)
    spec = {"reduced": reduced_spec, "quick": quick_spec, "paper": paper_spec}[a.scale]()
    bed = os.path.join(out, "bed.npz")
    for p in (bed, bed + ".fill.ckpt"):
        if os.path.exists(p):
            os.unlink(p)
    t0 = time.perf_counter()
    fill = run_fill(bed, card=card, spec=spec, threads=a.threads, progress=False)
    fill_wall = time.perf_counter() - t0
    dt = fill["dt_s"]
    cum, paper_ps = 0, 0.0
    for n, layer in zip(PAPER_LAYERS, fill["layers"]):
        cum += n
        paper_ps += cum * (layer["fall_s"] + layer["settle_s"]) / dt
    res = {"scale": a.scale, "fill_particles": fill["particles"], "fill_dt_s": dt,
           "fill_wall_s": fill_wall, "fill_particle_steps_per_s": fill["particle_steps_per_s"],
           "fill_layers_simulated_s": [l["fall_s"] + l["settle_s"] for l in fill["layers"]],
           "fill_layers_rested": [l["rested"] for l in fill["layers"]],
           "removed_above_rim": fill["removed_above_rim"],
           "projected_paper_fill_particle_steps": paper_ps,
           "projected_paper_fill_wall_s": paper_ps / fill["particle_steps_per_s"]}
    cfg = AnchorConfig() if a.scale == "paper" else quick_config(depth_m=min(0.03, 0.6 * fill["surface_height_m"]),
                                                                 drag_m=min(0.08, spec.length_m - 0.04))
    if a.anchor_seconds:
        # shorten the drag so the run covers insertion and part of the drag only
        cfg.drag_m = max(0.005, min(cfg.drag_m, (a.anchor_seconds - (cfg.depth_m + cfg.clearance_m)
                                                 / cfg.insert_speed_m_s) * cfg.drag_speed_m_s))
    t1 = time.perf_counter()
    anc = run_anchor(os.path.join(out, "anchor"), bed, card=card, tool="three_rod", cfg=cfg,
                     threads=a.threads, progress=False, plots=False)
    res.update({"anchor_wall_s": time.perf_counter() - t1, "anchor_particles": anc["particles"],
                "anchor_dt_s": anc["dt_s"], "anchor_steps": anc["steps"],
                "anchor_particle_steps_per_s": anc["particle_steps_per_s"],
                "projected_paper_anchor_wall_s": 100000 * 3.0 / anc["dt_s"] / anc["particle_steps_per_s"],
                "anchor_summary": {k: anc[k] for k in ("peak_insertion_N", "mean_holding_N",
                                                       "peak_holding_N", "holding_buildup_N_per_m",
                                                       "peak_disengagement_N", "bonds_installed",
                                                       "bonds_intact_end")}})
    print(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    main()

"""Forces so far of an interrupted anchor run, read from its checkpoint (nothing is simulated).

    python benchmarks/anchor_checkpoint_forces.py --out DIR --bed BED.npz [--csv forces_partial.csv]

DIR is the ``dem anchor --out`` folder holding ``anchor.ckpt``; BED the bed the run started from
(for the mean surface height, which fixes the motion). Prints JSON: the simulated time and step
reached, the phase, and the summary figures over the part run so far (N, N/m); with ``--csv``
writes the partial force table (the columns of ``forces.csv``).
"""
from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from dem.trials.anchor import AnchorConfig, force_frame, plan_motion, summarize  # noqa: E402
from dem.trials.bed import load_bed  # noqa: E402
from dem.io.checkpoint import load_checkpoint # noqa: E402
from dem.util.files import write_csv # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--bed", required=True)
    ap.add_argument("--csv", default=None)
    a = ap.parse_args(argv)
    sim = load_checkpoint(os.path.join(a.out, "anchor.ckpt"))
    cfg = AnchorConfig(**json.loads(sim.anchor_identity["config"]))
    start_x, _, _, bounds = plan_motion(load_bed(a.bed), cfg)
    frame = force_frame(sim, start_x, bounds)
    if a.csv:
        write_csv(a.csv, frame)
    res = {"t_s": sim.time, "step": sim.step, "total_s": bounds[3],
           "phase": str(frame.phase.iloc[-1]), "particles": sim.n_particles,
           "drag_distance_m": float(frame.drag_distance_m.iloc[-1]),
           "bonds_intact": int(sim.bonds_intact), **summarize(frame)}
    print(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    main()

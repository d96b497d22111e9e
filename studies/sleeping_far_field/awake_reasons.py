"""Why the grains of a sleeping run are awake: each awake grain's first reason, from a checkpoint.

    python studies/sleeping_far_field/awake_reasons.py CKPT [CKPT ...] [--json OUT]

For each checkpoint of a run with a sleeping far field (``dem anchor --sleep-margin``), counts the
awake grains by the first rule of :func:`dem.engine.sleep.sleep_decision` that keeps them awake, in
this order: ``near_tool`` (within the margin of a tool's bounding box), ``bonded`` (an intact
bond), ``moving`` (speed or spin speed above the policy's speed, m/s), ``loaded`` (net force above
the policy's share of the weight), ``touches_moving`` (a touching neighbour moves), ``none`` (at
rest by every rule: it falls asleep at the next decision). Also the counts of each rule on its
own (a grain can have several reasons) and the awake grains' depth below the bed top (m).
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np


def awake_reasons(ckpt: str) -> dict:
    from dem.io.checkpoint import load_checkpoint
    from dem.engine import sleep as S

    sim = load_checkpoint(ckpt)
    pol = sim.sleep_policy
    if pol is None:
        raise SystemExit(f"{ckpt}: not a run with a sleeping far field")
    n = sim.n_particles
    asleep = np.asarray(sim.asleep, dtype=bool)
    fixed = np.asarray(sim.fixed, dtype=bool)
    w = sim.walls
    boxes = S.tool_boxes(w.ptypes, w.world, w.owner, w.active)
    near = S.near_boxes(sim.pos, sim.rad, boxes, pol.margin_m)
    bonded = S.bonded_particles(n, sim.pair_i, sim.pair_j, sim.bond_state) if sim.bond_state.size else np.zeros(n, bool)
    v2 = np.einsum("ij,ij->i", sim.vel, sim.vel)
    w2 = np.einsum("ij,ij->i", sim.omg, sim.omg) * sim.rad ** 2
    moving = (v2 > pol.speed_m_s ** 2) | (w2 > pol.speed_m_s ** 2)
    g = float(np.linalg.norm(sim.gravity))
    loaded = np.linalg.norm(sim.force, axis=1) > pol.force_ratio * sim.mass * g
    d = sim.pos[sim.pair_i] - sim.pos[sim.pair_j]
    touch = np.einsum("ij,ij->i", d, d) < (sim.rad[sim.pair_i] + sim.rad[sim.pair_j]) ** 2
    pi, pj = sim.pair_i[touch], sim.pair_j[touch]
    touches_moving = np.zeros(n, bool)
    touches_moving[pi[moving[pj]]] = True
    touches_moving[pj[moving[pi]]] = True
    awake = ~asleep & ~fixed
    order = [("near_tool", near), ("bonded", bonded), ("moving", moving), ("loaded", loaded),
             ("touches_moving", touches_moving)]
    left = awake.copy()
    first = {}
    for name, mask in order:
        first[name] = int(np.sum(left & mask))
        left &= ~mask
    first["none"] = int(left.sum())
    top = float(np.max(sim.pos[:, 2]))
    depth = top - sim.pos[awake, 2]
    return {"checkpoint": os.path.abspath(ckpt), "time_s": float(sim.time), "particles": n,
            "asleep": int(asleep.sum()), "awake": int(awake.sum()),
            "policy": {"margin_m": pol.margin_m, "speed_m_s": pol.speed_m_s, "force_ratio": pol.force_ratio},
            "first_reason": first,
            "each_reason": {name: int(np.sum(awake & mask)) for name, mask in order},
            "bonds_intact": int(sim.bonds_intact),
            "awake_depth_below_top_m_quartiles": [float(q) for q in np.quantile(depth, [0.25, 0.5, 0.75])] if depth.size else []}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("ckpt", nargs="+")
    ap.add_argument("--json", help="write the result here too")
    a = ap.parse_args(argv)
    import dem  # noqa: F401
    res = [awake_reasons(c) for c in a.ckpt]
    text = json.dumps(res, indent=1)
    print(text)
    if a.json:
        from dem.util.files import write_text
        write_text(a.json, text + "\n")


if __name__ == "__main__":
    main()

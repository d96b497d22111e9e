"""Where an anchor run's time goes, against the bench bed at the same N, in one process (issue 23).

    python benchmarks/anchor_profile.py --bed BED.npz --test quick --out DIR [--threads 2]

Makes (once, kept in DIR) two checkpoints of the anchor run on BED: one in the middle of the
insertion and one in the middle of the drag (or takes ``DIR/insertion.ckpt`` and
``DIR/drag.ckpt`` when they are there: e.g. copies of a paper-scale run's ``anchor.ckpt``). A
checkpoint of a run with a sleeping far field is profiled twice: with every particle woken (the
whole bed, key ``insertion``/``drag``) and as it is (``insertion_sleeping``/``drag_sleeping``). From each, and from the bench bed of the same
particle count (:func:`dem.trials.bench.build_bed`, made once and kept) after each of
``--bench-settle-steps`` (``dem bench bed`` settles 30,000 steps, 0.15 s, after which a
5,000-grain bed is still partly falling; 200,000 steps let it come to rest), it times a window of
``--steps`` steps as a whole (``Simulation.run``, with every list rebuild timed on its own), then
each kernel of the step on its own (``--reps`` calls on the window's end state): the opening kick
and drift, the pair forces, the gather with the walls and tools, the tool-load sum. It also counts
what each step works on: listed pairs and touching pairs per particle, the share of listed pairs
that cross pair blocks, wall/tool candidates per particle, rebuilds per 1000 steps, bonds.
Prints one JSON document (and writes DIR/profile.json): per window, the seconds per step of each
part and the counts, and the touching-pair steps per second (contacts x steps / s: the work a
step does, whatever the number of particles). Kernel times are per call, so they add up to less than the whole step
(the kernels' own Python dispatch is in the whole-step time only once per chunk).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np


def _anchor_checkpoints(bed_path: str, test: str, out: str, threads: int) -> dict:
    """{'insertion': path, 'drag': path}: the anchor run's state at the middle of each phase."""
    from dem.io.card import load_card
    from dem.io.test_spec import load_test_spec
    from dem.trials import anchor as A
    from dem.trials.bed import load_bed, height_map
    from dem.trials.replay import anchor_config_for

    paths = {"insertion": os.path.join(out, "insertion.ckpt"), "drag": os.path.join(out, "drag.ckpt")}
    if all(os.path.exists(p) for p in paths.values()):
        return paths
    spec = load_test_spec(test)
    card = load_card(None)
    cfg = anchor_config_for(spec)
    tool = spec.tool
    bed = load_bed(bed_path, card)
    hm0 = height_map(bed.pos, bed.rad, bed.length, bed.width)[0]
    _, _, motion, bounds = A.plan_motion(bed, cfg, hm0)
    sim = A._new_anchor_sim(bed, card, tool, cfg, motion, bounds[3], threads)
    for name, t in (("insertion", 0.5 * bounds[0]), ("drag", 0.5 * (bounds[0] + bounds[1]))):
        sim.run(steps=max(0, int(round(t / sim.dt)) - sim.step))
        sim.save_checkpoint(paths[name])
    return paths


def _bench_checkpoint(n: int, settle_steps: int, out: str, threads: int) -> str:
    """The bench bed of ``n`` grains after ``settle_steps`` steps (``dem bench bed`` settles
    30,000 = 0.15 s: at 5,000 grains many are then still falling)."""
    path = os.path.join(out, f"bench_{n}_{settle_steps}.ckpt")
    if not os.path.exists(path):
        from dem.trials.bench import build_bed
        sim = build_bed(n, seed=1, threads=threads)
        sim.run(steps=settle_steps)
        sim.save_checkpoint(path)
    return path


def _counts(sim) -> dict:
    n = sim.n_particles
    d = sim.pos[sim.pair_i] - sim.pos[sim.pair_j]
    touching = int(np.sum(np.einsum("ij,ij->i", d, d)
                          < (sim.rad[sim.pair_i] + sim.rad[sim.pair_j]) ** 2))
    blocks = sim.pair_blocks
    block_of = np.searchsorted(blocks, np.arange(n), side="right") - 1
    cross = int(np.sum(block_of[sim.pair_i] != block_of[sim.pair_j]))
    tool_prims = int(np.sum(sim.walls.owner >= 0))
    return {
        "particles": n,
        "radius_min_m": float(sim.rad.min()), "radius_max_m": float(sim.rad.max()),
        "skin_m": float(sim.skin),
        "listed_pairs_per_particle": sim.pair_i.size / n,
        "touching_pairs_per_particle": touching / n,
        "cross_block_share": cross / max(sim.pair_i.size, 1),
        "wall_candidates_per_particle": sim.cand_k.size / n,
        "tool_candidates": int(sim.tool_cands.size),
        "primitives": int(len(sim.walls)), "tool_primitives": tool_prims,
        "bond_slots": int(sim.bond_state.size), "bonds_intact": int(sim.bonds_intact),
        "dt_s": float(sim.dt), "record_every": int(sim.record_every),
        "top_z_m": float(sim.pos[:, 2].max()),
        "kinetic_energy_per_particle_J": sim.kinetic_energy() / n,
    }


def _time_kernels(sim, reps: int) -> dict:
    """Seconds per call of each kernel of the step, on the simulation's current state."""
    from dem.engine import kernels as K
    state, pairs, cands, prims = sim._kernel_args()
    pos, vel, omg, force, torque, rad, mass, inv_mass, inv_inertia, mat, pos_ref, disp2 = state
    pair_start, pair_i, pair_j, jstart, jslot, hist, bond_state, bond_ref, pair_out, active, \
        pair_blocks = pairs
    cand_start, cand_prim, cand_hist, cand_out, tool_cands, gather_blocks = cands
    ptypes, body, world, prim_mat, prim_owner, prim_group, prim_active = prims
    nt = len(sim.tools)
    tx = np.zeros((nt, 3))
    tv = np.zeros((nt, 3))
    tw = np.zeros((nt, 3))
    for tool in sim.tools:
        _, tx[tool.index] = tool.motion.pose(sim.time)
    gravity = np.array(sim.gravity)
    last = np.zeros((nt, 6))
    total = np.zeros((nt, 6))
    pos_keep = pos.copy()
    vel_keep = vel.copy()
    omg_keep = omg.copy()
    hist_keep = hist.copy()

    def kick():
        K.kick_drift(pos, vel, omg, force, torque, inv_mass, inv_inertia, 0.0, pos_ref, disp2, 1e30)

    def pairs_():
        K.pair_forces(pos, vel, omg, rad, mass, mat, pair_start, pair_i, pair_j, hist, bond_state,
                      bond_ref, sim._table, sim.dt, pair_out, jslot, active, gravity, force,
                      torque, pair_blocks)

    def gather():
        K.gather_forces(pos, vel, omg, rad, mass, mat, force, torque, sim.local_damping, jstart,
                        pair_out, cand_start, cand_prim, cand_hist, cand_out, ptypes, world,
                        prim_mat, prim_owner, prim_group, prim_active, tx, tv, tw, sim._table,
                        sim.dt, inv_mass, inv_inertia, gather_blocks)

    def loads():
        K.accumulate_tool_loads(tool_cands, cand_prim, prim_owner, cand_out, last, total)

    out = {}
    for name, f in (("kick_drift", kick), ("pair_forces", pairs_), ("gather_forces", gather),
                    ("tool_loads", loads)):
        f()
        t = time.perf_counter()
        for _ in range(reps):
            f()
        out[name + "_s"] = (time.perf_counter() - t) / reps
        pos[:] = pos_keep
        vel[:] = vel_keep
        omg[:] = omg_keep
        hist[:] = hist_keep
    return out


def profile_window(ckpt: str, steps: int, reps: int, threads: int, wake: bool = False) -> dict:
    """Whole-window timing from ``ckpt`` with the rebuilds timed apart, counts, kernel times.
    ``wake``: first wake every sleeping particle and stop sleeping (the whole bed)."""
    from dem.io.checkpoint import load_checkpoint
    sim = load_checkpoint(ckpt)
    sim.threads = threads
    if wake:
        sim.enable_sleeping(None)
    sim.run(steps=20)  # compile / load the cache, first rebuild after the load
    from rebuild_timer import time_rebuilds
    spent = time_rebuilds(sim)
    t = time.perf_counter()
    sim.run(steps=steps)
    wall = time.perf_counter() - t
    spent.stop()
    res = {"checkpoint": os.path.basename(ckpt), "steps": steps, "threads": threads,
           "particles_awake": int(sim.n_particles - (sim.asleep.sum() if getattr(sim, "asleep", None) is not None else 0)),
           "step_s": wall / steps, "rebuild_s_per_step": spent.seconds / steps,
           "rebuilds_per_1000_steps": 1000.0 * spent.count / steps,
           "ms_per_rebuild": 1000.0 * spent.seconds / max(spent.count, 1),
           "particle_steps_per_s": sim.n_particles * steps / wall}
    res.update(_counts(sim))
    res.update(_time_kernels(sim, reps))
    kern = sum(res[k] for k in ("kick_drift_s", "pair_forces_s", "gather_forces_s", "tool_loads_s"))
    res["other_s_per_step"] = res["step_s"] - res["rebuild_s_per_step"] - kern
    res["touching_pair_steps_per_s"] = res["touching_pairs_per_particle"] * res["particle_steps_per_s"]
    return res


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bed", required=True, help="bed file (.npz) of the test, from dem fill --test")
    ap.add_argument("--test", default="quick", help="test spec (built-in name or JSON)")
    ap.add_argument("--out", required=True, help="folder for the checkpoints and profile.json")
    ap.add_argument("--steps", type=int, default=4000, help="steps per timed window")
    ap.add_argument("--reps", type=int, default=200, help="calls per kernel timing")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=1,
                    help="profile every window this many times, in turn (keys get _roundR)")
    ap.add_argument("--bench-settle-steps", type=int, nargs="+", default=[30000, 200000],
                    help="settling steps of the bench bed (dem bench bed: 30000)")
    a = ap.parse_args(argv)
    for name in ("steps", "reps", "threads", "rounds"):
        if getattr(a, name) < 1:
            raise SystemExit(f"--{name} must be >= 1, got {getattr(a, name)}")
    import dem  # noqa: F401  (first: it picks the threading layer before Numba starts one)
    os.makedirs(a.out, exist_ok=True)
    paths = _anchor_checkpoints(a.bed, a.test, a.out, a.threads)
    from dem.io.checkpoint import load_checkpoint
    n = load_checkpoint(paths["drag"]).n_particles
    for settle in a.bench_settle_steps:
        paths[f"bench_bed_settled_{settle}"] = _bench_checkpoint(n, settle, a.out, a.threads)
    load = os.getloadavg()[0]
    import numba
    windows = {}
    sleeping = {k: getattr(load_checkpoint(p), "sleep_policy", None) is not None for k, p in paths.items()}
    for r in range(a.rounds):   # the windows in turn, round after round (the machine drifts)
        tag = "" if a.rounds == 1 else f"_round{r}"
        for k, p in paths.items():
            windows[k + tag] = profile_window(p, a.steps, a.reps, a.threads, wake=sleeping[k])
            if sleeping[k]:   # a checkpoint of a run with a sleeping far field: also as it is
                windows[k + "_sleeping" + tag] = profile_window(p, a.steps, a.reps, a.threads)
    result = {"date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()), "load_1min": load,
              "windows": windows}
    result["load_1min_end"] = os.getloadavg()[0]
    result["threading_layer"] = numba.threading_layer()
    text = json.dumps(result, indent=2)
    from dem.util.files import write_text
    write_text(os.path.join(a.out, "profile.json"), text + "\n")
    sys.stdout.write(text + "\n")


if __name__ == "__main__":
    main()

"""Hopper reach (issue 20, item 2): which pile angles and flow rates the seed's rig reaches at the
quick scale when the cohesion (LIGGGHTS' SJKR definition, J/m3) and the rolling resistance vary.

    NUMBA_NUM_THREADS=1 python studies/hopper_reach/run_study.py \
        --cohesion 0 1e4 3e4 6e4 1e5 --rolling 0.1 0.2 0.3 0.4 0.6 --openings 0.032 --seeds 0 1

Each trial is ``dem.trials.hopper.run_hopper_trial(card, HopperConfig(opening, scale, seed))`` (the seed's rig: square
hopper, faces at 60 deg, outlet 16 cm above a smooth floor; ``--scale quick``, the default: radii x 2) on
``card_liggghts_mirror.json`` (the issue-20 material) with only ``contact.
cohesion_energy_density_J_per_m3`` and ``contact.rolling_friction = wall.rolling_friction``
replaced. One trial at a time, one thread. Rows are appended to ``results.csv`` as each trial
ends (with the machine and date); a rerun skips rows already there.
"""
from __future__ import annotations

import argparse
import csv
import os
import platform
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.abspath(os.path.join(HERE, "..", "..")))

from dem.io.card import card_from_dict, load_card  # noqa: E402
from dem.trials.hopper import HopperConfig, run_hopper_trial  # noqa: E402

CARD = os.path.join(HERE, "card_liggghts_mirror.json")
RESULTS = os.path.join(HERE, "results.csv")
KEY = ["scale", "opening_m", "cohesion_J_per_m3", "rolling", "seed"]
COLUMNS = KEY + ["flowed", "discharged_fraction", "mass_flow_rate_kg_s", "repose_left_deg",
                 "repose_right_deg", "repose_mean_deg", "pile_height_m", "particles",
                 "lost_particles", "simulated_s", "stop_reason", "dt_s", "wall_s", "machine", "date"]


def trial_card(cohesion: float, rolling: float):
    d = load_card(CARD).data
    d["contact"]["cohesion_energy_density_J_per_m3"] = float(cohesion)
    d["contact"]["rolling_friction"] = float(rolling)
    d["wall"]["rolling_friction"] = float(rolling)
    return card_from_dict(d)


def _done() -> set:
    if not os.path.exists(RESULTS):
        return set()
    with open(RESULTS) as fh:
        return {(r["scale"],) + tuple(float(r[k]) for k in KEY[1:]) for r in csv.DictReader(fh)}


def run_one(scale: str, opening: float, cohesion: float, rolling: float, seed: int) -> dict:
    r = run_hopper_trial(trial_card(cohesion, rolling),
                         HopperConfig(opening_m=opening, scale=scale, seed=seed, threads=1))
    d = r.to_dict()
    return {"scale": scale, "opening_m": opening, "cohesion_J_per_m3": cohesion, "rolling": rolling,
            "seed": seed, "flowed": d["flowed"],
            "discharged_fraction": round(d["discharged_fraction"], 4),
            "mass_flow_rate_kg_s": round(d["mass_flow_rate_kg_s"], 5),
            "repose_left_deg": round(d["repose_angle_left_deg"], 2),
            "repose_right_deg": round(d["repose_angle_right_deg"], 2),
            "repose_mean_deg": round(d["repose_angle_deg"], 2),
            "pile_height_m": round(d["pile_height_m"], 4), "particles": d["particles"],
            "lost_particles": d["lost_particles"], "simulated_s": round(d["simulated_s"], 3),
            "stop_reason": d["stop_reason"], "dt_s": d["dt_s"], "wall_s": round(d["wall_s"], 1),
            "machine": f"{platform.node()} {os.cpu_count()} cpus",
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cohesion", type=float, nargs="+", default=[0.0, 1e4, 3e4, 6e4, 1e5])
    ap.add_argument("--rolling", type=float, nargs="+", default=[0.1, 0.2, 0.3, 0.4, 0.6])
    ap.add_argument("--openings", type=float, nargs="+", default=[0.032])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--scale", default="quick", choices=["quick", "paper"])
    a = ap.parse_args(argv)
    done = _done()
    for seed in a.seeds:
        for opening in a.openings:
            for rolling in a.rolling:
                for k in a.cohesion:
                    if (a.scale, opening, k, rolling, float(seed)) in done:
                        continue
                    row = run_one(a.scale, opening, k, rolling, seed)
                    new = not os.path.exists(RESULTS)
                    with open(RESULTS, "a", newline="") as fh:
                        w = csv.DictWriter(fh, fieldnames=COLUMNS)
                        if new:
                            w.writeheader()
                        w.writerow(row)
                    print(", ".join(f"{c}={row[c]}" for c in COLUMNS[:-2]), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

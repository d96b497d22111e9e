"""Hopper pile study: rolling resistance and bond strength for the default card (issue 3).

    NUMBA_NUM_THREADS=1 python studies/hopper_pile/run_study.py --plan quick
    NUMBA_NUM_THREADS=1 python studies/hopper_pile/run_study.py --plan paper      # ~10 min a trial
    NUMBA_NUM_THREADS=1 python studies/hopper_pile/run_study.py --scale quick \
        --openings 0.032 --rolling 0.3 --wall-rolling 0.3 --bonds 5e-3 --seeds 0 1 2   # one grid

Each trial is ``dem.trials.hopper.run_hopper_trial`` (the same code as ``dem hopper``) on
``dem/cards/seed_table1.json`` with only these values replaced: ``contact.rolling_friction``
(particle-particle, "rolling"), ``wall.rolling_friction`` (particle-wall: the hopper faces and the
floor, "wall_rolling") and ``contact.bond_tensile_N = contact.bond_shear_N`` ("bond"). Friction
0.5, kn = ks = 1e4 N/m, restitution 0.3 and wall friction 0.3 stay the seed's / the card's.
Trials run one after the other in this process, one thread each (the hopper fill is cached,
``~/.cache/regolith-anchor/hopper``; contact-only changes reuse it).

Rows are appended to ``results.csv`` next to this file as each trial ends; a rerun skips the
(scale, opening, rolling, wall_rolling, bond, seed) rows already there (``--force`` reruns them).
"""
from __future__ import annotations

import argparse
import copy
import csv
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.abspath(os.path.join(HERE, "..", "..")))
sys.path.insert(0, os.path.abspath(os.path.join(HERE, "..")))

from dem.io.card import card_from_dict, load_card  # noqa: E402
from dem.trials.hopper import HopperConfig, run_hopper_trial  # noqa: E402
import results_csv  # noqa: E402

BASE_CARD = os.path.abspath(os.path.join(HERE, "..", "..", "dem", "cards", "seed_table1.json"))
COLUMNS = ["scale", "opening_m", "rolling", "wall_rolling", "bond_N", "seed", "flowed",
           "discharged_fraction", "repose_left_deg", "repose_right_deg", "repose_mean_deg",
           "pile_height_m", "particles", "lost_particles", "simulated_s", "stop_reason",
           "bonds_installed", "bonds_broken", "wall_s"]
KEY = ["scale", "opening_m", "rolling", "wall_rolling", "bond_N", "seed"]

# The sweep behind studies/hopper_pile/README.md, in the order it was run. Each entry:
# (scale, openings, particle rolling values, wall rolling values (None = same as particle), bonds, seeds)
PLANS = {
    "quick": [
        # 1. rolling resistance, particles and walls/floor alike, seed bonds
        ("quick", [0.032], [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.8, 1.0], [None], [2e-4], [0]),
        # 2. wall/floor rolling resistance apart from the particles'
        ("quick", [0.032], [0.3], [0.0, 0.6, 1.0], [2e-4], [0]),
        ("quick", [0.032], [0.2, 0.4, 0.5], [1.0], [2e-4], [0]),
        # 3. candidates over seeds and bond strengths, both openings
        ("quick", [0.032, 0.013], [0.3, 0.4], [None], [2e-4, 5e-3], [0, 1, 2]),
        # 4. the rolling-0 reference over seeds (the old default card)
        ("quick", [0.032, 0.013], [0.0], [None], [2e-4], [0, 1, 2]),
        # 5. lower rolling resistance over seeds (does the 3.2 cm jam of seed 1 go away?)
        ("quick", [0.032], [0.2, 0.25], [None], [2e-4], [0, 1, 2]),
    ],
    "paper": [
        ("paper", [0.032], [0.3], [None], [5e-3], [0]),
        ("paper", [0.013, 0.032], [0.3], [None], [2e-4], [0]),
    ],
}


def make_card(rolling: float, wall_rolling: float, bond: float):
    d = copy.deepcopy(load_card(BASE_CARD).data)
    d["name"] = f"hopper-pile-study-rr{rolling:g}-wr{wall_rolling:g}-b{bond:g}"
    d["contact"]["rolling_friction"] = float(rolling)
    d["contact"]["bond_tensile_N"] = float(bond)
    d["contact"]["bond_shear_N"] = float(bond)
    d["wall"]["rolling_friction"] = float(wall_rolling)
    return card_from_dict(d)


def _key(row) -> tuple:
    return (row["scale"], f"{float(row['opening_m']):g}", f"{float(row['rolling']):g}",
            f"{float(row['wall_rolling']):g}", f"{float(row['bond_N']):g}", str(int(row["seed"])))


def run_one(scale, opening, rolling, wall_rolling, bond, seed, max_s):
    card = make_card(rolling, wall_rolling, bond)
    t0 = time.perf_counter()
    r = run_hopper_trial(card, HopperConfig(opening_m=opening, scale=scale, seed=seed, threads=1,
                                            max_s=max_s))
    return {"scale": scale, "opening_m": opening, "rolling": rolling, "wall_rolling": wall_rolling,
            "bond_N": bond, "seed": seed, "flowed": r.flowed,
            "discharged_fraction": r.discharged_fraction,
            "repose_left_deg": r.repose_angle_left_deg, "repose_right_deg": r.repose_angle_right_deg,
            "repose_mean_deg": r.repose_angle_deg, "pile_height_m": r.pile_height_m,
            "particles": r.particles, "lost_particles": r.lost_particles,
            "simulated_s": r.simulated_s, "stop_reason": r.stop_reason,
            "bonds_installed": r.bonds_installed, "bonds_broken": r.bonds_broken,
            "wall_s": time.perf_counter() - t0}


def markdown_table(rows) -> str:
    def f1(v):
        return "-" if v == "" else f"{float(v):.1f}"
    out = ["| scale | opening (cm) | rolling (particle / wall) | bond (N) | seed | flowed | out (%) "
           "| repose left / right (deg) | pile h (cm) | lost / particles | stop | wall (s) |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['scale']} | {100 * float(r['opening_m']):g} | {float(r['rolling']):g} / "
                   f"{float(r['wall_rolling']):g} | {float(r['bond_N']):g} | {r['seed']} | {r['flowed']} | "
                   f"{100 * float(r['discharged_fraction']):.1f} | {f1(r['repose_left_deg'])} / "
                   f"{f1(r['repose_right_deg'])} | {100 * float(r['pile_height_m']):.2f} | "
                   f"{r['lost_particles']} / {r['particles']} | {r['stop_reason']} | {float(r['wall_s']):.0f} |")
    return "\n".join(out)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--plan", choices=sorted(PLANS), help="run a stored sweep (see PLANS)")
    p.add_argument("--scale", default="quick", choices=["quick", "paper"])
    p.add_argument("--openings", type=float, nargs="+", default=[0.032])
    p.add_argument("--rolling", type=float, nargs="+", default=[0.3])
    p.add_argument("--wall-rolling", type=float, nargs="+", default=None,
                   help="particle-wall/floor rolling resistance (default: same as --rolling)")
    p.add_argument("--bonds", type=float, nargs="+", default=[2e-4])
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--max-s", type=float, default=6.0, help="simulated-time cap per trial (s; dem hopper: 6)")
    p.add_argument("--out", default=os.path.join(HERE, "results.csv"))
    p.add_argument("--force", action="store_true", help="rerun rows already in the CSV")
    p.add_argument("--table", action="store_true", help="print results.csv as a markdown table, run nothing")
    a = p.parse_args(argv)
    if a.table:
        print(markdown_table(results_csv.read_rows(a.out)))
        return
    if a.plan:
        grids = PLANS[a.plan]
    else:
        grids = [(a.scale, a.openings, a.rolling, a.wall_rolling or [None], a.bonds, a.seeds)]
    rows = results_csv.read_rows(a.out)
    done = {_key(r) for r in rows}
    for scale, openings, rolls, walls, bonds, seeds in grids:
        for opening in openings:
            for rr in rolls:
                for wr in walls:
                    wr = rr if wr is None else wr
                    for b in bonds:
                        for s in seeds:
                            spec = {"scale": scale, "opening_m": opening, "rolling": rr,
                                    "wall_rolling": wr, "bond_N": b, "seed": s}
                            k = _key(spec)
                            if k in done and not a.force:
                                continue
                            row = run_one(scale, opening, rr, wr, b, s, a.max_s)
                            rows = [r for r in results_csv.read_rows(a.out) if _key(r) != k]
                            rows.append({c: results_csv.format_value(row[c]) for c in COLUMNS})
                            tmp = a.out + ".tmp"
                            with open(tmp, "w", newline="") as fh:
                                w = csv.DictWriter(fh, fieldnames=COLUMNS)
                                w.writeheader()
                                w.writerows(rows)
                            os.replace(tmp, a.out)
                            done.add(k)
                            print(" ".join(f"{c}={results_csv.format_value(row[c])}" for c in COLUMNS), flush=True)


if __name__ == "__main__":
    main()

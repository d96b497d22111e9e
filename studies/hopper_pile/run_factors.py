"""Hopper pile: what sets the flat pile? One factor at a time from the default card (issue 3).

    NUMBA_NUM_THREADS=1 python studies/hopper_pile/run_factors.py --plan quick
    NUMBA_NUM_THREADS=1 python studies/hopper_pile/run_factors.py --scale quick --outlet-z 0.04
    NUMBA_NUM_THREADS=1 python studies/hopper_pile/run_factors.py --scale paper --floor rough
    python studies/hopper_pile/run_factors.py --table

Each trial is ``dem.trials.hopper.run_hopper_trial`` (the code behind ``dem hopper``) on the default
card (``dem/cards/seed_table1.json``) with one or more of these changed:

* ``--outlet-z``: outlet height above the floor (m; the seed's 0.16);
* ``--floor rough``: a layer of glued grains (:func:`dem.trials.hopper_geometry.add_rough_floor`) instead of the
  flat plane;
* ``--extension``: a vertical bin of that height (m) kept and filled on top of the hopper (a larger
  charge, a bigger pile: the pile's size in grain diameters grows);
* ``--set FIELD=VALUE``: a card field (``contact.restitution=0.1``, ``wall.rolling_friction=0.6``
  ...);
* ``--local-damping``: PFC-style local damping during the trial (the earlier side experiment).

Rows go to ``factors.csv`` next to this file (a rerun with the same key is skipped unless
``--force``). Columns: the key, then the outcome: flowed, fraction out, mass-flow rate (kg/s,
middle 20-80 % of the discharge), repose left / right / mean (deg), pile height, lost particles,
particles, simulated and wall seconds.
"""
from __future__ import annotations

import argparse
import copy
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.abspath(os.path.join(HERE, "..", "..")))
sys.path.insert(0, os.path.abspath(os.path.join(HERE, "..")))

from dem.io.card import card_from_dict, load_card  # noqa: E402
from dem.trials.hopper import HopperConfig, run_hopper_trial  # noqa: E402
from dem.trials.hopper_geometry import OUTLET_Z_M  # noqa: E402
import results_csv  # noqa: E402

RESULTS = os.path.join(HERE, "factors.csv")
KEY = ["scale", "opening_m", "seed", "outlet_z_m", "floor", "extension_m", "local_damping", "set"]
COLUMNS = KEY + ["flowed", "discharged_fraction", "mass_flow_rate_kg_s", "repose_left_deg",
                 "repose_right_deg", "repose_mean_deg", "pile_height_m", "lost_particles",
                 "particles", "simulated_s", "stop_reason", "wall_s"]

# (label, kwargs) in the order run for the README
PLANS = {
    "quick": [dict(outlet_z_m=z) for z in (0.16, 0.08, 0.04, 0.02)]
    + [dict(floor="rough"), dict(extension_m=0.04), dict(extension_m=0.08),
       dict(sets=["contact.restitution=0.1", "wall.restitution=0.1"]),
       dict(sets=["contact.restitution=0.6", "wall.restitution=0.6"])],
}


def make_card(sets):
    d = copy.deepcopy(load_card(None).data)
    for item in sets:
        field, value = item.split("=", 1)
        sect, key = field.split(".", 1)
        if sect not in d or key not in d[sect]:
            raise ValueError(f"card field {field} is not a known field")
        d[sect][key] = float(value)
    if sets:
        d["name"] = "hopper-factors-" + "-".join(sets)
    return card_from_dict(d)


def read_rows():
    return results_csv.read_rows(RESULTS)


def run_one(scale, opening, seed, outlet_z_m=OUTLET_Z_M, floor="flat", extension_m=0.0,
            local_damping=0.0, sets=(), force=False, threads=1, max_s=6.0):
    sets = list(sets)
    key = {"scale": scale, "opening_m": results_csv.format_value(float(opening)), "seed": str(seed),
           "outlet_z_m": results_csv.format_value(float(outlet_z_m)), "floor": floor,
           "extension_m": results_csv.format_value(float(extension_m)), "local_damping": results_csv.format_value(float(local_damping)),
           "set": ";".join(sets)}
    if not force and any(all(r[k] == key[k] for k in KEY) for r in read_rows()):
        print("skip", key, flush=True)
        return None
    card = make_card(sets)
    res = run_hopper_trial(card, HopperConfig(
        opening_m=opening, scale=scale, seed=seed, threads=threads, outlet_z_m=outlet_z_m,
        floor=floor, kept_extension_m=extension_m, local_damping=local_damping, max_s=max_s))
    row = dict(key)
    row.update({"flowed": res.flowed, "discharged_fraction": res.discharged_fraction,
                "mass_flow_rate_kg_s": res.mass_flow_rate_kg_s,
                "repose_left_deg": res.repose_angle_left_deg,
                "repose_right_deg": res.repose_angle_right_deg,
                "repose_mean_deg": res.repose_angle_deg, "pile_height_m": res.pile_height_m,
                "lost_particles": res.lost_particles, "particles": res.particles,
                "simulated_s": res.simulated_s, "stop_reason": res.stop_reason,
                "wall_s": res.wall_s})
    print(json.dumps({k: results_csv.format_value(v) for k, v in row.items()}), flush=True)
    results_csv.append_row(RESULTS, COLUMNS, row)
    return row


def print_table():
    print("| scale | opening (cm) | seed | outlet z (cm) | floor | bin (cm) | local damping | card "
          "change | flowed | out (%) | rate (kg/s) | repose L / R (deg) | pile h (cm) | lost / N "
          "| sim (s) | wall (s) |")
    print("|" + "---|" * 16)
    for r in read_rows():
        def f(k, fmt="{:.1f}", scale=1.0):
            return fmt.format(scale * float(r[k])) if r[k] != "" else "-"
        print(f"| {r['scale']} | {f('opening_m', '{:.1f}', 100)} | {r['seed']} | "
              f"{f('outlet_z_m', '{:g}', 100)} | {r['floor']} | {f('extension_m', '{:g}', 100)} | "
              f"{r['local_damping']} | {r['set'] or '-'} | {r['flowed']} | "
              f"{f('discharged_fraction', '{:.1f}', 100)} | {f('mass_flow_rate_kg_s', '{:.3f}')} | "
              f"{f('repose_left_deg')} / {f('repose_right_deg')} | "
              f"{f('pile_height_m', '{:.2f}', 100)} | {r['lost_particles']} / {r['particles']} | "
              f"{f('simulated_s', '{:.2f}')} | {f('wall_s', '{:.0f}')} |")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--plan", choices=sorted(PLANS))
    p.add_argument("--scale", default="quick")
    p.add_argument("--opening", type=float, default=0.032)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--outlet-z", type=float, default=OUTLET_Z_M)
    p.add_argument("--floor", default="flat")
    p.add_argument("--extension", type=float, default=0.0)
    p.add_argument("--local-damping", type=float, default=0.0)
    p.add_argument("--set", action="append", default=[], dest="sets")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--max-s", type=float, default=6.0)
    p.add_argument("--force", action="store_true")
    p.add_argument("--table", action="store_true")
    a = p.parse_args(argv)
    if a.table:
        print_table()
        return
    if a.plan:
        for seed in a.seeds:
            for kw in PLANS[a.plan]:
                run_one(a.scale, a.opening, seed, force=a.force, threads=a.threads, **kw)
        return
    for seed in a.seeds:
        run_one(a.scale, a.opening, seed, a.outlet_z, a.floor, a.extension, a.local_damping,
                a.sets, a.force, a.threads, a.max_s)


if __name__ == "__main__":
    main()

"""Fits of films made from known cards with real-looking piles (issue 20): what `calib fit`
recovers at the paper scale with the cohesive model.

    python studies/known_card_fits/run_study.py film NAME      # render NAME's film (paper scale)
    python studies/known_card_fits/run_study.py fit NAME [--trials N] [--timeout S]
    python studies/known_card_fits/run_study.py summary        # results.json from the fits made

Cards (``TRUTHS``): the issue-20 material (Hertz, E 5 MPa, 2500 kg/m3, radii 1.2-2.4 mm, walls
0.4/0.4/0.4; `studies/hopper_reach/card_liggghts_mirror.json`) with two contact sets that give
25-30 deg piles in the seed's rig at the paper scale (studies/hopper_reach): ``mirror`` (friction
0.5, rolling 0.4, SJKR cohesion 3e4 J/m3 as LIGGGHTS defines it) and ``rolling`` (friction 0.5,
rolling 0.6, cohesion 1.5e4 J/m3, wall rolling 0.6 as in studies/hopper_reach; with the walls'
0.4 this set gave a 23.6 deg pile, below the issue's 25-40).  The input card a fit starts from is the truth with the
searched values reset (friction 0.5, rolling 0.3, cohesion 0): what a user knows before the
calibration is the grains (sizes, density, modulus) and the walls.

Each fit is ``calib fit --video films/NAME/hopper.mp4 --no-flow-opening 0.013 --model cohesive
--scale paper --card-in films/NAME/hopper_card_in.json`` in ``fits/NAME/`` (its optuna storage,
fitted card, report); ``--no-reach-check`` (the corner trials cost ~10 min at this scale; the
targets are known to be reachable).  The summary compares, per film: achieved angle against the
film's, both flow outcomes, discharge time, the fitted and identified values against the truth,
and the wall time.  Films and fits resume: a film is not re-rendered, a fit continues its study.
"""
import argparse
import copy
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.abspath(os.path.join(HERE, "..", ".."))
sys.path.insert(0, REPO)
sys.path.insert(0, os.path.join(REPO, "studies", "calibration"))

SEARCHED = ("friction", "rolling_friction", "cohesion_energy_density_J_per_m3")
TRUTHS = {
    "mirror": {"friction": 0.5, "rolling_friction": 0.4, "cohesion_energy_density_J_per_m3": 3.0e4},
    "rolling": {"friction": 0.5, "rolling_friction": 0.6, "cohesion_energy_density_J_per_m3": 1.5e4},
}
#: known wall values per film (in the truth and the input card alike)
WALLS = {"mirror": {}, "rolling": {"rolling_friction": 0.6}}
START = {"friction": 0.5, "rolling_friction": 0.3, "cohesion_energy_density_J_per_m3": 0.0}


def _cards(name):
    from dem.io.card import card_from_dict, load_card

    base = load_card(os.path.join(REPO, "studies", "hopper_reach", "card_liggghts_mirror.json"))

    def made(values, label, note):
        d = copy.deepcopy(base.data)
        d["contact"].update(values)
        d["wall"].update(WALLS[name])
        d["name"] = f"known-card-{name}-{label}"
        d["provenance"] = {"source": note}
        return card_from_dict(d)
    truth = made(TRUTHS[name], "truth", f"studies/known_card_fits: the card the film {name} was rendered from")
    card_in = made(START, "input", "studies/known_card_fits: the truth with friction, rolling and cohesion "
                                   "reset (what is known before the calibration: grains and walls)")
    return truth, card_in


def film(name, seed=0):
    from make_demo_video import make_film

    out = os.path.join(HERE, "films", name)
    if os.path.exists(os.path.join(out, "hopper_truth.json")):
        print(f"film {name}: exists")
        return
    truth, card_in = _cards(name)
    t0 = time.time()
    info = make_film(truth, card_in, "paper", seed, out, {"true_values": TRUTHS[name], "start_values": START})
    info["wall_s"] = round(time.time() - t0, 1)
    with open(os.path.join(out, "hopper_truth.json"), "w") as fh:
        json.dump(info, fh, indent=2, default=lambda v: None)
    print(json.dumps(info["dem"], indent=1))


def fit(name, trials, timeout):
    films = os.path.join(HERE, "films", name)
    out = os.path.join(HERE, "fits", name)
    os.makedirs(out, exist_ok=True)
    cmd = [sys.executable, "-m", "calib.cli", "fit", "--video", os.path.join(films, "hopper.mp4"),
           "--no-flow-opening", "0.013", "--model", "cohesive", "--scale", "paper",
           "--card-in", os.path.join(films, "hopper_card_in.json"), "--no-reach-check",
           "--storage", os.path.join(out, "calibration.db"), "--study", name,
           "--card-out", os.path.join(out, "fitted_card.json"), "--trials", str(trials), "--timeout", str(timeout)]
    t0 = time.time()
    with open(os.path.join(out, "fit.log"), "a") as log:
        r = subprocess.run(cmd, cwd=out, env=dict(os.environ, PYTHONPATH=REPO), stdout=log, stderr=subprocess.STDOUT)
    subprocess.run([sys.executable, "-m", "calib.cli", "report", "--storage", os.path.join(out, "calibration.db"),
                    "--study", name, "--out", os.path.join(out, "report")], cwd=out,
                   env=dict(os.environ, PYTHONPATH=REPO), capture_output=True)
    with open(os.path.join(out, "wall.json"), "a") as fh:
        fh.write(json.dumps({"wall_s": round(time.time() - t0, 1), "rc": r.returncode,
                             "ended": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())}) + "\n")
    return r.returncode


def _summary_of(name):
    films = os.path.join(HERE, "films", name)
    out = os.path.join(HERE, "fits", name)
    truth = json.load(open(os.path.join(films, "hopper_truth.json")))
    card = json.load(open(os.path.join(out, "fitted_card.json")))
    cal = card["provenance"]["calibration"]
    walls = [json.loads(line) for line in open(os.path.join(out, "wall.json"))]
    ach, tgt = cal["achieved"], cal["targets"]
    rows = {}
    for p in SEARCHED:
        true, fitted = truth["true_values"][p], cal["fitted"].get(p)
        ident = cal["identified"]["params"].get(p) if cal["identified"]["ok"] else None
        rows[p] = {"true": true, "fitted": fitted,
                   "fitted_error_pct": None if fitted is None or not true else round(100 * (fitted / true - 1), 1),
                   "identified": ident,
                   "truth_inside_identified": None if not ident or ident["lo"] is None else ident["lo"] <= true <= ident["hi"]}
    return {"film": {"angle_deg_dem": truth["dem"]["repose_angle_deg"], "particles": truth["dem"]["particles"],
                     "no_flow_flowed": truth["dem_no_flow_opening"]["flowed"]},
            "targets": {k: tgt.get(k) for k in ("repose_deg", "repose_tol_deg", "discharge_s", "discharge_tol_s")},
            "achieved": {k: ach.get(k) for k in ("angle_deg", "flowed", "no_flow_opening_flowed", "discharge_s",
                                                 "meets_targets", "n_seeds")},
            "angle_error_deg": None if ach.get("angle_deg") is None else round(ach["angle_deg"] - tgt["repose_deg"], 2),
            "discharge_error_pct": None if not ach.get("discharge_s") or not tgt.get("discharge_s") else
            round(100 * (ach["discharge_s"] / tgt["discharge_s"] - 1), 1),
            "params": rows, "identified_reason": cal["identified"]["reason"],
            "unpinned": cal["not_identified"],
            "trials_finished": cal["trials_finished"], "wall_s_first_run": walls[0]["wall_s"],
            "wall_s_later_runs": round(sum(w["wall_s"] for w in walls[1:]), 1)}


def failures(res: dict) -> list:
    """The issue-20 goals a film's summary (:func:`_summary_of`) misses: achieved angle within
    1.5 deg of the film's, both flow outcomes right, discharge within 15 %, each parameter within
    20 % of the truth or not claimed as identified (the fitted card names it as not pinned)."""
    out = []
    if res["angle_error_deg"] is None or abs(res["angle_error_deg"]) > 1.5:
        out.append(f"angle error {res['angle_error_deg']} deg")
    if not res["achieved"]["flowed"] or res["achieved"]["no_flow_opening_flowed"]:
        out.append("flow outcomes")
    if res["discharge_error_pct"] is None or abs(res["discharge_error_pct"]) > 15:
        out.append(f"discharge error {res['discharge_error_pct']} %")
    for name, p in res["params"].items():
        claimed = p["identified"] is not None and p["identified"]["pinned"]
        if abs(p["fitted_error_pct"] or 0.0) > 20 and (claimed or name not in res["unpinned"]):
            out.append(f"{name} off by {p['fitted_error_pct']} % and claimed identified")
    return out


def summary():
    from dem.util.files import write_text

    res = {n: _summary_of(n) for n in TRUTHS if os.path.exists(os.path.join(HERE, "fits", n, "fitted_card.json"))}
    write_text(os.path.join(HERE, "results.json"), json.dumps(res, indent=1))
    print(json.dumps(res, indent=1))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("what", choices=["film", "fit", "summary"])
    ap.add_argument("name", nargs="?", choices=sorted(TRUTHS))
    ap.add_argument("--trials", type=int, default=16)
    ap.add_argument("--timeout", type=float, default=3600.0, help="stop starting trials after this (s)")
    a = ap.parse_args(argv)
    if a.what == "summary":
        return summary()
    if a.name is None:
        ap.error(f"{a.what} needs a film name: {', '.join(sorted(TRUTHS))}")
    return film(a.name) if a.what == "film" else fit(a.name, a.trials, a.timeout)


if __name__ == "__main__":
    sys.exit(main() or 0)

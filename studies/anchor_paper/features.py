"""Phase features of an anchor force history, the ones the seed compares with its robot-arm tests.

    python studies/anchor_paper/features.py --forces DIR/forces.csv [--out features.json]

Reads a ``dem anchor`` force table (``forces.csv``: interval-mean forces in N, signs as in
:mod:`dem.anchor`) and prints JSON with, per phase:

* insert: the peak perpendicular force (N) and the depth below the surface where it occurs (m),
  and the perpendicular force over the last 10 % of the insertion (N): the seed's simulation and
  test both show a sharp peak that drops once the rods are fully in;
* drag: the mean holding force over each quarter of the drag distance (N), its least-squares slope
  against drag distance (N/m), the drag distance at which the 1 cm running mean of the holding
  force first reaches 90 % of its mean over the second half of the drag (m, "distance to plateau":
  the seed's simulation plateaus quickly, its test keeps building up), and the slope of the
  perpendicular force against drag distance (N/m; the test rises gradually);
* retract: the peak disengagement force (N, max of -perpendicular);
* bonds: intact bonds at the start, at the end of each phase and at the end.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
import pandas as pd

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", ".."))

from dem.trials.anchor import summarize  # noqa: E402
from dem.util.files import write_text # noqa: E402


#: columns of ``forces.csv`` the features read
COLUMNS = ("t_s", "z_m", "holding_N", "perpendicular_N", "drag_distance_m", "phase", "bonds_intact")


def insert_features(frame: pd.DataFrame, surface_z_m: float | None) -> dict:
    ins = frame[frame.phase == "insert"]
    if ins.empty:
        return {}
    k = int(ins.perpendicular_N.to_numpy().argmax())
    tail = ins.iloc[int(0.9 * len(ins)):]
    out = {"peak_N": float(ins.perpendicular_N.iloc[k]),
           "peak_t_s": float(ins.t_s.iloc[k]),
           "last_10pct_mean_N": float(tail.perpendicular_N.mean())}
    if surface_z_m is not None:
        out["peak_depth_below_surface_m"] = float(surface_z_m - ins.z_m.iloc[k])
    return out


def drag_features(frame: pd.DataFrame, base: dict) -> dict:
    """``base``: :func:`dem.trials.anchor.summarize` of the same frame (mean, slope, perpendicular mean)."""
    drag = frame[frame.phase == "drag"]
    if len(drag) < 8:
        return {}
    s = drag.drag_distance_m.to_numpy()
    h = drag.holding_N.to_numpy()
    length = float(s.max())
    quarters = [float(h[(s >= q * length / 4) & (s <= (q + 1) * length / 4)].mean()) for q in range(4)]
    plateau = float(h[s >= length / 2].mean())
    step = float(np.median(np.diff(s))) or 1e-4
    window = max(1, int(round(0.01 / step)))
    running = pd.Series(h).rolling(window, min_periods=window).mean().to_numpy()
    reached = np.flatnonzero(running >= 0.9 * plateau)
    return {"drag_length_m": length,
            "holding_quarter_means_N": quarters,
            "holding_mean_N": base["mean_holding_N"],
            "holding_second_half_mean_N": plateau,
            "holding_slope_N_per_m": base["holding_buildup_N_per_m"],
            "distance_to_90pct_plateau_m": float(s[reached[0]]) if reached.size else float("nan"),
            "perpendicular_mean_N": base["mean_perpendicular_drag_N"],
            "perpendicular_slope_N_per_m": float(np.polyfit(s, drag.perpendicular_N.to_numpy(), 1)[0])}


def bond_features(frame: pd.DataFrame) -> dict:
    out = {"start": int(frame.bonds_intact.iloc[0]), "end": int(frame.bonds_intact.iloc[-1])}
    for ph in ("insert", "drag", "retract"):
        part = frame[frame.phase == ph]
        if len(part):
            out[f"end_of_{ph}"] = int(part.bonds_intact.iloc[-1])
    return out


def features(frame: pd.DataFrame, surface_z_m: float | None = None) -> dict:
    """All phase features of one force table (see the module docstring)."""
    base = summarize(frame)
    retract = {"peak_disengagement_N": base["peak_disengagement_N"]} \
        if (frame.phase == "retract").any() else {}
    return {"t_end_s": float(frame.t_s.iloc[-1]), "samples": int(len(frame)),
            "insert": insert_features(frame, surface_z_m), "drag": drag_features(frame, base),
            "retract": retract, "bonds_intact": bond_features(frame)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--forces", required=True, help="forces.csv of a dem anchor run")
    ap.add_argument("--surface-z", type=float, default=None,
                    help="mean bed surface height (m), for the depth of the insertion peak; "
                         "default: summary.json beside the forces, if there")
    ap.add_argument("--out", default=None, help="write the JSON here too (atomically)")
    a = ap.parse_args(argv)
    try:
        frame = pd.read_csv(a.forces)
    except (OSError, ValueError) as exc:
        ap.error(f"--forces {a.forces!r} is not a readable forces.csv: {exc}")
    missing = sorted(set(COLUMNS) - set(frame.columns))
    if missing or frame.empty:
        ap.error(f"--forces {a.forces!r} must be a dem anchor forces.csv with rows and the columns "
                 f"{', '.join(COLUMNS)}; missing: {', '.join(missing) or 'rows'}")
    z = a.surface_z
    summary = os.path.join(os.path.dirname(a.forces), "summary.json")
    if z is None and os.path.exists(summary):
        with open(summary) as fh:
            z = json.load(fh).get("surface_z_m")
    text = json.dumps(features(frame, z), indent=2) + "\n"
    if a.out:
        write_text(a.out, text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Scoring a trial: one objective value plus constraints (flow / no-flow outcomes).

* objective: ``((angle - target) / tol)^2`` (+ the same for the discharge duration or the mean
  discharge rate when it is a target, weight 0.5); the angle is the vision angle of the simulated frame (the same pipeline
  as the video), falling back to the geometric angle (recorded as such) when the vision finds no
  pile.  No angle at all (no pile, no flow, failed run): ``PENALTY``.
* constraints (optuna convention: <= 0 is satisfied), graded so TPE learns the boundary:
  ``flow``: ``0.10 - discharged fraction`` at the flow opening;
  ``no_flow``: ``discharged fraction - 0.02`` at the no-flow opening (or 1 if it flowed).
  A failed run gets ``+1`` for every constraint.
* ``meets_targets``: every constraint satisfied and each target within its tolerance.

For samplers without constraint support (CMA-ES) the constraint violations are added to the
objective as ``PENALTY x violation`` (``fold_constraints=True``).
"""
from __future__ import annotations

import math
import os
import time
import traceback

from calib.fit.trial import simulate

__all__ = ["PENALTY", "score", "make_objective", "constraints_of"]

PENALTY = 1.0e3
FLOW_FRACTION = 0.10
NOFLOW_FRACTION = 0.02


#: (record key, tolerance key, verdict key) of the targets scored beside the angle, weight 0.5 each
SECONDARY = (("discharge_s", "discharge_tol_s", "discharge_within"),
             ("mean_rate_kg_s", "mean_rate_tol_kg_s", "mean_rate_within"))


def _secondary(rec: dict, key: str, target: float, tol: float, flag: str) -> float:
    """z^2 of ``rec[key]`` against its target (100 when the trial has no value); sets ``rec[flag]``."""
    if rec.get(key) is None:
        rec[flag] = False
        return 100.0
    z = (rec[key] - target) / tol
    rec[flag] = abs(z) <= 1.0
    return z * z


def score(rec: dict, targets) -> dict:
    """Objective, constraints and verdicts from a simulation record (mutates and returns rec)."""
    cons = []
    flow_c = (FLOW_FRACTION - rec["discharged_fraction"]) if rec.get("discharged_fraction") is not None else 1.0
    if rec.get("flowed"):
        flow_c = min(flow_c, 0.0)
    else:  # the majority of seeds did not flow: infeasible, whatever the mean fraction says
        flow_c = max(flow_c, 1e-3)
    cons.append(float(flow_c))
    if targets.no_flow_opening_m is not None:
        if "noflow_flowed" not in rec:       # not run: the flow trial already failed
            nf_c = 1.0
        elif rec["noflow_flowed"]:
            nf_c = max(rec["noflow_discharged_fraction"] - NOFLOW_FRACTION, 1e-3)
        else:
            nf_c = rec["noflow_discharged_fraction"] - NOFLOW_FRACTION
            nf_c = min(nf_c, 0.0)
        cons.append(float(nf_c))
    angle = rec.get("vision_deg")
    rec["angle_source"] = "vision"
    if angle is None and rec.get("geometric_deg") is not None and rec.get("flowed"):
        angle = rec["geometric_deg"]
        rec["angle_source"] = "geometric (vision failed)"
    if angle is None:
        rec["angle_source"] = None
    rec["angle_deg"] = angle
    obj = PENALTY
    within = False
    if angle is not None:
        z = (angle - targets.repose_deg) / targets.repose_tol_deg
        obj = z * z
        within = abs(z) <= 1.0
        for key, tol_key, flag in SECONDARY:
            if getattr(targets, key) is not None:
                obj += 0.5 * _secondary(rec, key, getattr(targets, key), getattr(targets, tol_key), flag)
                within = within and rec[flag]
        obj = min(obj, PENALTY)
    rec["angle_within"] = angle is not None and abs(angle - targets.repose_deg) <= targets.repose_tol_deg
    rec["constraints"] = cons
    rec["feasible"] = all(c <= 0 for c in cons)
    rec["objective"] = float(obj)
    rec["meets_targets"] = bool(rec["feasible"] and within)
    return rec


def constraints_of(frozen_trial):
    return frozen_trial.user_attrs.get("constraints", [1.0, 1.0])


def make_objective(card_in, space, targets, cfg, frames_dir: str | None, fold_constraints=False):
    """The optuna objective: suggest -> card -> simulate -> score; never raises for a bad run."""
    from calib.fit.space import suggest

    def objective(trial):
        params = suggest(trial, space)
        t0 = time.perf_counter()
        frame = os.path.join(frames_dir, f"trial_{trial.number}.png") if frames_dir else None
        trial.set_user_attr("host", os.uname().nodename)
        trial.set_user_attr("pid", os.getpid())
        try:
            card = card_in.with_values(**params)
            rec = simulate(card, targets, cfg, frame)
            rec["failure"] = None
        except (KeyboardInterrupt, SystemExit):
            raise
        except Exception as e:  # a failed/unstable run is a result, not a crash
            rec = {"flowed": False, "discharged_fraction": None, "vision_deg": None, "geometric_deg": None,
                   "failure": f"{type(e).__name__}: {' '.join(str(e).split())[:300]}",
                   "failure_trace": traceback.format_exc(limit=4)[-1500:]}
        score(rec, targets)
        if rec.get("failure"):
            rec["constraints"] = [1.0] * len(rec["constraints"])
            rec["feasible"] = False
        rec["wall_s"] = time.perf_counter() - t0
        rec["frame"] = os.path.basename(frame) if frame and os.path.exists(frame) else None
        for k, v in rec.items():
            if k in ("per_seed", "failure_trace"):
                v = _jsonable(v)
            trial.set_user_attr(k, _jsonable(v))
        value = rec["objective"]
        if fold_constraints:
            value += PENALTY * sum(max(c, 0.0) for c in rec["constraints"])
        return value

    return objective


def _jsonable(v):
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if hasattr(v, "item"):
        return _jsonable(v.item())
    return v

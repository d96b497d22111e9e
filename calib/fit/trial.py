"""One calibration trial's simulations: DEM hopper runs measured like the filmed test.

:func:`simulate` runs, for one parameter set (a card),

1. the hopper trial at the flow opening (``dem.trials.hopper.run_hopper_trial``); if it does not flow
   and ``flow_votes`` > 1, more fills until a majority of ``flow_votes`` agrees (near the
   threshold a fill of a few hundred grains jams by chance); if the majority does not flow, the outcome is
   decided and nothing else runs (early stop: the hopper itself stops at 0.4 s when nothing
   leaves it);
2. a side-view frame of the final state rendered with the same camera as the video (its sidecar
   when it has one) and measured by the same vision pipeline (:func:`calib.measure_image`), so
   the pipeline's biases cancel; the geometric angle (from particle positions) is kept beside it;
3. when a no-flow opening is a target, a short trial there (stopped at ``noflow_check_s``
   + 0.05 s: flowing or not is decided by then);
4. when the first seed is promising (within ``repeat_within`` tolerances of the target) and
   ``repeats`` > 1, more seeds (different fills), averaged: the pile of a few hundred grains is
   noisy.

Each DEM run uses the cores no other process is running on at its start
(:func:`dem.cpu.idle_threads`): two engine threads beside busy neighbours (another worker, a
test run) stall at every OpenMP barrier, and the results are bitwise the same for any thread
count, so this changes only the speed.

Everything is returned in a flat JSON-able dict (trial user attributes).  Exceptions and
non-finite states are caught by the caller (:mod:`calib.objective`).

``CALIB_SIMULATOR=analytic`` (environment) swaps the DEM for a closed-form stand-in (a few ms a
trial, optional ``CALIB_ANALYTIC_SLEEP`` seconds): used by the storage/worker tests only.
"""
from __future__ import annotations

import json
import math
import os
import time

import cv2
import numpy as np

from dem.util.cpu import idle_threads

__all__ = ["SimConfig", "simulate", "camera_for", "sim_discharge_duration", "sim_discharge_curve"]


class SimConfig:
    """What every trial of a study shares (JSON-able through :meth:`to_dict`)."""

    def __init__(self, scale="paper", seed=0, repeats=3, repeat_within=3.0, camera=None,
                 max_s=6.0, noflow_check_s=0.4, flow_votes=5):
        self.scale, self.seed, self.repeats = scale, int(seed), int(repeats)
        self.flow_votes = int(flow_votes)  # fills that vote on "flows" when the first one jams
        self.repeat_within = float(repeat_within)
        self.camera = camera          # dict for dem.render.Camera, or None (default framing)
        self.max_s, self.noflow_check_s = float(max_s), float(noflow_check_s)

    def to_dict(self):
        return dict(scale=self.scale, seed=self.seed, repeats=self.repeats,
                    repeat_within=self.repeat_within, camera=self.camera, max_s=self.max_s,
                    noflow_check_s=self.noflow_check_s, flow_votes=self.flow_votes)

    @classmethod
    def from_dict(cls, d):
        return cls(**d)


def camera_for(video: str | None, opening_m: float, image_size=(640, 480)) -> dict:
    """Camera (as a dict) of the simulated frames: the video's (sidecar) when it has one, else
    the hopper film's default side view (``dem.render.hopper_side_view``, as the trial's film)."""
    if video:
        side = os.fspath(video) + ".json"
        if os.path.exists(side):
            try:
                with open(side) as fh:
                    cam = json.load(fh)["camera"]
                cam.pop("px_per_m", None)
                return cam
            except (OSError, ValueError, KeyError):
                pass
    from dem.trials.hopper_geometry import HopperGeometry
    from dem.render import hopper_side_view

    cam = hopper_side_view(HopperGeometry(opening_m).top_z_m, image_size=image_size)
    d = cam.to_dict()
    d.pop("px_per_m", None)
    return d


def _camera(d):
    from dem.render import Camera

    return Camera(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()})


def sim_discharge_duration(ts, total_kg: float, simulated_s: float, stop_reason: str,
                           rest_window_s: float = 0.1) -> float | None:
    """Discharge duration (s) of a trial, defined as the video's (first change to last change
    of the picture): from the first record with mass out of the hopper to the moment everything
    came to rest (the rest stop fires ``rest_window_s`` after the last change)."""
    if ts is None or len(ts) < 3 or stop_reason != "rest":
        return None
    out = total_kg - ts["in_hopper_mass_kg"].to_numpy()
    t = ts["t_s"].to_numpy()
    if out[-1] <= 0:
        return None
    t0 = float(t[int(np.argmax(out > 0.002 * total_kg))])
    end = simulated_s - rest_window_s
    return end - t0 if end > t0 else None


def sim_discharge_curve(ts, total_kg: float, n: int = 64) -> dict | None:
    """The discharged mass fraction against time, for the report beside the film's curve:
    ``{"t_s": [...], "relative": [...]}``, time (s) from the first record with mass out of the
    hopper (0.2 % of the charge), fraction of the mass that left the hopper by the end (0..1),
    at most ``n`` samples.  None when nothing left the hopper."""
    if ts is None or len(ts) < 3:
        return None
    out = total_kg - ts["in_hopper_mass_kg"].to_numpy()
    t = ts["t_s"].to_numpy()
    if out[-1] <= 0:
        return None
    k0 = int(np.argmax(out > 0.002 * total_kg))
    idx = np.unique(np.linspace(k0, len(t) - 1, min(n, len(t) - k0)).round().astype(int))
    return {"t_s": [round(float(t[i] - t[k0]), 6) for i in idx],
            "relative": [round(float(out[i] / out[-1]), 4) for i in idx]}


def _vision(img, px_per_m):
    from calib.errors import MeasurementError
    from calib.vision.measure import measure_image

    try:
        m = measure_image(img, px_per_m=px_per_m)
        return {"vision_deg": float(m.repose_angle_deg), "vision_unc_deg": float(m.repose_angle_uncertainty_deg),
                "vision_left_deg": float(m.repose_angle_left_deg),
                "vision_right_deg": float(m.repose_angle_right_deg), "vision_error": None}
    except MeasurementError as e:
        return {"vision_deg": None, "vision_unc_deg": None, "vision_left_deg": None,
                "vision_right_deg": None, "vision_error": " ".join(str(e).split())[:200]}


def _fin(v):
    return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else float(v)


def _one_seed(card, targets, cfg: SimConfig, seed: int, frame_path: str | None, times: dict):
    from dem.trials.hopper import HopperConfig, run_hopper_trial
    from dem.render import render_simulation

    r = run_hopper_trial(card, HopperConfig(
        opening_m=targets.opening_m, scale=cfg.scale, seed=seed, keep_sim=True, max_s=cfg.max_s,
        noflow_check_s=cfg.noflow_check_s, threads=idle_threads()))
    times["fill_s"] += r.fill_wall_s
    times["flow_run_s"] += r.wall_s - r.fill_wall_s
    sim = r.final_sim
    if not (np.all(np.isfinite(sim.pos)) and np.all(np.isfinite(sim.vel))):
        raise FloatingPointError("unstable: non-finite particle state at the end of the flow trial")
    d = r.to_dict()
    rec = {"seed": seed, "flowed": bool(d["flowed"]), "discharged_fraction": float(d["discharged_fraction"]),
           "geometric_deg": _fin(d["repose_angle_deg"]), "geometric_left_deg": _fin(d["repose_angle_left_deg"]),
           "geometric_right_deg": _fin(d["repose_angle_right_deg"]), "pile_height_m": _fin(d["pile_height_m"]),
           "mass_flow_rate_kg_s": _fin(d["mass_flow_rate_kg_s"]), "stop_reason": d["stop_reason"],
           "simulated_s": float(d["simulated_s"]), "particles": int(d["particles"]),
           "lost_particles": int(d["lost_particles"]), "bonds_installed": int(d["bonds_installed"]),
           "bonds_broken": int(d["bonds_broken"]), "cache_hit": bool(d["cache_hit"]),
           "discharge_s": sim_discharge_duration(r.timeseries, d["total_mass_kg"], d["simulated_s"],
                                                  d["stop_reason"], d["thresholds"]["rest_window_s"]) if d["flowed"] else None,
           "discharge_curve": sim_discharge_curve(r.timeseries, d["total_mass_kg"]) if d["flowed"] else None}
    rec["mean_rate_kg_s"] = d["total_mass_kg"] / rec["discharge_s"] if rec["discharge_s"] else None
    t1 = time.perf_counter()
    cam = _camera(cfg.camera)
    img = render_simulation(sim, cam, floor_z=0.0)
    rec.update(_vision(img, cam.px_per_m) if d["flowed"] else
               {"vision_deg": None, "vision_error": "no flow: no pile"})
    if frame_path:
        ok, buf = cv2.imencode(".png", img)
        if ok:
            from calib.vision.measure import atomic_write_bytes

            atomic_write_bytes(frame_path, buf.tobytes())
    times["render_vision_s"] += time.perf_counter() - t1
    return rec


def _noflow(card, targets, cfg, seed, times):
    from dem.trials.hopper import HopperConfig, run_hopper_trial

    r = run_hopper_trial(card, HopperConfig(
        opening_m=targets.no_flow_opening_m, scale=cfg.scale, seed=seed,
        max_s=cfg.noflow_check_s + 0.05, noflow_check_s=cfg.noflow_check_s, threads=idle_threads()))
    times["fill_s"] += r.fill_wall_s
    times["noflow_run_s"] += r.wall_s - r.fill_wall_s
    return {"noflow_flowed": r.stop_reason != "no_flow", "noflow_discharged_fraction": float(r.discharged_fraction),
            "noflow_stop_reason": r.stop_reason}


def simulate(card, targets, cfg: SimConfig, frame_path: str | None = None) -> dict:
    """Run the trial's simulations (see module docstring) -> flat record."""
    if os.environ.get("CALIB_SIMULATOR") == "analytic":
        return _analytic(card, targets, cfg, frame_path)
    times = {"fill_s": 0.0, "flow_run_s": 0.0, "noflow_run_s": 0.0, "render_vision_s": 0.0}
    first = _one_seed(card, targets, cfg, cfg.seed, frame_path, times)
    out = {"seeds": [first]}
    if not first["flowed"] and cfg.flow_votes > 1:
        _vote_on_flow(card, targets, cfg, frame_path, times, out["seeds"])
    decided = not _majority_flowed(out["seeds"])
    if not decided and targets.no_flow_opening_m is not None:
        out.update(_noflow(card, targets, cfg, cfg.seed, times))
        decided = out["noflow_flowed"]
    ang = first.get("vision_deg")
    if not decided and cfg.repeats > 1 and ang is not None and \
            abs(ang - targets.repose_deg) <= cfg.repeat_within * targets.repose_tol_deg:
        for k in range(len(out["seeds"]), cfg.repeats):
            out["seeds"].append(_one_seed(card, targets, cfg, cfg.seed + k, None, times))
    out["times"] = times
    return _combine(out)


def _majority_flowed(seeds) -> bool:
    n = len(seeds)
    return sum(s["flowed"] for s in seeds) * 2 > n or (n == 1 and seeds[0]["flowed"])


def _vote_on_flow(card, targets, cfg: SimConfig, frame_path, times, seeds) -> None:
    """The first fill jammed: run more fills (seeds + 1, + 2, ...) until a majority of
    ``cfg.flow_votes`` fills agrees. Near the jamming threshold the outcome of a few hundred
    grains is itself random: at the demo's true values 3 of 16 quick fills jammed (seeds 0-7 on
    two engine versions that differ only in rounding, and which ones jam changes with rounding),
    so one jammed fill must not reject a parameter set. With a jam chance p = 0.2, a vote of 3
    fills calls a flowing card jammed 10 % of the time, a vote of 5 (the default) 6 %. The frame
    is taken from the first fill that flows."""
    need = cfg.flow_votes // 2 + 1
    for k in range(1, cfg.flow_votes):
        flowing = sum(s["flowed"] for s in seeds)
        if flowing >= need or len(seeds) - flowing >= need:
            return
        seeds.append(_one_seed(card, targets, cfg, cfg.seed + k, frame_path if not flowing else None,
                               times))


def _mean(vals):
    v = [x for x in vals if x is not None]
    return float(np.mean(v)) if v else None


def _combine(out) -> dict:
    seeds = out.pop("seeds")
    n = len(seeds)
    curve = next((s["discharge_curve"] for s in seeds if s.get("discharge_curve")), None)
    for s in seeds:  # one curve per trial is kept (the first flowing fill's)
        s.pop("discharge_curve", None)
    rec = {"n_seeds": n, "flowed": _majority_flowed(seeds),
           "discharged_fraction": _mean([s["discharged_fraction"] for s in seeds]),
           "vision_deg": _mean([s.get("vision_deg") for s in seeds]),
           "geometric_deg": _mean([s.get("geometric_deg") for s in seeds]),
           "discharge_s": _mean([s.get("discharge_s") for s in seeds]),
           "mean_rate_kg_s": _mean([s.get("mean_rate_kg_s") for s in seeds]),
           "discharge_curve": curve,
           "mass_flow_rate_kg_s": _mean([s.get("mass_flow_rate_kg_s") for s in seeds]),
           "vision_seed_spread_deg": (float(np.std([s["vision_deg"] for s in seeds if s.get("vision_deg") is not None]))
                                      if sum(s.get("vision_deg") is not None for s in seeds) > 1 else None),
           "vision_error": next((s.get("vision_error") for s in seeds if s.get("vision_error")), None),
           "per_seed": seeds}
    rec.update(out)
    return rec


# ----------------------------------------------------------------------------- test stand-in
def _analytic(card, targets, cfg, frame_path):
    """Closed-form stand-in for the DEM (tests of storage, workers, reports)."""
    c = card.data["contact"]
    sleep = float(os.environ.get("CALIB_ANALYTIC_SLEEP", "0") or 0)
    t0 = time.perf_counter()
    if sleep:
        time.sleep(sleep)
    bond = math.log10(max(c["bond_tensile_N"], 1e-9)) + 0.5 * math.log10(max(c["bond_shear_N"], 1e-9))
    ang = 18.0 + 14.0 * c["friction"] + 2.0 * (bond + 6.0) + 2.0 * math.log10(c.get("kn_N_per_m", 1e4) / 1e4)
    ang += 20.0 * c.get("rolling_friction", 0.0)
    coh = c.get("cohesion_energy_density_J_per_m3", 0.0)
    ang += 1e-4 * coh                           # 1e5 J/m3: +10 deg
    flowed = c["bond_tensile_N"] < 0.03 and coh < 6e4   # cohesion arches the outlet, as in the DEM
    noflow_flowed = c["bond_tensile_N"] < 2e-5
    if frame_path:
        img = np.full((240, 320, 3), 235, np.uint8)
        img[200:] = 120
        h = 80 * math.tan(math.radians(min(ang, 60))) if flowed else 0
        pts = np.array([[160 - 80, 200], [160, 200 - int(h)], [160 + 80, 200]], np.int32)
        if flowed:
            cv2.fillPoly(img, [pts], (60, 60, 60))
        from calib.vision.measure import atomic_write_bytes

        atomic_write_bytes(frame_path, cv2.imencode(".png", img)[1].tobytes())
    rec = {"n_seeds": 1, "flowed": flowed, "discharged_fraction": 1.0 if flowed else 0.0,
           "vision_deg": ang if flowed else None, "geometric_deg": ang - 0.5 if flowed else None,
           "discharge_s": 1.0 if flowed else None, "mass_flow_rate_kg_s": 0.1 if flowed else 0.0,
           "discharge_curve": {"t_s": [0.0, 0.5, 1.0], "relative": [0.0, 0.5, 1.0]} if flowed else None,
           "mean_rate_kg_s": 0.08 * (1.0 + c["friction"]) if flowed else None,
           "vision_seed_spread_deg": None, "vision_error": None if flowed else "no flow: no pile",
           "per_seed": []}
    if flowed and targets.no_flow_opening_m is not None:
        rec.update({"noflow_flowed": noflow_flowed, "noflow_discharged_fraction": 0.5 if noflow_flowed else 0.0,
                    "noflow_stop_reason": "max_time" if noflow_flowed else "no_flow"})
    rec["times"] = {"fill_s": 0.0, "flow_run_s": time.perf_counter() - t0, "noflow_run_s": 0.0,
                    "render_vision_s": 0.0}
    return rec

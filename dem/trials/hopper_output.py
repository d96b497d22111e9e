"""What a hopper trial gives back and writes (SI units): :class:`HopperResult`, the side-view
film and the output folder (``discharge.csv``, ``final.npz``, ``result.json`` and, with the
film, ``final_side.png``)."""
from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field

from dem.io.snapshots import write_snapshot_npz
from dem.trials.hopper_geometry import HopperGeometry
from dem.util.files import atomic_open, write_csv, write_text

#: columns of the trial's time series (one row per record)
TIMESERIES_COLUMNS = ["t_s", "discharged_mass_kg", "in_hopper_mass_kg", "lost_mass_kg", "kinetic_J",
                      "kinetic_translational_J", "bonds_intact"]
#: columns of ``discharge.csv``, in file order
DISCHARGE_CSV_COLUMNS = ["t_s", "discharged_mass_kg", "in_hopper_mass_kg", "kinetic_J",
                         "bonds_intact", "lost_mass_kg", "kinetic_translational_J"]


@dataclass
class HopperResult:
    """One hopper trial: masses (kg), rate (kg/s), angles (deg), heights (m), times (s)."""

    flowed: bool
    opening_m: float
    scale: str
    seed: int
    discharged_mass_kg: float
    in_hopper_mass_kg: float
    lost_mass_kg: float
    total_mass_kg: float
    discharged_fraction: float
    mass_flow_rate_kg_s: float
    repose_angle_deg: float
    repose_angle_left_deg: float
    repose_angle_right_deg: float
    pile_height_m: float
    particles: int
    simulated_s: float
    wall_s: float
    fill_wall_s: float
    cache_hit: bool
    dt_s: float
    dt_limit_s: float
    bonds_installed: int
    bonds_broken: int
    lost_particles: int
    stop_reason: str
    card_name: str
    thresholds: dict = field(default_factory=dict)
    timeseries: object = field(default=None, repr=False)
    final_sim: object = field(default=None, repr=False)

    def to_dict(self) -> dict:
        """The figures (no time series, no simulation)."""
        return {k: v for k, v in asdict(self).items() if k not in ("timeseries", "final_sim")}


def jsonable(d: dict) -> dict:
    """``d`` with non-finite floats (also in nested dicts) replaced by None (JSON null)."""
    out = {}
    for k, v in d.items():
        if isinstance(v, float) and not math.isfinite(v):
            out[k] = None
        elif isinstance(v, dict):
            out[k] = jsonable(v)
        else:
            out[k] = v
    return out


def make_recorder(out: str, geom: HopperGeometry, floor_half: float, fps: float = 30.0,
                  every_s: float | None = None, image_size=(960, 720)):
    """Side-view (x-z, looking along +y) film of the trial: ``out/hopper.mp4`` (+ sidecar JSON),
    real time by default (one frame every 1/fps s of simulated time)."""
    from dem.render import VideoRecorder, hopper_side_view

    cam = hopper_side_view(geom.top_z_m, floor_half, image_size=image_size)
    return VideoRecorder(os.path.join(out, "hopper.mp4"), cam, fps=fps,
                         every_s=every_s if every_s else 1.0 / fps, floor_z=0.0)


def write_outputs(out: str, res: HopperResult, sim, camera=None) -> None:
    """Write the trial's output folder ``out``; with the film's ``camera``, also the last frame
    ``final_side.png``."""
    os.makedirs(out, exist_ok=True)
    write_csv(os.path.join(out, "discharge.csv"), res.timeseries[DISCHARGE_CSV_COLUMNS])
    write_snapshot_npz(os.path.join(out, "final.npz"), sim)
    if camera is not None:
        _write_last_frame(os.path.join(out, "final_side.png"), sim, camera)
    write_text(os.path.join(out, "result.json"), json.dumps(jsonable(res.to_dict()), indent=2) + "\n")


def _write_last_frame(path: str, sim, camera) -> None:
    from dem.render import render_simulation
    import cv2

    img = render_simulation(sim, camera, floor_z=0.0)
    ok, buf = cv2.imencode(".png", img)
    if ok:
        with atomic_open(path, "wb") as fh:
            fh.write(buf.tobytes())

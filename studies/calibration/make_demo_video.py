"""Render the demo hopper video ``videos/hopper.mp4`` from a known card.

    python studies/calibration/make_demo_video.py [--scale quick] [--out videos]

Writes ``hopper.mp4`` (+ sidecar ``hopper.mp4.json``: camera, frame times), the true card
``hopper_true_card.json``, the input card a calibration starts from ``hopper_card_in.json``
(the true card with the searched contact values reset to the seed's: what is known before the
calibration: sizes, density, rolling resistance, wall values) and ``hopper_truth.json`` (the true
values, the DEM's own outcome and the scale).

The film is the hopper trial's own (``run_hopper_trial`` with ``HopperConfig(video=True)``, real time, 30 fps),
reduced to 640 x 480, with ``LEAD`` copies of the first frame before the outlet opens (the
camera films the full hopper before the test) and ``TAIL`` copies of the last frame (it films
the settled pile for a moment), so the vision pipeline sees a background, the flow and a rest.
"""
import argparse
import copy
import json
import os
import shutil
import sys
import tempfile

import cv2

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", ".."))

from dem.io.card import card_from_dict, load_card  # noqa: E402
from dem.trials.hopper import HopperConfig, run_hopper_trial  # noqa: E402

TRUE_VALUES = {"bond_tensile_N": 1.0e-3, "bond_shear_N": 1.0e-3, "friction": 0.6,
               "kn_N_per_m": 8.0e3, "ks_N_per_m": 6.0e3}
KNOWN = {"contact.rolling_friction": 0.15, "wall.rolling_friction": 0.5}
LEAD, TAIL, SIZE = 8, 10, (640, 480)


def cards():
    seed = load_card(None)
    d = copy.deepcopy(seed.data)
    d["contact"]["rolling_friction"] = KNOWN["contact.rolling_friction"]
    d["wall"]["rolling_friction"] = KNOWN["wall.rolling_friction"]
    d["name"] = "demo-hopper-input"
    d["provenance"] = {"source": "calibration demo: the seed card with rolling resistance "
                       "0.15 (particles) and 0.5 (floor and walls) taken as known; the "
                       "calibrated contact values are the seed's until fitted"}
    card_in = card_from_dict(d)
    t = card_in.with_values(**TRUE_VALUES)
    td = copy.deepcopy(t.data)
    td["name"] = "demo-hopper-truth"
    td["provenance"] = {"source": "calibration demo: the card videos/hopper.mp4 was rendered from"}
    return card_in, card_from_dict(td)


def make_film(truth, card_in, scale: str, seed: int, out: str, info: dict) -> dict:
    """Film ``truth``'s hopper trial (3.2 cm outlet) into ``out/hopper.mp4`` (+ sidecar), run the
    1.3 cm outlet too, save both cards and ``out/hopper_truth.json`` (``info`` plus the DEM's own
    outcome); returns the truth record."""
    os.makedirs(out, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix="demo_video_")
    try:
        r = run_hopper_trial(truth, HopperConfig(opening_m=0.032, scale=scale, seed=seed,
                                                 out=tmp, video=True))
        r13 = run_hopper_trial(truth, HopperConfig(opening_m=0.013, scale=scale, seed=seed,
                                                   max_s=0.45))
        with open(os.path.join(tmp, "hopper.mp4.json")) as fh:
            meta = json.load(fh)
        cap = cv2.VideoCapture(os.path.join(tmp, "hopper.mp4"))
        frames = []
        while True:
            ok, fr = cap.read()
            if not ok:
                break
            frames.append(cv2.resize(fr, SIZE, interpolation=cv2.INTER_AREA))
        cap.release()
        dst = os.path.join(out, "hopper.mp4")
        w = cv2.VideoWriter(dst + ".tmp.mp4", cv2.VideoWriter_fourcc(*"mp4v"), meta["fps"], SIZE)
        seq = [frames[0]] * LEAD + frames + [frames[-1]] * TAIL
        for fr in seq:
            w.write(fr)
        w.release()
        os.replace(dst + ".tmp.mp4", dst)
        cam = meta["camera"]
        cam["image_size"] = list(SIZE)
        cam["px_per_m"] = SIZE[0] / cam["width_m"]
        dt = meta["every_s"]
        times = [-(LEAD - k) * dt for k in range(LEAD)] + meta["frame_times_s"] + \
            [meta["frame_times_s"][-1] + (k + 1) * dt for k in range(TAIL)]
        meta.update(video="hopper.mp4", n_frames=len(seq), frame_times_s=times, camera=cam,
                    px_per_m=cam["px_per_m"], image_size=list(SIZE), frames_dir=None, frame_files=[],
                    note=f"{LEAD} copies of the first frame before the outlet opens (t < 0) and {TAIL} "
                         "of the last after the trial stopped; reduced to 640x480")
        meta.pop("floor_row_px", None)
        with open(dst + ".json", "w") as fh:
            json.dump(meta, fh, indent=1)
        card_in.save(os.path.join(out, "hopper_card_in.json"))
        truth.save(os.path.join(out, "hopper_true_card.json"))
        d = r.to_dict()
        info = dict(info, scale=scale, seed=seed, opening_m=0.032, no_flow_opening_m=0.013,
                    dem={k: d[k] for k in ("flowed", "repose_angle_deg", "repose_angle_left_deg",
                                           "repose_angle_right_deg", "mass_flow_rate_kg_s",
                                           "discharged_mass_kg", "total_mass_kg", "simulated_s",
                                           "particles", "stop_reason")},
                    dem_no_flow_opening={"flowed": r13.stop_reason != "no_flow",
                                         "discharged_fraction": r13.discharged_fraction},
                    card_in="hopper_card_in.json", true_card="hopper_true_card.json")
        with open(os.path.join(out, "hopper_truth.json"), "w") as fh:
            json.dump(info, fh, indent=2, default=lambda v: None)
        return info
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--scale", default="quick", choices=["paper", "quick"])
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "..", "videos"))
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    card_in, truth = cards()
    info = make_film(truth, card_in, a.scale, a.seed, a.out, {"true_values": TRUE_VALUES, "known_values": KNOWN})
    print(json.dumps(info, indent=1, default=str))


if __name__ == "__main__":
    main()

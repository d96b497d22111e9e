"""Flow timing and final angle on synthetic videos; the audit image."""

import json
import os

import numpy as np
import pytest

from calib import measure_video
from calib.cli import main
from calib.vision.synthetic import Degradations, Scene, write_video


@pytest.fixture(scope="module")
def videos(tmp_path_factory):
    d = tmp_path_factory.mktemp("vid")
    out = {}
    p = str(d / "clean.mp4")
    out["mp4"] = (p, write_video(p, Scene(angle_left_deg=28, angle_right_deg=34, marker=True), fps=30,
                                 n_frames=48, onset_frame=7, end_frame=31))
    p = str(d / "degraded.avi")
    out["avi"] = (p, write_video(p, Scene(angle_left_deg=38, angle_right_deg=33, rig=True, material="light", seed=3),
                                 Degradations.realistic(), fps=24, n_frames=45, onset_frame=12, end_frame=29))
    return out


@pytest.mark.parametrize("key", ["mp4", "avi"])
def test_flow_events_within_two_frames(videos, key):
    path, t = videos[key]
    r = measure_video(path)
    fps = t["fps"]
    assert r.flowed is True
    assert abs(r.flow_onset_s - t["flow_onset_s"]) * fps <= 2.0 + 1e-9
    assert abs(r.flow_end_s - t["flow_end_s"]) * fps <= 2.0 + 1e-9
    assert r.frame_count == t["frame_count"]
    assert r.frames_used[0] > t["end_frame"] and r.frames_used[1] == t["frame_count"] - 1
    tol = 0.5 if key == "mp4" else 1.5
    assert abs(r.repose_angle_left_deg - t["repose_angle_left_deg"]) <= tol
    assert abs(r.repose_angle_right_deg - t["repose_angle_right_deg"]) <= tol
    rel = np.array(r.discharge_curve["relative"])
    ts = np.array(r.discharge_curve["t_s"])
    assert len(rel) == len(ts) > 10
    fr = np.round(ts * fps)
    assert abs(rel[fr < t["onset_frame"]]).max() < 0.05
    assert abs(rel[fr > t["end_frame"] + 2] - 1).max() < 0.05
    mid = rel[(fr > t["onset_frame"] + 3) & (fr < t["end_frame"] - 3)]
    assert (mid > 0.05).all() and (mid < 0.98).all()


def test_cli_json_and_audit(videos, tmp_path, capsys):
    path, t = videos["mp4"]
    rc = main(["measure", "--video", path, "--json", "--out", str(tmp_path), "--marker-size-m", "0.06"])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    for k in ["repose_angle_left_deg", "repose_angle_right_deg", "repose_angle_deg", "repose_angle_uncertainty_deg",
              "pile_height_px", "pile_base_width_px", "pile_height_m", "pile_base_width_m", "px_per_m",
              "scale_source", "frames_used", "flowed", "flow_onset_s", "flow_end_s", "discharge_duration_s",
              "discharge_curve", "fps", "frame_count"]:
        assert k in d
    assert d["scale_source"] == "aruco"
    png = tmp_path / "clean_audit.png"
    assert png.exists() and png.stat().st_size > 10000
    assert json.loads((tmp_path / "clean.json").read_text())["repose_angle_deg"] == d["repose_angle_deg"]
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".tmp_")]


def test_portrait_60fps_mp4(tmp_path):
    p = str(tmp_path / "portrait.mp4")
    write_video(p, Scene(width=270, height=480, angle_left_deg=35, angle_right_deg=30, seed=5),
                Degradations(portrait=True, noise_sigma=4.0, tilt_deg=2.0, motion_blur_px=15),
                fps=60, n_frames=40, onset_frame=5, end_frame=27)
    r = measure_video(p)
    assert abs(r.flow_onset_s * 60 - 5) <= 2 and abs(r.flow_end_s * 60 - 27) <= 2
    assert r.fps == 60
    assert abs(r.repose_angle_deg - 32.5) <= 1.5

"""Perspective (keystone) correction from vanishing points (calib.vision.perspective).

The physical check uses a pinhole camera turned about its centre (``K R K^-1``,
square pixels, principal point at the centre), the model the correction
assumes; the corner-shift keystone of ``Degradations.perspective`` is covered
by test_vision_accuracy.py.
"""

import numpy as np
import pytest

from calib import measure_image
from calib.vision.floor import detect_floor
from calib.vision.perspective import rectify
from calib.vision.segment import to_gray
from calib.vision.synthetic import Degradations, Scene, camera_rotation_homography, render_still


@pytest.mark.parametrize("portrait,pitch,yaw,focal", [(False, 5.0, 4.0, 0.9), (True, -4.0, 5.0, 1.0)])
def test_pinhole_camera_keystone_removed(portrait, pitch, yaw, focal):
    sc = Scene(angle_left_deg=40, angle_right_deg=27, rig=True, material="dark", seed=11)
    deg = Degradations(portrait=portrait, tilt_deg=2.0, camera_pitch_deg=pitch, camera_yaw_deg=yaw, focal_frac=focal)
    img, t = render_still(sc, deg)
    r = measure_image(img)
    r0 = measure_image(img, perspective=False)
    e = np.array([r.repose_angle_left_deg - 40, r.repose_angle_right_deg - 27])
    e0 = np.array([r0.repose_angle_left_deg - 40, r0.repose_angle_right_deg - 27])
    assert r.perspective == "vertical+horizontal"
    assert np.abs(e).max() <= 0.5, e
    assert np.abs(e0).max() > 0.9, e0  # the uncorrected pipeline is visibly biased here
    assert abs(r.floor_tilt_deg) < 8


def test_rectified_frame_makes_rig_edges_vertical_and_horizontal():
    """Map the true (scene) rig-post and cross-bar edges through the warp, then
    through the estimated floor frame: they must come out vertical / horizontal."""
    sc = Scene(angle_left_deg=35, angle_right_deg=35, rig=True, seed=3)
    deg = Degradations(camera_pitch_deg=5.0, camera_yaw_deg=-4.0, focal_frac=0.9)
    img, _ = render_still(sc, deg)
    g = to_gray(img)
    R = rectify(g, detect_floor(g))
    M = camera_rotation_homography(sc.width, sc.height, 5.0, -4.0, 0.9)
    W, H = sc.width, sc.height

    def to_uv(x, y):
        q = M @ np.array([x, y, 1.0])
        return np.array(R.floor.to_floor_frame(q[0] / q[2], q[1] / q[2]))

    for xp in (0.05 * W, 0.95 * W):  # posts
        d = to_uv(xp, 0.1 * H) - to_uv(xp, 0.75 * H)
        assert abs(np.degrees(np.arctan2(d[0], d[1]))) < 0.1
    d = to_uv(0.9 * W, 0.03 * H) - to_uv(0.1 * W, 0.03 * H)  # cross-bar
    assert abs(np.degrees(np.arctan2(d[1], d[0]))) < 0.1
    # the uncorrected floor frame does not achieve this
    q0, q1 = M @ [0.05 * W, 0.1 * H, 1], M @ [0.05 * W, 0.75 * H, 1]
    from calib.vision.floor import FloorLine
    F = FloorLine(R.floor.a, R.floor.b)
    d0 = np.array(F.to_floor_frame(q0[0] / q0[2], q0[1] / q0[2])) - np.array(F.to_floor_frame(q1[0] / q1[2], q1[1] / q1[2]))
    assert abs(np.degrees(np.arctan2(d0[0], d0[1]))) > 1.0


def test_no_reference_edges_leaves_measurement_unchanged():
    img, _ = render_still(Scene(angle_left_deg=33, angle_right_deg=30, hopper=False, rig=False, seed=2))
    r = measure_image(img)
    r0 = measure_image(img, perspective=False)
    assert r.perspective.startswith("none")
    assert r.repose_angle_left_deg == r0.repose_angle_left_deg
    assert r.repose_angle_right_deg == r0.repose_angle_right_deg
    assert r.perspective_correction_deg == 0.0


def test_clean_frame_correction_is_negligible():
    img, _ = render_still(Scene(angle_left_deg=30, angle_right_deg=42, rig=True, seed=4))
    r = measure_image(img)
    assert r.perspective == "vertical+horizontal"
    assert abs(r.perspective_correction_deg) < 0.05
    assert abs(r.repose_angle_left_deg - 30) <= 0.5 and abs(r.repose_angle_right_deg - 42) <= 0.5

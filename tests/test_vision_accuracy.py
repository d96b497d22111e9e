"""Accuracy of the angle measurement on synthetic stills with known truth."""

import numpy as np
import pytest

from calib import measure_image
from calib.vision.synthetic import Degradations, Scene, render_still


@pytest.mark.parametrize("angle", [20, 25, 30, 35, 40, 45, 50])
@pytest.mark.parametrize("material", ["dark", "light"])
def test_clean_within_half_degree(angle, material):
    sc = Scene(angle_left_deg=angle, angle_right_deg=angle + (3 if angle < 50 else -4),
               material=material, seed=angle)
    img, t = render_still(sc)
    r = measure_image(img)
    assert abs(r.repose_angle_left_deg - t["repose_angle_left_deg"]) <= 0.5
    assert abs(r.repose_angle_right_deg - t["repose_angle_right_deg"]) <= 0.5
    assert abs(r.pile_height_px - t["pile_height_px"]) <= 3.0
    assert 0 < r.repose_angle_uncertainty_deg < 2


DEGS = {
    "tilt": Degradations(tilt_deg=3.0),
    "perspective": Degradations(perspective=0.03),
    "lighting": Degradations(lighting=0.35),
    "shadow": Degradations(shadow=0.3),
    "noise": Degradations(noise_sigma=6.0),
    "jpeg": Degradations(jpeg_quality=60),
    "portrait": Degradations(portrait=True),
    "combined": Degradations.realistic(),
    "combined_portrait": Degradations.realistic(portrait=True),
}


@pytest.mark.parametrize("name", list(DEGS))
@pytest.mark.parametrize("angles", [(24, 29), (41, 36)])
def test_degradations_within_1p5_degrees(name, angles):
    sc = Scene(angle_left_deg=angles[0], angle_right_deg=angles[1], rig=True,
               material="dark" if angles[0] < 30 else "light", seed=7)
    img, t = render_still(sc, DEGS[name])
    r = measure_image(img)
    assert abs(r.repose_angle_left_deg - angles[0]) <= 1.5
    assert abs(r.repose_angle_right_deg - angles[1]) <= 1.5
    if name in ("tilt", "combined"):
        assert abs(r.floor_tilt_deg + 3.0) < 0.5  # image y points down: +3 deg roll -> -3 slope


def test_wrong_truth_would_fail():
    """The check is sensitive: a 2-degree change in the scene is seen."""
    a, _ = render_still(Scene(angle_left_deg=30, angle_right_deg=30))
    b, _ = render_still(Scene(angle_left_deg=32, angle_right_deg=32))
    ra, rb = measure_image(a), measure_image(b)
    assert 1.5 < rb.repose_angle_deg - ra.repose_angle_deg < 2.5


def test_rgb_and_grey_arrays_accepted():
    img, t = render_still(Scene(angle_left_deg=33, angle_right_deg=33))
    r1 = measure_image(img[..., ::-1].copy())
    r2 = measure_image(img.mean(2).astype(np.uint8))
    for r in (r1, r2):
        assert abs(r.repose_angle_deg - 33) <= 0.5


def test_scale_from_aruco_and_user():
    img, t = render_still(Scene(marker=True, angle_left_deg=30, angle_right_deg=30))
    r = measure_image(img, marker_size_m=0.06)
    assert r.scale_source == "aruco"
    assert abs(r.px_per_m - t["px_per_m"]) / t["px_per_m"] < 0.02
    assert abs(r.pile_height_m - t["pile_height_px"] / t["px_per_m"]) < 0.005
    r = measure_image(img, px_per_m=1000.0)
    assert r.scale_source == "user" and r.pile_height_m == pytest.approx(r.pile_height_px / 1000, rel=1e-3)
    r = measure_image(img)
    assert r.px_per_m is None and r.pile_height_m is None and r.pile_base_width_m is None


def test_combined_portrait_perspective_corrected():
    """Formerly the known weak case (xfail): the 3 % keystone in a portrait frame
    biased the left flank by ~1.9 deg.  The vanishing-point rectification
    (calib.perspective, rig posts + cross-bar/hopper rim) brings it within 1.5 deg;
    without it the same image still fails (the test is sensitive to the method)."""
    sc = Scene(angle_left_deg=40, angle_right_deg=25, rig=True, material="dark", seed=104)
    img, t = render_still(sc, Degradations.realistic(portrait=True))
    r = measure_image(img)
    assert r.perspective == "vertical+horizontal"
    assert abs(r.repose_angle_left_deg - 40) <= 1.5
    assert abs(r.repose_angle_right_deg - 25) <= 1.5
    r0 = measure_image(img, perspective=False)
    assert r0.perspective == "off" and r0.perspective_correction_deg == 0.0
    assert abs(r0.repose_angle_left_deg - 40) > 1.5
    # the correction removes a positive bias; the reported correction is the angle change
    assert r.perspective_correction_deg < -0.1
    assert r.repose_angle_deg == pytest.approx(r0.repose_angle_deg + r.perspective_correction_deg, abs=0.05)


def _outline_with_skirt(dip: bool):
    """Floor-frame outline (u, v) px: a 50-px triangle pile (apex u = 100, toe u = 200) with a
    12-px-high skirt to u = 400 beyond a 26-px dip to the floor when ``dip``, or merging with the
    flank (from u = 170) when not."""
    u = np.arange(0.0, 401.0)
    v = np.where(u <= 100, 0.5 * u, np.maximum(50 - 0.5 * (u - 100), 0.0))
    skirt = u > (206 if dip else 170)
    v[skirt] = np.maximum(v[skirt], 12.0)
    return np.c_[u, v]


def test_flank_ends_at_the_first_dip_below_the_window():
    from calib.vision.flanks import _toe_u
    uv = _outline_with_skirt(dip=True)
    toe = _toe_u(uv, "right", 100.0, level=10.0)
    assert 175 <= toe <= 185  # the triangle crosses v = 10 at u = 180; the skirt is beyond
    assert _toe_u(uv, "left", 100.0, level=10.0) == pytest.approx(19.5, abs=1.0)
    # without a dip the skirt joins the flank: nothing to cut
    assert _toe_u(_outline_with_skirt(dip=False), "right", 100.0, level=10.0) > 400

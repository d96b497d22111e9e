"""Issue 21: a pile lit from one side casts a shadow beside one flank; the flank must follow
the grains, or the result must say it may not (warnings, widened uncertainty)."""

import json

import numpy as np
import pytest

from calib import measure_image, measure_video
from calib.vision.flank_checks import FLAGGED_FLANK_DEG, widen_uncertainty
from calib.vision.measure import write_audit
from calib.vision.synthetic import Degradations, Scene, render_still, write_video


def _deg(side, depth, soft, stretch, **kw):
    """Realistic camera degradations plus a lamp on the side opposite ``side`` (+1: shadow right)."""
    return Degradations.realistic(cast_shadow=depth, cast_shadow_dx=0.1 * side, cast_shadow_dy=0.2,
                                  cast_shadow_soft=soft, cast_shadow_stretch=stretch, lighting_dir=-side,
                                  self_shade=0.15, **kw)


def _flagged(r, side):
    return any(w.startswith(side + " flank:") or w.startswith("flanks differ") for w in r.warnings)


def test_generator_shadow_darkens_one_side_keeps_hue():
    """The synthetic cast shadow: beside the right flank only, multiplicative (hue and texture
    kept), deeper with ``cast_shadow``; the pile itself unchanged."""
    sc = Scene(angle_left_deg=32, angle_right_deg=32, seed=3)
    plain = dict(cast_shadow=0.0)
    a, _ = render_still(sc, Degradations(**plain))
    b, _ = render_still(sc, Degradations(cast_shadow=0.5, cast_shadow_dx=0.1, cast_shadow_dy=0.2,
                                         cast_shadow_soft=0.02, cast_shadow_stretch=1.4))
    a, b = a.astype(float), b.astype(float)
    H, W = a.shape[:2]
    fy = int(sc.floor_frac * H)
    hp = sc.pile_height_px()
    xr = int(0.5 * W + hp / np.tan(np.radians(32)))  # right toe
    # backdrop just beyond the right toe, a quarter of the pile height up: in the shadow
    box_r = (slice(fy - int(0.3 * hp), fy - int(0.15 * hp)), slice(xr + 5, xr + 40))
    xl = int(0.5 * W - hp / np.tan(np.radians(32)))
    box_l = (slice(fy - int(0.3 * hp), fy - int(0.15 * hp)), slice(xl - 40, xl - 5))
    ratio = b[box_r] / a[box_r]
    assert 0.45 < ratio.mean() < 0.75  # darkened ...
    assert np.abs(ratio.mean((0, 1)) - ratio.mean()).max() < 0.01  # ... equally in every channel
    assert np.abs(b[box_l] / a[box_l] - 1).max() < 0.02  # the lit side: untouched
    apex = (slice(fy - int(0.5 * hp), fy - int(0.4 * hp)), slice(W // 2 - 5, W // 2 + 5))
    assert np.abs(b[apex] - a[apex]).max() < 1.0  # the pile is not in its own shadow


@pytest.fixture(scope="module")
def shadow_videos(tmp_path_factory):
    d = tmp_path_factory.mktemp("shadow")
    specs = {  # name: (scene, degradations, fps, extension)
        "right_hard": (Scene(width=640, height=360, angle_left_deg=34, angle_right_deg=32, rig=True, seed=11),
                       _deg(+1, 0.55, 0.015, 1.4), 30, ".mp4"),
        "left_soft": (Scene(width=640, height=360, angle_left_deg=27, angle_right_deg=29, rig=True, seed=12),
                      _deg(-1, 0.5, 0.06, 1.6), 25, ".avi"),
        "right_soft_portrait": (Scene(width=640, height=360, angle_left_deg=38, angle_right_deg=40, rig=True,
                                      seed=13), _deg(+1, 0.45, 0.09, 1.2, portrait=True), 60, ".mp4"),
    }
    out = {}
    for name, (sc, deg, fps, ext) in specs.items():
        p = str(d / (name + ext))
        out[name] = (p, write_video(p, sc, deg, fps=fps, n_frames=36, onset_frame=6, end_frame=22))
    return out


@pytest.mark.parametrize("name", ["right_hard", "left_soft", "right_soft_portrait"])
def test_shadowed_video_flanks_within_1p5_or_flagged(shadow_videos, name):
    path, t = shadow_videos[name]
    r = measure_video(path)
    assert r.shadow_check.startswith("applied")  # a shadow was found and removed
    for side in ("left", "right"):
        err = getattr(r, f"repose_angle_{side}_deg") - t[f"repose_angle_{side}_deg"]
        assert abs(err) <= 1.5 or _flagged(r, side), (side, err, r.warnings)
    if r.warnings:
        assert abs(r.repose_angle_deg - t["repose_angle_deg"]) <= 2 * r.repose_angle_uncertainty_deg


def test_without_shadow_removal_the_shadow_bends_a_flank(shadow_videos):
    """The shadow matters: the previous segmentation reads the shadowed flank > 3 deg too
    flat; with the removal the same clip is within 1.5 deg; the flank checks flag the bent
    flank even without the removal."""
    path, t = shadow_videos["right_hard"]
    r0 = measure_video(path, shadows=False)
    err0 = r0.repose_angle_right_deg - t["repose_angle_right_deg"]
    assert err0 < -3.0
    assert r0.shadow_check == "off"
    assert _flagged(r0, "right") and r0.repose_angle_uncertainty_deg >= 0.5 * abs(err0) - 0.5
    r = measure_video(path)
    assert abs(r.repose_angle_right_deg - t["repose_angle_right_deg"]) <= 1.5


def test_json_and_audit_carry_the_warnings(shadow_videos, tmp_path):
    path, _ = shadow_videos["right_hard"]
    r = measure_video(path, shadows=False)
    out = write_audit(r, str(tmp_path), "bent")
    d = json.loads(open(out["json"]).read())
    assert d["warnings"] == r.warnings and len(d["warnings"]) >= 1
    assert set(d["flank_checks"]) == {"left", "right"}
    import cv2
    img = cv2.imread(out["audit_png"])
    red = (img[..., 2] > 200) & (img[..., 1] < 40) & (img[..., 0] < 40)
    assert red.sum() > 200  # the flagged flank line and the warning text are drawn in red


def test_clean_still_has_no_warnings_and_shadow_check_reports():
    img, t = render_still(Scene(angle_left_deg=30, angle_right_deg=32, seed=5))
    r = measure_image(img)
    assert r.warnings == []
    assert r.shadow_check.startswith("no shadow found")
    assert r.flank_checks["left"]["edge_contrast"] > 0.7 and r.flank_checks["right"]["edge_contrast"] > 0.7
    assert r.repose_angle_uncertainty_deg < 0.5


def test_widen_uncertainty_rules():
    ok = {"edge_contrast": 1.0, "grain_score_inside": 1.0, "grain_score_outside": 0.0}
    checks = {"left": ok, "right": ok}
    u, w, f = widen_uncertainty(0.1, 33.0, 31.0, checks)
    assert (u, w, f) == (0.1, [], [])
    u, w, f = widen_uncertainty(0.1, 33.3, 21.1, checks)  # the example
    assert u == pytest.approx(0.5 * (33.3 - 21.1)) and "flanks differ" in w[0] and f == []
    weak = {"edge_contrast": 0.2, "grain_score_inside": 0.3, "grain_score_outside": 0.1}
    u, w, f = widen_uncertainty(0.1, 33.0, 32.0, {"left": ok, "right": weak})
    assert f == ["right"] and u == pytest.approx(np.hypot(0.1, FLAGGED_FLANK_DEG))
    assert "weak edge" in w[0] and "shadow" in w[0]
    # a faint brightness step with a clear texture/hue step is a grain edge (against a deep shadow)
    faint = {"edge_contrast": 0.3, "grain_score_inside": 0.9, "grain_score_outside": 0.1}
    assert widen_uncertainty(0.1, 33.0, 32.0, {"left": ok, "right": faint})[2] == []
    nocue = {"edge_contrast": 0.3, "grain_score_inside": None, "grain_score_outside": None}
    assert widen_uncertainty(0.1, 33.0, 32.0, {"left": ok, "right": nocue})[2] == ["right"]


@pytest.mark.slow
@pytest.mark.parametrize("i", range(8))
def test_study_clips_within_1p5_or_flagged(tmp_path, i):
    """The first 8 clips of studies/vision_accuracy/shadow_study.py (960x540 / 540x960)."""
    import os
    import sys
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "studies", "vision_accuracy"))
    from shadow_study import clips
    name, sc, deg, fps, ext = clips()[i]
    p = str(tmp_path / (name + ext))
    t = write_video(p, sc, deg, fps=fps, n_frames=48, onset_frame=8, end_frame=30)
    r = measure_video(p)
    for side in ("left", "right"):
        err = getattr(r, f"repose_angle_{side}_deg") - t[f"repose_angle_{side}_deg"]
        assert abs(err) <= 1.5 or _flagged(r, side), (name, side, err)


def test_median_frames_equals_numpy_median():
    from calib.vision.measure import _median_frames
    rng = np.random.default_rng(4)
    for n in (5, 4):
        f = [rng.integers(0, 256, (6, 7, 3), dtype=np.uint8) for _ in range(n)]
        assert np.array_equal(_median_frames(f), np.median(np.stack(f), 0).astype(np.float32))


def test_evenly_lit_rendered_film_keeps_its_grains():
    """The demo film (our own renderer, even light, no cast shadow): a shadow removal that would
    tear grains off one flank (it left them 76 deg apart) is undone, and the angle stays within
    1.5 deg of the DEM pile's own geometric angle (videos/hopper_truth.json)."""
    import json
    import os

    from calib import measure_video

    here = os.path.join(os.path.dirname(__file__), "..", "videos")
    truth = json.load(open(os.path.join(here, "hopper_truth.json")))["dem"]
    r = measure_video(os.path.join(here, "hopper.mp4"))
    assert abs(r.repose_angle_deg - truth["repose_angle_deg"]) < 1.5
    assert abs(r.repose_angle_left_deg - r.repose_angle_right_deg) < 8.0
    assert not str(r.shadow_check).startswith("applied")


@pytest.mark.parametrize("i", [1, 2, 3, 6])
def test_thin_tip_is_not_removed_as_shadow(i):
    """Dark grains under JPEG q60: the codec's blocks erase the texture of the thin tip and the
    cue scores it as shadow; a cast shadow lies below the apex of the pile that casts it, so
    the tip is given back (spare_tip) and the pile height in metres stays within 2 % (these four
    stills read 4.7-6.9 % low without it, 0.95 % at most before the shadow stage existed)."""
    angles = [20, 25, 30, 35, 40, 45, 50]
    a, b = angles[i], angles[(i + 3) % len(angles)]
    img, t = render_still(Scene(angle_left_deg=a, angle_right_deg=b, material="dark", rig=True, seed=100 + i),
                          Degradations(jpeg_quality=60))
    r = measure_image(img, perspective=True, object_width_m=t["hopper_rim_width_m"])
    true_h = t["pile_height_px"] / t["px_per_m"]
    assert abs(r.pile_height_m / true_h - 1) < 0.02
    assert abs(r.repose_angle_left_deg - a) < 1.5 and abs(r.repose_angle_right_deg - b) < 1.5

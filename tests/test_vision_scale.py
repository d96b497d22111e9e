"""Scale from a known object width: the hopper's top rim (``--object-width-m``).

The synthetic hopper is drawn with exact area coverage (``synthetic._fill_exact``),
so its rim is exactly ``truth["hopper_rim_width_px"]`` wide; the truth's
``px_per_m`` is the scene's.  The pile's height in metres is checked too, since
pile and rim must be measured in the same (perspective-corrected) frame.
"""

import cv2
import pytest

from calib import ScaleNotFoundError, measure_image, measure_video
from calib.cli import main
from calib.vision.synthetic import Degradations, Scene, render_still, write_video

CASES = {  # name: (degradations, material)
    "clean": (Degradations(), "dark"),
    "tilt_lighting_shadow": (Degradations(tilt_deg=3.0, lighting=0.35, shadow=0.3), "light"),
    "combined": (Degradations.realistic(), "light"),
    "combined_portrait": (Degradations.realistic(portrait=True), "dark"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_rim_scale_within_2_percent(name):
    deg, material = CASES[name]
    sc = Scene(angle_left_deg=33, angle_right_deg=38, rig=True, material=material, frame_width_m=0.6, seed=9)
    img, t = render_still(sc, deg)
    r = measure_image(img, object_width_m=t["hopper_rim_width_m"])
    assert r.scale_source == "hopper_rim"
    assert abs(r.px_per_m / t["px_per_m"] - 1) < 0.02
    h_true_m = t["pile_height_px"] / t["px_per_m"]
    assert abs(r.pile_height_m / h_true_m - 1) < 0.05


def test_rim_scale_apex_off_the_outlet_with_shadow():
    """Asymmetric pile: the apex is ~60 px beside the outlet and a soft shadow band
    crosses the pile's axis; the soft shadow must not be taken for the hopper."""
    sc = Scene(angle_left_deg=20, angle_right_deg=35, rig=True, material="dark", seed=100)
    img, t = render_still(sc, Degradations.realistic(portrait=True, perspective=0.02))
    r = measure_image(img, object_width_m=t["hopper_rim_width_m"])
    assert abs(r.px_per_m / t["px_per_m"] - 1) < 0.02


def test_rim_scale_follows_the_scene():
    """Two scenes of different physical size: the measured scale follows (no fixed value)."""
    out = []
    for fw in (0.5, 1.1):
        img, t = render_still(Scene(width=640, height=360, rig=False, frame_width_m=fw, seed=1))
        r = measure_image(img, object_width_m=t["hopper_rim_width_m"])
        out.append(r.px_per_m)
        assert abs(r.px_per_m / t["px_per_m"] - 1) < 0.02
    assert out[0] / out[1] == pytest.approx(1.1 / 0.5, rel=0.02)
    # the given width sets the scale: a rim declared twice as wide halves px_per_m
    r2 = measure_image(img, object_width_m=2 * t["hopper_rim_width_m"])
    assert r2.px_per_m == pytest.approx(out[1] / 2, rel=1e-3)


def test_rim_scale_on_video(tmp_path):
    p = str(tmp_path / "v.avi")
    t = write_video(p, Scene(width=480, height=270, angle_left_deg=30, angle_right_deg=34, rig=True, seed=4),
                    Degradations(tilt_deg=2.0, noise_sigma=3.0), fps=30, n_frames=30, onset_frame=6, end_frame=18)
    r = measure_video(p, object_width_m=t["hopper_rim_width_m"])
    assert r.scale_source == "hopper_rim"
    assert abs(r.px_per_m / t["px_per_m"] - 1) < 0.02


def test_no_hopper_is_a_clear_error(tmp_path, capsys):
    img, _ = render_still(Scene(hopper=False, angle_left_deg=30, angle_right_deg=30))
    with pytest.raises(ScaleNotFoundError, match="object-width-m"):
        measure_image(img, object_width_m=0.08)
    p = str(tmp_path / "nohopper.png")
    cv2.imwrite(p, img)
    rc = main(["measure", "--image", p, "--object-width-m", "0.08"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--object-width-m" in err[0] and "hopper" in err[0]
    for bad in ("0", "-0.1", "nan"):
        rc = main(["measure", "--image", p, "--object-width-m", bad])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and "invalid --object-width-m" in err[0]


def test_rim_cut_by_the_border_is_a_clear_error():
    img, t = render_still(Scene(rig=False, seed=2))
    top = int(0.06 * img.shape[0]) + 6  # crop through the hopper, below its rim
    with pytest.raises(ScaleNotFoundError, match="object-width-m.*border"):
        measure_image(img[top:].copy(), object_width_m=t["hopper_rim_width_m"])


def test_cli_object_width(tmp_path, capsys):
    import json
    img, t = render_still(Scene(rig=True, seed=3))
    p = str(tmp_path / "pile.png")
    cv2.imwrite(p, img)
    rc = main(["measure", "--image", p, "--object-width-m", str(t["hopper_rim_width_m"]), "--json"])
    d = json.loads(capsys.readouterr().out)
    assert rc == 0 and d["scale_source"] == "hopper_rim"
    assert abs(d["px_per_m"] / t["px_per_m"] - 1) < 0.02

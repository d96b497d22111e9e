"""Every bad input: one-line message on stderr, exit code 2, no traceback."""

import cv2
import numpy as np
import pytest

from calib import MeasurementError, NoPileError, PileCutError, measure_image
from calib.cli import main
from calib.vision.synthetic import Scene, render_still, write_video


def _run(argv, capsys):
    try:
        rc = main(argv)
    except SystemExit as e:
        rc = e.code
    err = capsys.readouterr().err
    return rc, err


def _check(rc, err, word):
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert word in lines[0].lower(), lines[0]


def test_missing_file(capsys, tmp_path):
    _check(*_run(["measure", "--video", str(tmp_path / "nope.mp4")], capsys), "not found")


def test_not_a_video(capsys, tmp_path):
    p = tmp_path / "x.mp4"
    p.write_text("hello, not a video\n" * 50)
    _check(*_run(["measure", "--video", str(p)], capsys), "cannot decode")


def test_not_an_image(capsys, tmp_path):
    p = tmp_path / "x.png"
    p.write_bytes(b"\x00garbage" * 100)
    _check(*_run(["measure", "--image", str(p)], capsys), "not a readable image")


def test_empty_file(capsys, tmp_path):
    p = tmp_path / "e.avi"
    p.write_bytes(b"")
    _check(*_run(["measure", "--video", str(p)], capsys), "empty")


def test_zero_frames(capsys, tmp_path):
    p = str(tmp_path / "z.avi")
    w = cv2.VideoWriter(p, cv2.VideoWriter_fourcc(*"MJPG"), 30, (320, 240))
    w.release()
    rc, err = _run(["measure", "--video", p], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert ("zero frames" in err) or ("no frames" in err)


def test_no_pile(capsys, tmp_path):
    img, _ = render_still(Scene(pile_height_frac=0.0))
    p = str(tmp_path / "nopile.png")
    cv2.imwrite(p, img)
    _check(*_run(["measure", "--image", p], capsys), "no pile")
    with pytest.raises(NoPileError):
        measure_image(img)


def test_pile_cut_by_border(capsys, tmp_path):
    img, _ = render_still(Scene(pile_center_frac=0.12, angle_left_deg=25, angle_right_deg=25))
    p = str(tmp_path / "cut.png")
    cv2.imwrite(p, img)
    _check(*_run(["measure", "--image", p], capsys), "border")
    with pytest.raises(PileCutError):
        measure_image(img)


def test_nothing_flows(capsys, tmp_path):
    p = str(tmp_path / "still.avi")
    write_video(p, Scene(width=480, height=270), n_frames=20, no_flow=True)
    _check(*_run(["measure", "--video", p], capsys), "nothing flows")


def test_scale_required_not_found(capsys, tmp_path):
    img, _ = render_still(Scene())
    p = str(tmp_path / "nomarker.png")
    cv2.imwrite(p, img)
    _check(*_run(["measure", "--image", p, "--marker-size-m", "0.05"], capsys), "scale")
    _check(*_run(["measure", "--image", p, "--require-scale"], capsys), "scale")


def test_usage_error_exit_2(capsys):
    rc, err = _run(["measure"], capsys)
    assert rc == 2 and len(err.strip().splitlines()) <= 2


def test_api_raises_valueerror_subclass():
    assert issubclass(MeasurementError, ValueError)
    with pytest.raises(MeasurementError):
        measure_image(np.zeros((10, 10), np.uint8))

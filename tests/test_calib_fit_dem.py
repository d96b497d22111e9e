"""calib fit with the real DEM hopper trial on the demo video (quick scale)."""
import json
import os

import pytest

from _calib_helpers import REPO, VIDEO, calib

TRUE_CARD = os.path.join(REPO, "videos", "hopper_true_card.json")


def _study(db):
    import optuna
    names = [s.study_name for s in optuna.get_all_study_summaries(f"sqlite:///{db}")]
    return optuna.load_study(study_name=names[0], storage=f"sqlite:///{db}")


def test_demo_video_true_card_trial(tmp_path):
    """One real trial with the demo's true values: the simulated pile is measured by the vision
    pipeline and geometrically, both flow outcomes come out right, the frame and card are written.
    When the first fill jams, up to five fills vote, as in a fit (at this card a quick-scale fill
    of 385 grains jams now and then, and which one does depends on rounding: one fill alone would
    test the rounding).

    The angle of one fill is a realisation, not a measurement of the card: 12 quick-scale fills
    at these values (seeds 0-5, on two engine versions that differ only in rounding, 2026-12-13)
    gave 7.8 +- 2.4 deg (4.7 to 11.5) against the film's 5.07, so a band of +-4 deg around the
    film's value failed 4 of the 12 (on either version, seed 0 passing on one and failing on
    the other). The check here is that both measures see a heap; the accuracy of a
    calibrated card is tested by the fit itself (``test_demo_fit_quick_default_budget``)."""
    db = tmp_path / "c.db"
    r = calib(["fit", "--video", VIDEO, "--no-flow-opening", "0.013", "--scale", "quick", "--trials", "1",
               "--repeats", "1", "--enqueue", TRUE_CARD, "--storage", str(db), "--no-reach-check",
               "--card-out", str(tmp_path / "fitted.json")], tmp_path, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    t = _study(db).trials[0]
    a = t.user_attrs
    truth = json.load(open(os.path.join(REPO, "videos", "hopper_truth.json")))
    for k, v in truth["true_values"].items():
        assert t.params[k] == pytest.approx(v)
    assert a["flowed"] is True and a["noflow_flowed"] is False and a["feasible"]
    assert a["vision_deg"] is not None and a["geometric_deg"] is not None
    # a heap (not a flat layer, not a column) to the camera and to the particle positions
    # (the 12 fills: 4.7-11.5 deg by vision, 3.1-11.5 geometric)
    assert 2.0 < a["vision_deg"] < 20.0 and 2.0 < a["geometric_deg"] < 20.0
    assert a["angle_deg"] == a["vision_deg"]
    assert a["frame"] and any(p.name == a["frame"] for p in tmp_path.rglob("trial_*.png"))
    from dem.io.card import load_card
    card = load_card(str(tmp_path / "fitted.json"))
    assert card.data["provenance"]["calibration"]["video_sha256"]


@pytest.mark.slow
def test_demo_fit_quick_default_budget(tmp_path):
    """The default quick-scale fit meets the video's targets (angle within tolerance, both flow
    outcomes right) within 10 minutes (run with -m slow)."""
    import time
    t0 = time.time()
    db = tmp_path / "c.db"
    r = calib(["fit", "--video", VIDEO, "--no-flow-opening", "0.013", "--scale", "quick", "--storage", str(db),
               "--card-out", str(tmp_path / "fitted.json")], tmp_path, timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    assert time.time() - t0 < 660
    cal = json.load(open(tmp_path / "fitted.json"))["provenance"]["calibration"]
    ach, tg = cal["achieved"], cal["targets"]
    assert ach["flowed"] and ach["no_flow_opening_flowed"] is False
    assert abs(ach["angle_deg"] - tg["repose_deg"]) <= tg["repose_tol_deg"]

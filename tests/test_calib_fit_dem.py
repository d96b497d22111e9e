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
    test the rounding)."""
    db = tmp_path / "c.db"
    r = calib(["fit", "--video", VIDEO, "--no-flow-opening", "0.013", "--scale", "quick", "--trials", "1",
               "--repeats", "1", "--enqueue", TRUE_CARD, "--storage", str(db),
               "--card-out", str(tmp_path / "fitted.json")], tmp_path, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    t = _study(db).trials[0]
    a = t.user_attrs
    truth = json.load(open(os.path.join(REPO, "videos", "hopper_truth.json")))
    for k, v in truth["true_values"].items():
        assert t.params[k] == pytest.approx(v)
    assert a["flowed"] is True and a["noflow_flowed"] is False and a["feasible"]
    assert a["vision_deg"] is not None and a["geometric_deg"] is not None
    # the pile of ~400 grains scatters by about +-2 deg between fills; the target band is +-1.2
    assert abs(a["angle_deg"] - _target(tmp_path)) < 4.0
    assert a["frame"] and any(p.name == a["frame"] for p in tmp_path.rglob("trial_*.png"))
    from dem.card import load_card
    card = load_card(str(tmp_path / "fitted.json"))
    assert card.data["provenance"]["calibration"]["video_sha256"]


def _target(tmp_path):
    card = json.load(open(tmp_path / "fitted.json"))
    return card["provenance"]["calibration"]["targets"]["repose_deg"]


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

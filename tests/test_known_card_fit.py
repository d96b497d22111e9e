"""Slow (on demand, `-m slow`): a paper-scale fit of a film made from a known cohesive card
(studies/known_card_fits, the `mirror` film) reproduces the film and either recovers each
parameter within 20 % or does not claim it identified (about 25 minutes on 2 cores)."""
import json
import os
import subprocess
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STUDY = os.path.join(REPO, "studies", "known_card_fits")


@pytest.mark.slow
def test_known_card_film_is_reproduced_and_parameters_recovered_or_flagged(tmp_path):
    sys.path.insert(0, STUDY)
    from run_study import SEARCHED, failures

    films = os.path.join(STUDY, "films", "mirror")
    card = tmp_path / "fitted.json"
    r = subprocess.run([sys.executable, "-m", "calib.cli", "fit", "--video", os.path.join(films, "hopper.mp4"),
                        "--no-flow-opening", "0.013", "--model", "cohesive", "--scale", "paper",
                        "--card-in", os.path.join(films, "hopper_card_in.json"), "--no-reach-check",
                        "--storage", str(tmp_path / "s.db"), "--study", "mirror", "--card-out", str(card),
                        "--trials", "24", "--timeout", "3000", "--quiet"],
                       cwd=tmp_path, env=dict(os.environ, PYTHONPATH=REPO), capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    cal = json.loads(card.read_text())["provenance"]["calibration"]
    truth = json.load(open(os.path.join(films, "hopper_truth.json")))
    ach, tgt = cal["achieved"], cal["targets"]
    res = {"angle_error_deg": ach["angle_deg"] - tgt["repose_deg"] if ach.get("angle_deg") is not None else None,
           "achieved": ach,
           "discharge_error_pct": 100 * (ach["discharge_s"] / tgt["discharge_s"] - 1) if ach.get("discharge_s") else None,
           "unpinned": cal["not_identified"],
           "params": {p: {"fitted_error_pct": 100 * (cal["fitted"][p] / truth["true_values"][p] - 1),
                          "identified": cal["identified"]["params"].get(p) if cal["identified"]["ok"] else None}
                      for p in SEARCHED}}
    assert failures(res) == []

"""``calib gap`` end to end on a tiny test with a known answer: "measured" runs made by ``dem
anchor`` with the tool's friction raised by 0.5, diagnosed against the card without it; the
report is opened in a real (headless) browser."""
import json
import re
import subprocess
import sys

import pytest

from conftest import chromium
from dem.io.card import load_card

TINY = {"schema_version": 1, "name": "tiny",
        "bin_m": {"length": 0.08, "width": 0.05, "bed_depth": 0.03, "height": 0.06},
        "tool": "single_rod", "orientation_deg": 0.0,
        "motion": {"start_x_m": -0.02, "clearance_m": 0.004, "depth_m": 0.018, "drag_m": 0.035,
                   "insert_speed_m_s": 0.3, "drag_speed_m_s": 0.3, "retract_speed_m_s": 0.3},
        "layers": [{"class": "coarse", "thickness_m": 0.025}]}


def _run(args, cwd, timeout=900):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=timeout, cwd=cwd)


@pytest.fixture(scope="module")
def gap_dir(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gap")
    card = load_card(None).data
    card["classes"] = [c for c in card["classes"] if c["name"] == "coarse"]   # time step of the coarse grains
    card["name"] = "seed-coarse"
    (tmp / "card.json").write_text(json.dumps(card))
    card["tool"]["friction"] += 0.5
    (tmp / "truth.json").write_text(json.dumps(card))
    (tmp / "tiny.json").write_text(json.dumps(TINY))
    shallow = json.loads(json.dumps(TINY))
    shallow["motion"]["depth_m"] = 0.011
    shallow["name"] = "tiny-shallow"
    (tmp / "shallow.json").write_text(json.dumps(shallow))
    for name, spec, seed in (("m1", "tiny.json", 101), ("m2", "tiny.json", 102), ("h1", "shallow.json", 101)):
        r = _run(["dem.cli", "anchor", "--test", spec, "--card", "truth.json", "--seed", str(seed),
                  "--threads", "1", "--no-progress", "--out", name], tmp)
        assert r.returncode == 0, r.stderr[-2000:]
    r = _run(["calib.cli", "gap", "--measured", "m1/forces.csv", "m2/forces.csv", "--test", "tiny.json",
              "--card", "card.json", "--holdout", "h1/forces.csv", "--holdout-test", "shallow.json",
              "--effects", "tool_friction,local_damping", "--sim-seeds", "2", "--no-progress",
              "--out", "out", "--json"], tmp)
    assert r.returncode == 0, r.stderr[-3000:]
    return tmp, json.loads(r.stdout), r


def test_gap_json_has_the_issue_fields_and_finds_the_effect(gap_dir):
    tmp, gap, _ = gap_dir
    assert json.loads((tmp / "out" / "gap.json").read_text()) == gap
    names = {f["name"]: f for f in gap["features"]}
    assert {"peak_insertion_N", "insertion_work_J", "full_depth_insertion_N", "mean_holding_N",
            "holding_buildup_N_per_m", "peak_holding_N", "mean_perpendicular_drag_N",
            "peak_disengagement_N"} <= set(names)
    for f in gap["features"]:
        assert {"name", "phase", "measured", "measured_sd", "simulated", "ratio", "z"} <= set(f)
    assert names["mean_holding_N"]["phase"] == "drag" and names["mean_holding_N"]["ratio"] > 1.2
    ranked = gap["effects"]
    assert [e["rank"] for e in ranked] == [1, 2]
    for e in ranked:
        assert {"name", "rank", "score", "magnitude", "magnitude_unit", "explains"} <= set(e)
    # ~300 grains of 5-10 mm under a 6.5 mm rod scatter by 30-100 % from bed to bed: the contract
    # here is "the true effect first, or flagged indistinguishable with it", never a silent
    # wrong pick (accuracy itself is measured by the selfcheck study)
    tied = [d["effects"][1] for d in gap["indistinguishable"]]
    assert ranked[0]["name"] == "tool_friction" or "tool_friction" in tied, gap["ranking"]["statement"]
    tf = next(e for e in ranked if e["name"] == "tool_friction")
    assert 0.0 < tf["magnitude"] <= 0.5 and "mean_holding_N" in tf["explains"]
    first = gap["shrink"]["first"]
    assert first["effects"] == [ranked[0]["name"]] and -10 < first["fit_gap_closed"] <= 1
    assert "holdout_gap_closed" in first and len(first["holdout"]) >= 5
    assert all(abs(r["z_before"]) < 1e3 for r in first["holdout"])      # sigma floors hold
    assert "pair" in gap["shrink"]
    assert isinstance(gap["indistinguishable"], list)
    det = {d["name"]: d for d in gap["detectability"]}
    assert set(det) == {e["name"] for e in ranked}
    for d in det.values():     # one side each (both effects add to the card's value)
        assert len(d["sides"]) == 1 and d["threshold_chi2"] > 0
        s = d["sides"][0]
        assert d["detectable"] == (s["detectable_from"] is not None)
        assert s["chi2_at_end"] < d["threshold_chi2"] or d["detectable"]
    assert gap["hopper"]["checked"] is False           # no targets, and a tool effect leaves the hopper alone
    assert any("no hopper targets" in w for w in gap["warnings"])
    assert gap["runs"]["count"] >= 9


def test_a_rerun_resumes_from_the_storage(gap_dir):
    tmp, gap, _ = gap_dir
    r = _run(["calib.cli", "gap", "--measured", "m1/forces.csv", "m2/forces.csv", "--test", "tiny.json",
              "--card", "card.json", "--holdout", "h1/forces.csv", "--holdout-test", "shallow.json",
              "--effects", "tool_friction,local_damping", "--sim-seeds", "2", "--no-progress",
              "--out", "out", "--json"], tmp)
    assert r.returncode == 0, r.stderr[-2000:]
    again = json.loads(r.stdout)
    assert again["runs"]["new"] == 0
    assert again["effects"] == gap["effects"] and again["shrink"] == gap["shrink"]


def test_report_opens_in_a_browser(gap_dir):
    tmp, gap, _ = gap_dir
    browser = chromium("gap report browser test")
    page = (tmp / "out" / "index.html").read_text()
    for section in ("Measured and simulated forces", "Residuals", "Ranking", "Fingerprints",
                    "Before and after", "Indistinguishable", "What this test can detect", "Hopper calibration"):
        assert section in page
    for ref in re.findall(r'src="([^"]+)"', page):
        assert "://" not in ref and (tmp / "out" / ref).exists()
    prof = tmp / "chrome-profile"
    cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={prof}",
           "--virtual-time-budget=5000", "--dump-dom", (tmp / "out" / "index.html").as_uri()]
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout
    assert "Gap diagnosis" in dom
    n_img = len(re.findall(r"<img ", page))
    assert n_img == 2 and f'data-images-ok="{n_img}"' in dom and 'data-images-broken="0"' in dom


def test_a_worker_runs_what_the_plan_still_needs(gap_dir):
    from calib.gap.effects import LIBRARY
    from calib.gap.effects.base import RunSetup
    from calib.gap.runs import RunStore
    from dem.io.test_spec import load_test_spec
    tmp, _, _ = gap_dir
    url = f"sqlite:///{tmp / 'out' / 'gap_runs.db'}"
    store = RunStore(url, str(tmp / "out" / "gap_beds"))
    card = json.loads((tmp / "card.json").read_text())
    extra = LIBRARY["tool_friction"].apply(
        RunSetup(card=card, test=load_test_spec(str(tmp / "tiny.json")).data, seed=0), 0.3)
    assert extra.key() not in store.results()
    store.publish([extra])
    r = _run(["calib.cli", "gap", "worker", "--storage", url, "--no-progress"], tmp)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "1 runs simulated" in r.stdout
    assert extra.key() in RunStore(url, str(tmp / "out" / "gap_beds")).results()

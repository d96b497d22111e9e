"""Test specs (``--test``): the issue's keys as written, built-ins equal to --scale, one-line errors."""
import json
import subprocess
import sys

import pytest

from dem.io.card import load_card
from dem.io.test_spec import BUILT_IN, load_test_spec
from dem.io.test_spec import test_spec_from_dict as spec_from
from dem.trials.anchor import paper_config, quick_config
from dem.trials.fill import paper_spec, quick_spec
from dem.trials.replay import anchor_config_for, fill_spec_for

EXAMPLE = {"schema_version": 1,
           "bin_m": {"length": 0.24, "width": 0.12, "bed_depth": 0.055},
           "tool": "three_rod",
           "orientation_deg": 0.0,
           "motion": {"start_x_m": -0.07, "clearance_m": 0.01, "depth_m": 0.04, "drag_m": 0.12,
                      "insert_speed_m_s": 0.1, "drag_speed_m_s": 0.1, "retract_speed_m_s": 0.1}}


def test_the_issue_example_is_accepted_and_maps_to_fill_and_motion():
    spec = spec_from(EXAMPLE)
    card = load_card(None)
    fill = fill_spec_for(spec, card)
    assert (fill.length_m, fill.width_m) == (0.24, 0.12)
    (cls, n), = fill.layers
    # 0.24 x 0.12 x 0.055 m x 0.60 / (4/3 pi E[r^3]), E[r^3] = (2.5^4 - 1) / (4 x 1.5) mm3 (uniform 1-2.5 mm)
    assert cls == "fine" and n == pytest.approx(0.24 * 0.12 * 0.055 * 0.60 / (4 / 3 * 3.14159 * 6.344e-9), rel=0.02)
    cfg = anchor_config_for(spec)
    assert (cfg.start_x_m, cfg.clearance_m, cfg.depth_m, cfg.drag_m) == (-0.07, 0.01, 0.04, 0.12)
    assert spec.tool.name == "three_rod"


def test_tool_as_object_and_as_path(tmp_path):
    tool = json.loads(open("dem/tools/single_rod.json").read())
    spec = spec_from({**EXAMPLE, "tool": tool})
    assert spec.tool.name == tool["name"]
    (tmp_path / "rod.json").write_text(json.dumps(tool))
    (tmp_path / "t.json").write_text(json.dumps({**EXAMPLE, "tool": "rod.json"}))
    assert load_test_spec(str(tmp_path / "t.json")).tool.name == tool["name"]


def test_built_ins_reproduce_the_scales_exactly():
    card = load_card(None)
    assert fill_spec_for(load_test_spec("paper"), card) == paper_spec()
    assert fill_spec_for(load_test_spec("quick"), card) == quick_spec()
    for name, cfg in (("paper", paper_config()), ("quick", quick_config())):
        got = anchor_config_for(load_test_spec(name))
        for k in ("depth_m", "drag_m", "clearance_m", "insert_speed_m_s", "drag_speed_m_s",
                  "retract_speed_m_s", "hold_s", "orientation_deg"):
            assert getattr(got, k) == getattr(cfg, k), (name, k)
        assert got.start_x_m == -0.5 * cfg.drag_m     # --scale's default start
    assert set(BUILT_IN) == {"paper", "quick", "micro", "micro_wide"}


@pytest.mark.parametrize("change, message", [
    (lambda d: d["motion"].pop("depth_m"), "motion.depth_m is missing"),
    (lambda d: d["motion"].update(depth_m=0.06), r"motion.depth_m must be in \(0, 0.055\]"),
    (lambda d: d["bin_m"].update(colour=1), "bin_m.colour is not a known field"),
    (lambda d: d.update(orientation_deg=60), r"orientation_deg must be in \[-45, 45\]"),
    (lambda d: d["motion"].update(drag_m=0.2), "motion.drag_m .* must end at least 1 cm inside"),
    (lambda d: d.update(tool={"schema_version": 1}), "test spec field tool is not a valid tool spec"),
    (lambda d: d.update(layers=[{"class": "fine"}]), r"layers\[0\] must hold 'class' and exactly one"),
    (lambda d: d["motion"].update(drag_speed_m_s=0), "motion.drag_speed_m_s must be in"),
])
def test_bad_fields_are_named(change, message):
    d = json.loads(json.dumps(EXAMPLE))
    change(d)
    with pytest.raises(ValueError, match="test spec field " + message if "test spec" not in message else message):
        spec_from(d)


def test_cli_refuses_bad_test_spec_in_one_line(tmp_path):
    d = json.loads(json.dumps(EXAMPLE))
    d["motion"]["depth_m"] = -1
    (tmp_path / "bad.json").write_text(json.dumps(d))
    for cmd in (["fill", "--test", str(tmp_path / "bad.json"), "--out", str(tmp_path / "b.npz")],
                ["anchor", "--test", "quick", "--tool", "plate", "--out", str(tmp_path / "a")]):
        r = subprocess.run([sys.executable, "-m", "dem.cli", *cmd], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "motion.depth_m" in subprocess.run(
        [sys.executable, "-m", "dem.cli", "fill", "--test", str(tmp_path / "bad.json"), "--out",
         str(tmp_path / "b.npz")], capture_output=True, text=True, timeout=120).stderr

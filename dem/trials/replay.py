"""Replay a test spec (:mod:`dem.io.test_spec`): the fill that makes its bed and the anchor
motion that follows its path."""
from __future__ import annotations

from dem.io.test_spec import TestSpec
from dem.trials.anchor import AnchorConfig
from dem.trials.fill import FillSpec, paper_spec, quick_spec


def fill_spec_for(test: TestSpec, card) -> FillSpec:
    """The :class:`FillSpec` that makes ``test``'s bed with ``card`` (the built-in ``paper`` and
    ``quick`` give exactly ``--scale paper`` / ``--scale quick``'s fill)."""
    if test.is_built_in and test.name in ("paper", "quick"):
        return paper_spec() if test.name == "paper" else quick_spec()
    return FillSpec(length_m=test.bin["length"], width_m=test.bin["width"],
                    height_m=test.height_m, layers=test.layers(card), scale=f"test:{test.name}")


def anchor_config_for(test: TestSpec, **overrides) -> AnchorConfig:
    """The :class:`AnchorConfig` of ``test``'s motion; ``clearance_m`` (the tool's lowest
    point above the surface) becomes the reference point's height."""
    m = test.motion
    lift = -min(test.tool.lowest_z, 0.0)   # reference point above the tool's lowest point
    kw = dict(depth_m=m["depth_m"], drag_m=m["drag_m"], clearance_m=m["clearance_m"] + lift,
              insert_speed_m_s=m["insert_speed_m_s"], drag_speed_m_s=m["drag_speed_m_s"],
              retract_speed_m_s=m["retract_speed_m_s"], hold_s=m.get("hold_s", 0.02),
              orientation_deg=test.data["orientation_deg"], start_x_m=m["start_x_m"])
    kw.update(overrides)
    return AnchorConfig(**kw)

"""Test specs: the geometry and motion of one anchor test, so a simulation replays it.

Schema (version 1; SI units in every key name; unknown keys are refused)::

    {"schema_version": 1,
     "name": str (optional),
     "bin_m": {"length": L, "width": W, "bed_depth": D,
               "height": H (optional, default max(D + 0.045, 1.2 D))},
     "tool": <tool spec object as in dem/tools/*.json> | "path/to/tool.json" | "three_rod" | ...,
     "orientation_deg": float in [-45, 45] (rotation about +y; + tilts the top towards +x),
     "motion": {"start_x_m", "clearance_m", "depth_m", "drag_m",
                "insert_speed_m_s", "drag_speed_m_s", "retract_speed_m_s",
                "hold_s" (optional, default 0.02)},
     "layers": [{"class": card class name, "count": int} | {"class": ..., "thickness_m": t}, ...]
               (optional, from the bottom; default: one layer of the card's first class
               filling the bed depth)}

Coordinates: x along the drag, z up, origin at the bin's centre on its floor. ``start_x_m`` is the
tool reference point's x at the start; ``clearance_m`` the height of the tool's lowest point above
the mean bed surface at the start (the built-in tools have their reference point at the tip, so
it is also the reference point's height); ``depth_m`` how far the reference point goes below the
mean surface. A layer given by ``thickness_m`` gets ``thickness x L x W x 0.60 / mean grain
volume`` particles of its class (0.60: the solid fraction of a settled random packing; the fill
reports the surface it reached). The bed itself is made by ``dem fill`` (layers settled one after
another, as the seed's bin); :mod:`dem.trials.replay` turns a spec into the fill and the motion.

Built-in specs: ``paper`` (the seed's bin and motion: 50 x 25 cm, 4 layers, insert 5 cm, drag
20 cm), ``quick`` (a 16 x 8 cm section with a tenth of the particles per area, 3 cm, 8 cm at
0.2 m/s), ``micro`` (a 12 x 8 cm bin of about 940 coarse grains (2.5-5 mm radii) ~5.5 cm
deep; 3 cm, 6 cm at 0.2 m/s; fast tests) and ``micro_wide`` (the same 12 cm wide, ~1,400
grains: 3.2 cm between the outer rods and the side walls instead of 1.2; the gap diagnosis'
self-check). ``paper`` and ``quick`` reproduce the fills and
motions of ``--scale paper`` and ``--scale quick`` exactly.
"""
from __future__ import annotations

import copy
import json
import math
import os
from dataclasses import dataclass

import numpy as np

from dem.io.tool_spec import ToolSpec, load_tool_spec, spec_from_dict

SOLID_FRACTION = 0.60
_TOP = {"schema_version", "bin_m", "tool", "orientation_deg", "motion"}
_TOP_OPT = {"name", "layers"}
_BIN = {"length", "width", "bed_depth"}
_BIN_OPT = {"height"}
_MOTION = {"start_x_m", "clearance_m", "depth_m", "drag_m", "insert_speed_m_s",
           "drag_speed_m_s", "retract_speed_m_s"}
_MOTION_OPT = {"hold_s"}

BUILT_IN = {
    "paper": {"schema_version": 1, "name": "paper",
              "bin_m": {"length": 0.50, "width": 0.25, "bed_depth": 0.099, "height": 0.10},
              "tool": "three_rod", "orientation_deg": 0.0,
              "motion": {"start_x_m": -0.10, "clearance_m": 0.005, "depth_m": 0.05, "drag_m": 0.20,
                         "insert_speed_m_s": 0.11, "drag_speed_m_s": 0.10,
                         "retract_speed_m_s": 0.11},
              "layers": [{"class": "coarse", "count": 10000}, {"class": "coarse", "count": 10000},
                         {"class": "fine", "count": 40000}, {"class": "fine", "count": 40000}]},
    "quick": {"schema_version": 1, "name": "quick",
              "bin_m": {"length": 0.16, "width": 0.08, "bed_depth": 0.046, "height": 0.10},
              "tool": "three_rod", "orientation_deg": 0.0,
              "motion": {"start_x_m": -0.04, "clearance_m": 0.005, "depth_m": 0.03, "drag_m": 0.08,
                         "insert_speed_m_s": 0.2, "drag_speed_m_s": 0.2, "retract_speed_m_s": 0.2},
              "layers": [{"class": "coarse", "count": 500}, {"class": "coarse", "count": 500},
                         {"class": "fine", "count": 2000}, {"class": "fine", "count": 2000}]},
    "micro": {"schema_version": 1, "name": "micro",
              "bin_m": {"length": 0.12, "width": 0.08, "bed_depth": 0.05, "height": 0.08},
              "tool": "three_rod", "orientation_deg": 0.0,
              "motion": {"start_x_m": -0.035, "clearance_m": 0.005, "depth_m": 0.03, "drag_m": 0.06,
                         "insert_speed_m_s": 0.2, "drag_speed_m_s": 0.2, "retract_speed_m_s": 0.2},
              "layers": [{"class": "coarse", "thickness_m": 0.04}]},
}
BUILT_IN["micro_wide"] = {**copy.deepcopy(BUILT_IN["micro"]), "name": "micro_wide"}
BUILT_IN["micro_wide"]["bin_m"]["width"] = 0.12


def _err(where: str, msg: str) -> ValueError:
    return ValueError(f"test spec field {where} {msg}")


def _keys(where: str, d, required: set, optional: set = frozenset()) -> None:
    if not isinstance(d, dict):
        raise _err(where, "must be an object")
    unknown = sorted(set(d) - required - optional)
    if unknown:
        raise _err(f"{where}.{unknown[0]}" if where else unknown[0], "is not a known field")
    missing = sorted(required - set(d))
    if missing:
        raise _err(f"{where}.{missing[0]}" if where else missing[0], "is missing")


def _number(where: str, v, lo: float = -math.inf, hi: float = math.inf, lo_open=False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _err(where, f"must be a finite number, got {v!r}")
    if v < lo or v > hi or (lo_open and v == lo):
        lo_s = "(" if lo_open else "["
        raise _err(where, f"must be in {lo_s}{lo:g}, {hi:g}], got {v!r}")
    return float(v)


@dataclass
class TestSpec:
    """A validated test spec; ``data`` is the JSON object as given (tool resolved to an object)."""

    name: str
    data: dict
    tool: ToolSpec

    __test__ = False   # not a pytest test class

    @property
    def bin(self) -> dict:
        return self.data["bin_m"]

    @property
    def motion(self) -> dict:
        return self.data["motion"]

    @property
    def height_m(self) -> float:
        b = self.bin
        return float(b.get("height", max(b["bed_depth"] + 0.045, 1.2 * b["bed_depth"])))

    def layers(self, card) -> list:
        """[(class name, count)] from the bottom, for ``dem.trials.fill.FillSpec``."""
        spec = self.data.get("layers") or [{"class": card.classes[0].name,
                                             "thickness_m": self.bin["bed_depth"]}]
        out = []
        for k, layer in enumerate(spec):
            pclass = card.particle_class(layer["class"])
            if "count" in layer:
                out.append((layer["class"], int(layer["count"])))
                continue
            r = pclass.radius.sample(20000, np.random.default_rng(12345))
            mean_volume = float(np.mean(4.0 / 3.0 * math.pi * r ** 3))
            n = layer["thickness_m"] * self.bin["length"] * self.bin["width"] * SOLID_FRACTION / mean_volume
            out.append((layer["class"], max(1, int(round(n)))))
        return out

    @property
    def is_built_in(self) -> bool:
        """True for an unchanged built-in spec (``paper`` and ``quick`` then reproduce --scale)."""
        return self.name in BUILT_IN and self.data == _resolved(BUILT_IN[self.name])

    def with_tool(self, tool_dict: dict) -> "TestSpec":
        d = copy.deepcopy(self.data)
        d["tool"] = tool_dict
        return test_spec_from_dict(d)

    def with_motion(self, **motion) -> "TestSpec":
        d = copy.deepcopy(self.data)
        d["motion"].update(motion)
        d["name"] = f"{self.name}-" + "-".join(f"{k}{v:g}" for k, v in sorted(motion.items()))
        return test_spec_from_dict(d)

    def to_json(self) -> str:
        return json.dumps(self.data, sort_keys=True)


def _resolved(d: dict, base_dir: str = ".") -> dict:
    """``d`` with its tool given as an object (a name or path is loaded)."""
    d = copy.deepcopy(d)
    tool = d.get("tool")
    if isinstance(tool, str):
        d["tool"] = copy.deepcopy(load_tool_spec(tool if os.path.isabs(tool) or not os.path.exists(
            os.path.join(base_dir, tool)) else os.path.join(base_dir, tool)).data)
    d.setdefault("name", "test")
    return d


def test_spec_from_dict(d: dict, base_dir: str = ".") -> TestSpec:
    """Validate a test spec object; ``ValueError`` naming the first bad field."""
    _keys("", d, _TOP, _TOP_OPT)
    if d["schema_version"] != 1:
        raise _err("schema_version", f"must be 1, got {d['schema_version']!r}")
    d = _resolved(d, base_dir)
    if not isinstance(d["name"], str) or not d["name"]:
        raise _err("name", f"must be a non-empty string, got {d['name']!r}")
    _keys("bin_m", d["bin_m"], _BIN, _BIN_OPT)
    for k in ("length", "width"):
        _number(f"bin_m.{k}", d["bin_m"][k], 0.01, 5.0)
    depth = _number("bin_m.bed_depth", d["bin_m"]["bed_depth"], 0.005, 2.0)
    if "height" in d["bin_m"]:
        _number("bin_m.height", d["bin_m"]["height"], depth, 5.0)
    if not isinstance(d["tool"], dict):
        raise _err("tool", "must be a tool spec object, a path to one or a built-in name")
    try:
        tool = spec_from_dict(d["tool"], base_dir)
    except ValueError as exc:
        raise _err("tool", f"is not a valid tool spec ({exc})") from None
    _number("orientation_deg", d["orientation_deg"], -45.0, 45.0)
    _keys("motion", d["motion"], _MOTION, _MOTION_OPT)
    m = d["motion"]
    half = 0.5 * d["bin_m"]["length"]
    _number("motion.start_x_m", m["start_x_m"], -half, half)
    _number("motion.clearance_m", m["clearance_m"], 0.0, 1.0)
    _number("motion.depth_m", m["depth_m"], 0.0, depth, lo_open=True)
    _number("motion.drag_m", m["drag_m"], 0.0, 2 * half, lo_open=True)
    for k in ("insert_speed_m_s", "drag_speed_m_s", "retract_speed_m_s"):
        _number(f"motion.{k}", m[k], 0.0, 10.0, lo_open=True)
    if "hold_s" in m:
        _number("motion.hold_s", m["hold_s"], 0.0, 10.0)
    if m["start_x_m"] - 0.01 < -half or m["start_x_m"] + m["drag_m"] + 0.01 > half:
        raise _err("motion.drag_m", f"= {m['drag_m']} m from start_x_m = {m['start_x_m']} m "
                   f"must end at least 1 cm inside the {d['bin_m']['length']} m long bin")
    layers = d.get("layers")
    if layers is not None:
        if not isinstance(layers, list) or not layers:
            raise _err("layers", "must be a non-empty list")
        for k, layer in enumerate(layers):
            amount = {"count", "thickness_m"} & set(layer) if isinstance(layer, dict) else set()
            if len(amount) != 1:
                raise _err(f"layers[{k}]", "must hold 'class' and exactly one of 'count', 'thickness_m'")
            _keys(f"layers[{k}]", layer, {"class"} | amount)
            if not isinstance(layer["class"], str):
                raise _err(f"layers[{k}].class", "must be a card class name")
            if "count" in layer and (isinstance(layer["count"], bool) or not isinstance(layer["count"], int)
                                     or layer["count"] < 1):
                raise _err(f"layers[{k}].count", f"must be an integer >= 1, got {layer['count']!r}")
            if "thickness_m" in layer:
                _number(f"layers[{k}].thickness_m", layer["thickness_m"], 0.0, 5.0, lo_open=True)
    return TestSpec(d["name"], d, tool)


def load_test_spec(path_or_name: str) -> TestSpec:
    """A test spec file or a built-in name (``paper``, ``quick``, ``micro``)."""
    if path_or_name in BUILT_IN and not os.path.exists(path_or_name):
        return test_spec_from_dict(BUILT_IN[path_or_name])
    if not os.path.isfile(path_or_name):
        raise ValueError(f"--test {path_or_name!r} is neither a file nor a built-in test spec "
                         f"({', '.join(sorted(BUILT_IN))})")
    try:
        with open(path_or_name) as fh:
            d = json.load(fh)
    except json.JSONDecodeError as exc:
        raise ValueError(f"--test {path_or_name!r} is not valid JSON ({exc.msg}, line {exc.lineno})") from None
    if isinstance(d, dict) and "name" not in d:
        d["name"] = os.path.splitext(os.path.basename(path_or_name))[0]
    return test_spec_from_dict(d, os.path.dirname(os.path.abspath(path_or_name)))


def check_card_classes(spec: TestSpec, card) -> None:
    """ValueError when a layer names a class the card does not have."""
    for k, layer in enumerate(spec.data.get("layers") or []):
        names = [c.name for c in card.classes]
        if layer["class"] not in names:
            raise _err(f"layers[{k}].class", f"{layer['class']!r} is not a class of card "
                       f"{card.name!r} ({', '.join(names)})")

"""Tool specifications: a small JSON file describing a rigid tool (SI units in the key names).

Schema (version 1)::

    {"schema_version": 1, "name": str, "description": str (optional),
     "reference_point_m": [x, y, z],            # design-frame point that becomes the body origin
     "arrangement": {"kind": "single"}
                  | {"kind": "row", "count": int >= 1, "spacing_m": float > 0,
                     "direction": [dx, dy, dz]},  # copies of all primitives, centred on the origin
     "primitives": [
        {"type": "cylinder", "base_m": [..], "axis": [..], "length_m": L, "diameter_m": D,
         "caps": "flat" | "round"},   # round: hemispherical ends inside the same overall length
        {"type": "box", "centre_m": [..], "half_extents_m": [..]},
        {"type": "stl", "path": str (relative to the spec file), "scale": float (optional, m per unit)}
     ]}

A path ending in ``.stl`` is accepted as a tool on its own: one mesh, reference point = the
centre of its bounding box in x, y and its lowest z. Every error raises ``ValueError`` naming the
field, e.g. ``tool spec field primitives[0].diameter_m must be a number > 0``.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass

import numpy as np

from dem.engine import geometry as geo
from dem.engine.stl import read_stl

TOOLS_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tools")
_TOP = {"schema_version", "name", "reference_point_m", "arrangement", "primitives"}
_TOP_OPT = {"description"}
_PRIM = {"cylinder": ({"type", "base_m", "axis", "length_m", "diameter_m"}, {"caps"}),
         "box": ({"type", "centre_m", "half_extents_m"}, set()),
         "stl": ({"type", "path"}, {"scale"})}


def _err(where, msg):
    return ValueError(f"tool spec field {where} {msg}")


def _keys(where, d, required, optional=frozenset()):
    if not isinstance(d, dict):
        raise _err(where, "must be an object")
    unknown = sorted(set(d) - set(required) - set(optional))
    if unknown:
        raise _err(f"{where}.{unknown[0]}" if where else unknown[0], "is not a known field")
    missing = sorted(set(required) - set(d))
    if missing:
        raise _err(f"{where}.{missing[0]}" if where else missing[0], "is missing")


def _num(where, v, positive=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _err(where, f"must be a finite number, got {v!r}")
    if positive and v <= 0:
        raise _err(where, f"must be a number > 0, got {v!r}")
    return float(v)


def _vec(where, v, nonzero=False):
    if not isinstance(v, (list, tuple)) or len(v) != 3:
        raise _err(where, f"must be a list of 3 numbers, got {v!r}")
    a = np.array([_num(f"{where}[{i}]", x) for i, x in enumerate(v)])
    if nonzero and not np.linalg.norm(a) > 0:
        raise _err(where, "must be a non-zero vector")
    return a


@dataclass
class ToolSpec:
    """Validated tool: ``parts`` = list of (ptype, rows (k, PARAM_WIDTH), is_mesh) in the body
    frame (origin = reference point)."""

    name: str
    data: dict
    parts: list

    @property
    def lowest_z(self) -> float:
        return float(min(geo.primitive_aabb(int(pt), r)[2] for pt, rows, _ in self.parts for r in rows))

    def install(self, sim, tool, material: int) -> None:
        for ptype, rows, mesh in self.parts:
            sim.add_tool_primitive(tool, ptype, rows, material, mesh=mesh)


def _primitive(where, p, base_dir):
    kind = p.get("type") if isinstance(p, dict) else None
    if kind not in _PRIM:
        raise _err(f"{where}.type", f"must be one of {sorted(_PRIM)}, got {kind!r}")
    req, opt = _PRIM[kind]
    _keys(where, p, req, opt)
    if kind == "cylinder":
        base = _vec(f"{where}.base_m", p["base_m"])
        axis = _vec(f"{where}.axis", p["axis"], nonzero=True)
        axis = axis / np.linalg.norm(axis)
        L = _num(f"{where}.length_m", p["length_m"], True)
        R = 0.5 * _num(f"{where}.diameter_m", p["diameter_m"], True)
        caps = p.get("caps", "flat")
        if caps not in ("flat", "round"):
            raise _err(f"{where}.caps", f"must be 'flat' or 'round', got {caps!r}")
        if caps == "round":
            if L < 2 * R:
                raise _err(f"{where}.length_m", f"must be >= diameter_m ({2 * R} m) with round caps")
            return geo.CYLINDER, geo.cylinder_row(base + R * axis, axis, L - 2 * R, R, "round")[None], False
        return geo.CYLINDER, geo.cylinder_row(base, axis, L, R, "flat")[None], False
    if kind == "box":
        c = _vec(f"{where}.centre_m", p["centre_m"])
        h = _vec(f"{where}.half_extents_m", p["half_extents_m"])
        if not np.all(h > 0):
            raise _err(f"{where}.half_extents_m", f"must all be > 0 m, got {h.tolist()}")
        return geo.BOX, geo.box_row(c, h)[None], False
    path = p["path"]
    if not isinstance(path, str) or not path:
        raise _err(f"{where}.path", "must be a non-empty string")
    full = path if os.path.isabs(path) else os.path.join(base_dir, path)
    scale = _num(f"{where}.scale", p.get("scale", 1.0), True)
    try:
        tris = read_stl(full, scale)
    except (OSError, ValueError) as exc:
        raise _err(f"{where}.path", f"could not be read as STL ({exc})") from None
    return geo.TRIANGLE, geo.triangle_rows(tris), True


def _shift(ptype, rows, d):
    out = rows.copy()
    if ptype == geo.TRIANGLE:
        for k in range(3):
            out[:, 3 * k:3 * k + 3] += d
    else:  # cylinder base, box centre
        out[:, 0:3] += d
    return out


def spec_from_dict(d: dict, base_dir: str = ".") -> ToolSpec:
    _keys("", d, _TOP, _TOP_OPT)
    if d["schema_version"] != 1:
        raise _err("schema_version", f"must be 1, got {d['schema_version']!r}")
    if not isinstance(d["name"], str) or not d["name"].isidentifier():
        raise _err("name", f"must be an identifier-like string, got {d['name']!r}")
    ref = _vec("reference_point_m", d["reference_point_m"])
    arr = d["arrangement"]
    kind = arr.get("kind") if isinstance(arr, dict) else None
    if kind == "single":
        _keys("arrangement", arr, {"kind"})
        offsets = [np.zeros(3)]
    elif kind == "row":
        _keys("arrangement", arr, {"kind", "count", "spacing_m", "direction"})
        n = arr["count"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise _err("arrangement.count", f"must be an integer >= 1, got {n!r}")
        s = _num("arrangement.spacing_m", arr["spacing_m"], True)
        u = _vec("arrangement.direction", arr["direction"], nonzero=True)
        u = u / np.linalg.norm(u)
        offsets = [(i - 0.5 * (n - 1)) * s * u for i in range(n)]
    else:
        raise _err("arrangement.kind", f"must be 'single' or 'row', got {kind!r}")
    prims = d["primitives"]
    if not isinstance(prims, list) or not prims:
        raise _err("primitives", "must be a non-empty list")
    parts = []
    for k, p in enumerate(prims):
        ptype, rows, mesh = _primitive(f"primitives[{k}]", p, base_dir)
        for off in offsets:
            parts.append((ptype, _shift(ptype, rows, off - ref), mesh))
    return ToolSpec(d["name"], d, parts)


def load_tool_spec(path_or_name: str) -> ToolSpec:
    """A spec file, a built-in name (``three_rod``, ``single_rod``, ``plate``) or an STL path."""
    path = path_or_name
    if not os.path.exists(path) and os.path.exists(os.path.join(TOOLS_DIR, f"{path}.json")):
        path = os.path.join(TOOLS_DIR, f"{path}.json")
    if not os.path.exists(path):
        raise ValueError(f"tool spec {path_or_name!r} does not exist (a JSON spec, an STL file or "
                         f"one of {sorted(f[:-5] for f in os.listdir(TOOLS_DIR) if f.endswith('.json'))})")
    if path.lower().endswith(".stl"):
        try:
            tris = read_stl(path)
        except (OSError, ValueError) as exc:
            raise ValueError(f"tool STL {path!r} could not be read ({exc})") from None
        pts = tris.reshape(-1, 3)
        ref = [0.5 * (pts[:, 0].min() + pts[:, 0].max()), 0.5 * (pts[:, 1].min() + pts[:, 1].max()),
               pts[:, 2].min()]
        d = {"schema_version": 1, "name": os.path.splitext(os.path.basename(path))[0].replace("-", "_")
             .replace(".", "_") or "stl_tool", "reference_point_m": [float(v) for v in ref],
             "arrangement": {"kind": "single"},
             "primitives": [{"type": "stl", "path": os.path.abspath(path)}]}
        if not d["name"].isidentifier():
            d["name"] = "stl_tool"
        return spec_from_dict(d)
    try:
        with open(path) as fh:
            d = json.load(fh)
    except json.JSONDecodeError as exc:
        raise ValueError(f"tool spec {path!r} is not valid JSON ({exc.msg}, line {exc.lineno})") from None
    return spec_from_dict(d, os.path.dirname(os.path.abspath(path)))

"""Calibration targets: what the simulated hopper test must reproduce.

A :class:`TargetSet` holds

* ``repose_deg``: the angle of repose (deg) of the pile left by the discharge at ``opening_m``,
  with a tolerance ``repose_tol_deg``;
* ``opening_m``: the outlet at which the material flowed (a constraint, not a score);
* ``no_flow_opening_m``: optionally an outlet at which it did *not* flow (a constraint);
* ``discharge_s``: optionally the discharge duration (s) with ``discharge_tol_s``;
* ``mean_rate_kg_s``: optionally the mean discharge rate (kg/s, the weighed charge over the
  film's duration, :mod:`calib.fit.charge`) with ``mean_rate_tol_kg_s``; it replaces the
  duration as a target (a trial's charge differs from the user's).

Each tolerance is ``hypot(base, measurement uncertainty)``: the video measurement's own
uncertainty widens the band a simulated trial has to hit.

Sources: a video (through :func:`calib.measure_video`, i.e. ``calib measure``), ``--target``
strings ``NAME=VALUE[+-TOL]`` and/or a JSON file ``{"repose_deg": 38.5, "repose_tol_deg": 1.0,
...}``; explicit values override the video's.  :meth:`TargetSet.validate` rejects contradictory
sets (e.g. no flow at an outlet at least as wide as one that flowed) with one-line
:class:`TargetError` messages.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import re
from dataclasses import asdict, dataclass, field

from calib.errors import MeasurementError

__all__ = ["TargetSet", "TargetError", "parse_target", "targets_from_video", "build_targets",
           "DEFAULT_REPOSE_TOL_DEG", "file_sha256"]

DEFAULT_REPOSE_TOL_DEG = 1.0      #: base tolerance on the repose angle (deg)
DEFAULT_DISCHARGE_REL_TOL = 0.25  #: base tolerance on the discharge duration (fraction)


class TargetError(MeasurementError):
    """Bad, missing or contradictory targets (one-line message)."""


_KNOWN = {"repose_deg": "repose_tol_deg", "discharge_s": "discharge_tol_s",
          "opening_m": None, "no_flow_opening_m": None}
_LATER = ("mean_rate_kg_s", "mean_rate_tol_kg_s")  #: fields added after the first studies


@dataclass
class TargetSet:
    repose_deg: float | None = None
    repose_tol_deg: float = DEFAULT_REPOSE_TOL_DEG
    opening_m: float = 0.032
    no_flow_opening_m: float | None = None
    discharge_s: float | None = None
    discharge_tol_s: float | None = None
    mean_rate_kg_s: float | None = None
    mean_rate_tol_kg_s: float | None = None
    source: dict = field(default_factory=dict)   # provenance of each value (not fingerprinted)

    def validate(self) -> "TargetSet":
        if self.repose_deg is None:
            raise TargetError("no repose-angle target: give --video or --target repose_deg=VALUE")
        for name in ("repose_deg", "repose_tol_deg", "opening_m"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise TargetError(f"target {name} must be a finite number, got {v!r}")
        if not 0.0 < self.repose_deg < 90.0:
            raise TargetError(f"target repose_deg={self.repose_deg:g} is not an angle in (0, 90) deg")
        if self.repose_tol_deg <= 0:
            raise TargetError(f"target repose tolerance must be > 0 deg, got {self.repose_tol_deg:g}")
        if not 0.0 < self.opening_m < 0.08:
            raise TargetError(f"opening {self.opening_m:g} m must be in (0, 0.08) m (the hopper top side)")
        if self.no_flow_opening_m is not None:
            if not 0.0 < self.no_flow_opening_m < 0.08:
                raise TargetError(f"no-flow opening {self.no_flow_opening_m:g} m must be in (0, 0.08) m")
            if self.no_flow_opening_m >= self.opening_m:
                raise TargetError(f"contradictory targets: no flow at {self.no_flow_opening_m * 100:g} cm "
                                  f"but flow at the narrower (or equal) {self.opening_m * 100:g} cm outlet")
        if self.discharge_s is not None:
            if not (math.isfinite(self.discharge_s) and self.discharge_s > 0):
                raise TargetError(f"target discharge_s must be > 0 s, got {self.discharge_s!r}")
            if self.discharge_tol_s is None:
                self.discharge_tol_s = DEFAULT_DISCHARGE_REL_TOL * self.discharge_s
            if self.discharge_tol_s <= 0:
                raise TargetError("target discharge tolerance must be > 0 s")
        return self

    # -------------------------------------------------------------- serialisation
    def core(self) -> dict:
        """The values that define the study (fingerprinted; rounded so JSON round trips match).
        The rate target is left out when unset, so that studies made before it keep their name."""
        d = asdict(self)
        d.pop("source")
        for k in _LATER:
            if d[k] is None:
                d.pop(k)
        return {k: (None if v is None else round(float(v), 9)) for k, v in d.items()}

    def to_dict(self) -> dict:
        d = self.core()
        d["source"] = self.source
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "TargetSet":
        kw = {k: d[k] for k in ("repose_deg", "repose_tol_deg", "opening_m", "no_flow_opening_m",
                                "discharge_s", "discharge_tol_s", *_LATER) if k in d}
        return cls(**kw, source=dict(d.get("source") or {}))

    def fingerprint(self) -> str:
        return hashlib.sha256(json.dumps(self.core(), sort_keys=True).encode()).hexdigest()[:16]

    def describe(self) -> str:
        s = f"repose {self.repose_deg:.2f} +- {self.repose_tol_deg:.2f} deg; flows at {self.opening_m * 100:g} cm"
        if self.no_flow_opening_m is not None:
            s += f"; no flow at {self.no_flow_opening_m * 100:g} cm"
        if self.discharge_s is not None:
            s += f"; discharge {self.discharge_s:.3f} +- {self.discharge_tol_s:.3f} s"
        if self.mean_rate_kg_s is not None:
            s += f"; mean rate {self.mean_rate_kg_s:.4g} +- {self.mean_rate_tol_kg_s:.2g} kg/s"
        return s

    def with_charge(self, charge_kg: float, card) -> "TargetSet":
        """The mean-rate target from the weighed charge (kg) in place of the duration
        (:func:`calib.fit.charge.check_charge` refuses a charge that contradicts the film)."""
        from calib.fit.charge import check_charge

        rate = check_charge(charge_kg, self.discharge_s, card, self.opening_m)
        rel = self.discharge_tol_s / self.discharge_s
        self.source.update(mean_rate_kg_s=f"charge {charge_kg:g} kg / discharge {self.discharge_s:.4g} s",
                           charge_mass_kg=charge_kg, film_discharge_s=self.discharge_s)
        self.mean_rate_kg_s, self.mean_rate_tol_kg_s = round(rate, 9), round(rel * rate, 9)
        self.discharge_s = self.discharge_tol_s = None
        return self


_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_TARGET_RE = re.compile(r"^\s*([a-z_]+)\s*=\s*(" + _NUM + r"|[^+]+?)\s*(?:(?:\+-|\+/-|±)\s*(\S+))?\s*$")


def parse_target(text: str) -> dict:
    """``'repose_deg=38.5+-1.0'`` -> ``{'repose_deg': 38.5, 'repose_tol_deg': 1.0}``."""
    m = _TARGET_RE.match(text)
    if not m:
        raise TargetError(f"bad --target {text!r}: expected NAME=VALUE or NAME=VALUE+-TOL")
    name, val, tol = m.group(1), m.group(2), m.group(3)
    if name not in _KNOWN:
        raise TargetError(f"unknown target {name!r}; known: {', '.join(sorted(_KNOWN))}")
    if tol is not None and _KNOWN[name] is None:
        raise TargetError(f"target {name} takes no tolerance")
    try:
        out = {name: float(val)}
        if tol is not None:
            out[_KNOWN[name]] = float(tol)
    except ValueError:
        raise TargetError(f"bad number in --target {text!r}") from None
    return out


def _load_json_targets(path: str) -> dict:
    try:
        with open(path) as fh:
            d = json.load(fh)
    except FileNotFoundError:
        raise TargetError(f"targets file {path!r} does not exist") from None
    except (OSError, json.JSONDecodeError) as e:
        raise TargetError(f"targets file {path!r} is not readable JSON ({e})") from None
    if not isinstance(d, dict):
        raise TargetError(f"targets file {path!r} must hold a JSON object")
    allowed = set(_KNOWN) | {v for v in _KNOWN.values() if v}
    bad = sorted(set(d) - allowed - {"source"})
    if bad:
        raise TargetError(f"targets file {path!r}: unknown field {bad[0]!r}")
    return {k: v for k, v in d.items() if k != "source"}


def file_sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def targets_from_video(path: str, opening_m: float, no_flow_opening_m: float | None,
                       base_tol_deg: float = DEFAULT_REPOSE_TOL_DEG, **measure_kw):
    """Measure the video (the ``calib measure`` pipeline) -> (TargetSet, MeasurementResult)."""
    from calib.vision.measure import measure_video

    res = measure_video(path, **measure_kw)
    if not res.flowed:
        raise TargetError(f"the video shows no discharge: {path}")
    tol = math.hypot(base_tol_deg, res.repose_angle_uncertainty_deg)
    ts = TargetSet(repose_deg=float(res.repose_angle_deg), repose_tol_deg=round(tol, 4),
                   opening_m=opening_m, no_flow_opening_m=no_flow_opening_m)
    ts.source = {"repose_deg": "video", "video": os.path.abspath(path),
                 "video_sha256": file_sha256(path),
                 "measurement_uncertainty_deg": res.repose_angle_uncertainty_deg}
    # discharge duration: only when the video's clock is the experiment's (a sidecar, or a real
    # frame rate); a rendered video's sidecar gives the simulated time of each frame
    fps_real = _video_time_scale(path, res.fps)
    if res.discharge_duration_s and fps_real:
        dur = res.discharge_duration_s * fps_real
        ts.discharge_s = round(dur, 6)
        frame = (1.0 / res.fps) * fps_real if res.fps else 0.0
        ts.discharge_tol_s = round(math.hypot(DEFAULT_DISCHARGE_REL_TOL * dur, 2 * frame), 6)
        ts.source["discharge_s"] = "video"
    return ts, res


def _video_time_scale(path: str, fps) -> float | None:
    """Factor from video seconds to experiment seconds: sidecar ``fps * every_s`` when a sidecar
    exists, 1 for a video without one (a real camera), None when unknown."""
    side = os.fspath(path) + ".json"
    if os.path.exists(side):
        try:
            with open(side) as fh:
                meta = json.load(fh)
            return float(meta["fps"]) * float(meta["every_s"])
        except (OSError, ValueError, KeyError, TypeError):
            return None
    return 1.0 if fps else None


def build_targets(video: str | None, opening_m: float, no_flow_opening_m: float | None,
                  target_args=(), targets_file: str | None = None,
                  base_tol_deg: float = DEFAULT_REPOSE_TOL_DEG, measure_kw=None):
    """Combine video, JSON file and ``--target`` strings (later ones win). Returns
    (TargetSet, MeasurementResult | None)."""
    res = None
    if video:
        ts, res = targets_from_video(video, opening_m, no_flow_opening_m, base_tol_deg,
                                     **(measure_kw or {}))
    else:
        ts = TargetSet(opening_m=opening_m, no_flow_opening_m=no_flow_opening_m)
    explicit = {}
    if targets_file:
        explicit.update(_load_json_targets(targets_file))
    seen = {}
    for t in target_args or ():
        d = parse_target(t)
        for k, v in d.items():
            if k in seen and seen[k] != v:
                raise TargetError(f"contradictory targets: {k} given as {seen[k]:g} and {v:g}")
            seen[k] = v
        explicit.update(d)
    for k, v in explicit.items():
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            raise TargetError(f"target {k} must be a number, got {v!r}")
        if video and k == "repose_deg" and res is not None:
            # an explicit value overriding the video: keep the video's uncertainty in the tolerance
            pass
        setattr(ts, k, float(v))
        ts.source[k] = "given"
    if "repose_deg" in explicit and "repose_tol_deg" not in explicit and not video:
        ts.repose_tol_deg = base_tol_deg
    if "discharge_s" in explicit and "discharge_tol_s" not in explicit:
        ts.discharge_tol_s = None
    return ts.validate(), res

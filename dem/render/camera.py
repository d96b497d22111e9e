"""The camera of a rendered frame: where it looks from, and the pixel convention (SI units: m).

Convention (:class:`Camera`)
----------------------------
* ``view_dir`` is the direction the camera looks along (default ``+y``: a side view of the
  x-z plane), ``up`` the world direction that appears upwards (default ``+z``), ``roll_deg``
  turns the image about the view axis (positive = counter-clockwise in the image, i.e. the
  scene appears rotated clockwise; used to test tilt handling).  Image right is
  ``view_dir x up`` (``+x`` for the default view).
* ``center`` (m) is the world point imaged at the image centre; ``width_m`` is the width of
  the view at the centre plane; ``image_size = (W, H)`` in pixels (portrait allowed).
  ``px_per_m = W / width_m`` (orthographic: the same everywhere; perspective: at the centre
  plane).
* Pixel ``(row i, column j)`` has its centre at continuous coordinates ``(u, v) = (j, i)``
  (OpenCV convention); the centre of the view maps to ``((W - 1) / 2, (H - 1) / 2)``.
  :meth:`Camera.project` returns ``(u, v, depth, scale)`` for world points, depth (m) along
  ``view_dir`` from the centre plane (smaller = nearer).
* Orthographic by default.  With ``eye_distance = D`` (m) the camera is a pinhole at
  ``center - D view_dir`` (perspective): image scale ``px_per_m D / (D + depth)``.  A sphere
  is then drawn as a disc of the projected radius of its centre (the small elliptic
  distortion off-axis is neglected).

Framing: :meth:`Camera.framing` fits a side view to a box; :func:`hopper_side_view` is the
hopper film's view (used by the trial's recorder and by the calibration's simulated frames).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Camera", "hopper_side_view", "HOPPER_VIEW_HALF_WIDTH_M"]

#: widest half width (m) of the hopper film's view: x in [-0.12, 0.12] m at most
HOPPER_VIEW_HALF_WIDTH_M = 0.12


def _vec3(name, v):
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite length-3 vector, got {v!r}")
    return a


@dataclass
class Camera:
    """Orthographic (default) or perspective camera; see the module docstring."""

    center: tuple = (0.0, 0.0, 0.05)        # m, world point at the image centre
    width_m: float = 0.1                     # m, width of the view at the centre plane
    image_size: tuple = (960, 720)           # (W, H) px
    view_dir: tuple = (0.0, 1.0, 0.0)        # looking along +y: side view of x-z
    up: tuple = (0.0, 0.0, 1.0)
    roll_deg: float = 0.0
    eye_distance: float | None = None        # m; None = orthographic

    def __post_init__(self):
        try:
            w, h = self.image_size
            ok = int(w) == w and int(h) == h and w > 0 and h > 0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ValueError(f"image_size must be two integers > 0 (W, H) px, got {self.image_size!r}")
        self.image_size = (int(w), int(h))
        wm = float(self.width_m)
        if not (math.isfinite(wm) and wm > 0):
            raise ValueError(f"width_m must be a finite number > 0 m, got {self.width_m!r}")
        self.width_m = wm
        self.center = tuple(_vec3("center", self.center).tolist())
        f = _vec3("view_dir", self.view_dir)
        u = _vec3("up", self.up)
        if not np.linalg.norm(f) > 0:
            raise ValueError("view_dir must be a non-zero vector")
        f = f / np.linalg.norm(f)
        right = np.cross(f, u)
        if not np.linalg.norm(right) > 1e-9 * max(np.linalg.norm(u), 1e-300):
            raise ValueError(f"up must be non-zero and not parallel to view_dir, got {self.up!r}")
        right /= np.linalg.norm(right)
        upv = np.cross(right, f)
        roll = float(self.roll_deg)
        if not math.isfinite(roll):
            raise ValueError(f"roll_deg must be finite, got {self.roll_deg!r}")
        c, s = math.cos(math.radians(roll)), math.sin(math.radians(roll))
        self._basis = (c * right + s * upv, -s * right + c * upv, f)
        if self.eye_distance is not None:
            d = float(self.eye_distance)
            if not (math.isfinite(d) and d > 0):
                raise ValueError(f"eye_distance must be a finite number > 0 m or None, got "
                                 f"{self.eye_distance!r}")
            self.eye_distance = d

    @property
    def width(self) -> int:
        return self.image_size[0]

    @property
    def height(self) -> int:
        return self.image_size[1]

    @property
    def px_per_m(self) -> float:
        """Pixels per metre (orthographic; at the centre plane for perspective)."""
        return self.image_size[0] / self.width_m

    @property
    def height_m(self) -> float:
        return self.image_size[1] / self.px_per_m

    @property
    def basis(self):
        """(right, up, forward) unit vectors of the image in world coordinates."""
        return self._basis

    @classmethod
    def framing(cls, lo, hi, image_size=(960, 720), margin=0.05, **kw) -> "Camera":
        """A side-view camera (default view) showing the x-z extent of the box ``lo``-``hi``."""
        lo, hi = _vec3("lo", lo), _vec3("hi", hi)
        W, H = image_size
        span_x, span_z = (hi[0] - lo[0]) * (1 + 2 * margin), (hi[2] - lo[2]) * (1 + 2 * margin)
        width = max(span_x, span_z * W / H)
        return cls(center=tuple(0.5 * (lo + hi)), width_m=width, image_size=image_size, **kw)

    def project(self, points):
        """World points (n,3) m -> (u, v, depth, scale): pixel coords, depth (m), px per m there."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        right, up, fwd = self._basis
        d = p - np.asarray(self.center)
        x, y, z = d @ right, d @ up, d @ fwd
        W, H = self.image_size
        scale = np.full(p.shape[0], self.px_per_m)
        if self.eye_distance is not None:
            se = self.eye_distance + z
            with np.errstate(divide="ignore", invalid="ignore"):
                scale = np.where(se > 0, self.px_per_m * self.eye_distance / se, np.nan)
        return 0.5 * (W - 1) + x * scale, 0.5 * (H - 1) - y * scale, z, scale

    def floor_row(self, floor_z: float, u=None):
        """Image row (continuous) of the floor line z = floor_z in the centre plane at columns u."""
        right, up, _ = self._basis
        W, H = self.image_size
        u = np.arange(W, dtype=np.float64) if u is None else np.asarray(u, dtype=np.float64)
        if abs(up[2]) < 1e-9:
            return np.full(u.shape, np.nan)
        ppm = self.px_per_m
        cz = self.center[2]
        # z(u, v) = cz + right_z (u - cu)/ppm - up_z (v - cv)/ppm = floor_z
        return 0.5 * (H - 1) + ((cz - floor_z) * ppm + right[2] * (u - 0.5 * (W - 1))) / up[2]

    def to_dict(self) -> dict:
        """The fields as JSON-able lists and numbers, plus ``px_per_m`` (the sidecar's camera)."""
        d = dataclasses.asdict(self)
        d["center"] = list(self.center)
        d["image_size"] = list(self.image_size)
        d["view_dir"] = list(map(float, self.view_dir))
        d["up"] = list(map(float, self.up))
        d["px_per_m"] = self.px_per_m
        return d


def hopper_side_view(top_z_m: float, floor_half_m: float = HOPPER_VIEW_HALF_WIDTH_M,
                     image_size=(960, 720)) -> Camera:
    """The hopper film's side view (x-z, looking along +y): x over the floor's half width
    ``floor_half_m`` (m; at most :data:`HOPPER_VIEW_HALF_WIDTH_M`), y over +-0.05 m, z from the
    floor (0) to 1 cm above the rim ``top_z_m`` (m), framed by :meth:`Camera.framing`."""
    half = min(floor_half_m, HOPPER_VIEW_HALF_WIDTH_M)
    return Camera.framing((-half, -0.05, 0.0), (half, 0.05, top_z_m + 0.01), image_size=image_size)

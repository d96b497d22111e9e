"""Renderer and video writer: the "rendered frames" of a DEM run (SI units: metres, seconds).

Frames look like a lab hopper-test video: a light background (the wall), dark-grey shaded
spheres for the granular material, a darker hopper / walls, and a table band below the floor
line.  The vision pipeline (:mod:`calib`) measures them exactly like real video.

Camera and pixel convention (:class:`Camera`)
---------------------------------------------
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
  :meth:`Camera.project` returns ``(u, v, depth)`` for world points, depth (m) along
  ``view_dir`` from the centre plane (smaller = nearer).
* Orthographic by default.  With ``eye_distance = D`` (m) the camera is a pinhole at
  ``center - D view_dir`` (perspective): image scale ``px_per_m D / (D + depth)``.  A sphere
  is then drawn as a disc of the projected radius of its centre (the small elliptic
  distortion off-axis is neglected).

Drawing (:func:`render_frame`)
------------------------------
One z-buffer holds spheres and walls, so whatever is nearer is drawn on top.
* Spheres: a Numba splatting loop; each sphere is a disc of radius ``r px_per_m`` (pixel
  centres inside the disc are covered, no anti-aliasing); per pixel the depth is
  ``depth_c - r sqrt(1 - q)`` (q = squared normalised distance to the disc centre) and the
  shade is Lambert on the sphere normal plus ambient: ``f = ambient + (1 - ambient)
  max(0, n.L)``, ``L`` the direction to a light at infinity given in camera coordinates
  (right, up, towards the viewer); default upper-left-front.
* Colours: ``colors=None`` gives the dark-grey material with a +-``texture`` per-grain tone
  jitter keyed on the particle ids (stable across frames, so no flicker when the engine
  re-orders particles); a ``(3,)`` BGR colour or an ``(n, 3)`` BGR array; or ``scalar=`` (n,)
  values mapped through an OpenCV colormap between ``vmin`` and ``vmax`` (default: their
  min/max; unshaded colour = colormap entry, then Lambert-shaded like the grey).
* Walls: a list of dicts ``{"polygon": (k, 3) array (convex, planar; fan-triangulated),
  "color": (b, g, r), "alpha": 1.0, "outline": True}`` and/or the engine's primitive table
  (``sim.walls``: anything with ``ptypes`` and ``world`` rows, optional ``active``).
  TRIANGLE rows are drawn as triangles; BOX and CYLINDER rows are tessellated (24 sides);
  PLANE rows are infinite and are not drawn as surfaces: the highest plane whose normal is
  the world ``+z`` gives the floor (``floor_z`` when it is not given); other planes (side
  walls of the domain) are skipped.  Wall triangles are flat-shaded (two-sided Lambert of
  the face normal).  Opaque walls (alpha 1) write the z-buffer; translucent ones are blended
  afterwards where they are nearer than what is there (overlapping translucent faces blend
  more than once).  The silhouette of each wall group (a dict polygon, a mesh group, or a
  tool's primitives) is outlined where that group is the visible surface.
* Floor: the table band is everything below the image of the line ``z = floor_z`` in the
  centre plane (with a one-pixel anti-aliased edge, so the floor line is sub-pixel exact:
  row ``v = project((x, y_c, floor_z))[1]``).  It is drawn in front of everything (the table
  edge is nearest the camera), which also hides spheres overlapping the floor.  Meant for
  near-horizontal views; for a camera looking down it is still the image of that one line.

Video (:class:`VideoRecorder`)
------------------------------
``rec = VideoRecorder("out/run.mp4", camera, fps=30, every_s=0.01, frames_dir="out/frames")``;
``rec(sim)`` (once before ``sim.run`` for the t = 0 frame) then ``sim.run(..., callback=rec)``;
``rec.close()`` (or use it as a context manager).  ``sim.run`` calls the callback after each
record (every ``record_every`` steps), so a frame is taken at the first record at or after
each due time ``t_0 + k every_s`` (no drift; the actual times are kept).  The MP4 is written
with fourcc ``mp4v`` (``.avi``: ``MJPG``) to a temporary name in the same folder and moved
into place by ``close()`` (``os.replace``); PNG frames ``frame_00000.png`` ... are lossless
copies.  The sidecar ``<video>.json`` (e.g. ``run.mp4.json``) holds ``fps``, ``every_s``,
``frame_times_s`` (simulated time of each frame), ``px_per_m``, the camera, the floor row
and the file names, so the vision pipeline can relate frames to simulated time.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit, prange

from dem.engine import geometry as geo

__all__ = ["Camera", "render_frame", "render_simulation", "VideoRecorder", "sidecar_path",
           "MATERIAL_BGR", "HOPPER_BGR", "FLOOR_BGR", "BACKGROUND_BGR"]

BACKGROUND_BGR = (235, 235, 235)   # wall behind the set-up
MATERIAL_BGR = (92, 95, 100)       # base grain tone (before shading: ~60-95 on screen)
HOPPER_BGR = (52, 54, 58)          # hopper / walls (flat shaded: ~40-52)
FLOOR_BGR = (120, 124, 130)        # table band below the floor line
OUTLINE_BGR = (22, 22, 24)
DEFAULT_LIGHT = (-0.35, 0.45, 0.82)  # camera frame: right, up, towards the viewer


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
        d = dataclasses.asdict(self)
        d["center"] = list(self.center)
        d["image_size"] = list(self.image_size)
        d["view_dir"] = list(map(float, self.view_dir))
        d["up"] = list(map(float, self.up))
        d["px_per_m"] = self.px_per_m
        return d


# --------------------------------------------------------------------------- Numba kernels

_BAND = 8   # image rows per parallel work item of the sphere splatting


@njit(cache=True, parallel=True)
def _splat_spheres(u, v, depth, rpx, rw, index, zbuf, label):
    """Z-buffer pass: nearest sphere per pixel (spheres pre-sorted nearest first).

    Writes ``zbuf`` (depth of the visible surface) and ``label`` (``index[k]``) where a sphere
    is nearer than what is there.  Row bands of ``_BAND`` rows run in parallel; the result
    does not depend on the thread count (each pixel sees the spheres in the same order,
    strict depth test).  Occlusion culling: each band keeps, per tile of _BAND x _BAND px, an
    upper bound of the depths in the tile (the centre depth of a sphere whose disc covered
    the whole tile; its surface there is nearer than its centre), and skips tiles a sphere
    cannot reach (its nearest point is behind the bound)."""
    H, W = zbuf.shape
    n = u.shape[0]
    nb = (H + _BAND - 1) // _BAND
    nt = (W + _BAND - 1) // _BAND
    for b in prange(nb):
        r0 = b * _BAND
        r1 = min(r0 + _BAND, H) - 1
        tmax = np.full(nt, np.inf)
        for k in range(n):
            r = rpx[k]
            cv = v[k]
            if not (r > 0.0) or cv + r < r0 or cv - r > r1:
                continue
            cu = u[k]
            if not math.isfinite(cu) or cu + r < 0.0 or cu - r > W - 1:
                continue
            zc = depth[k]
            rk = rw[k]
            zmin = zc - rk
            i0 = max(int(math.ceil(cv - r)), r0)
            i1 = min(int(math.floor(cv + r)), r1)
            t0 = max(int(math.ceil(cu - r)), 0) // _BAND
            t1 = min(int(math.floor(cu + r)), W - 1) // _BAND
            inv = 1.0 / r
            r2 = r * r
            for t in range(t0, t1 + 1):
                if zmin >= tmax[t]:
                    continue
                c0 = t * _BAND
                c1 = min(c0 + _BAND, W) - 1
                for i in range(i0, i1 + 1):
                    dyp = i - cv
                    rem = r2 - dyp * dyp
                    if rem < 0.0:
                        continue
                    half = math.sqrt(rem)
                    j0 = max(int(math.ceil(cu - half)), c0)
                    j1 = min(int(math.floor(cu + half)), c1)
                    dy2 = dyp * dyp * inv * inv
                    for j in range(j0, j1 + 1):
                        if zmin >= zbuf[i, j]:
                            continue
                        dx = (j - cu) * inv
                        q = dx * dx + dy2
                        if q > 1.0:
                            q = 1.0
                        z = zc - rk * math.sqrt(1.0 - q)
                        if z < zbuf[i, j]:
                            zbuf[i, j] = z
                            label[i, j] = index[k]
                # whole tile inside the disc (its 4 corner pixel centres are): bound its depth
                if zc < tmax[t]:
                    ea = (c0 - cu) * (c0 - cu)
                    eb = (c1 - cu) * (c1 - cu)
                    fa = (r0 - cv) * (r0 - cv)
                    fb = (r1 - cv) * (r1 - cv)
                    if max(ea, eb) + max(fa, fb) <= r2:
                        tmax[t] = zc


@njit(cache=True, parallel=True)
def _shade_spheres(u, v, rpx, col, lx, ly, lz, ambient, label, img):
    """Deferred Lambert shading of the pixels whose visible surface is a sphere."""
    H, W = label.shape
    for i in prange(H):
        for j in range(W):
            k = label[i, j]
            if k < 0:
                continue
            inv = 1.0 / rpx[k]
            dx = (j - u[k]) * inv
            dy = (i - v[k]) * inv
            q = dx * dx + dy * dy
            nz = math.sqrt(1.0 - q) if q < 1.0 else 0.0
            s = dx * lx - dy * ly + nz * lz
            if s < 0.0:
                s = 0.0
            f = ambient + (1.0 - ambient) * s
            img[i, j, 0] = min(int(col[k, 0] * f + 0.5), 255)
            img[i, j, 1] = min(int(col[k, 1] * f + 0.5), 255)
            img[i, j, 2] = min(int(col[k, 2] * f + 0.5), 255)


@njit(cache=True)
def _raster_triangles(tu, tv, tz, col, alpha, gid, persp, zbuf, img, label, opaque_pass):
    """Z-buffered flat triangles (pixel centres inside; depth interpolated, 1/z if persp)."""
    H, W = zbuf.shape
    for k in range(tu.shape[0]):
        a = alpha[k]
        if opaque_pass:
            if a < 1.0:
                continue
        elif a >= 1.0:
            continue
        u0, u1, u2 = tu[k, 0], tu[k, 1], tu[k, 2]
        v0, v1, v2 = tv[k, 0], tv[k, 1], tv[k, 2]
        if not (math.isfinite(u0) and math.isfinite(u1) and math.isfinite(u2)
                and math.isfinite(v0) and math.isfinite(v1) and math.isfinite(v2)):
            continue
        area = (u1 - u0) * (v2 - v0) - (u2 - u0) * (v1 - v0)
        if abs(area) < 1e-12:
            continue
        inva = 1.0 / area
        i0 = max(int(math.ceil(min(v0, v1, v2))), 0)
        i1 = min(int(math.floor(max(v0, v1, v2))), H - 1)
        j0 = max(int(math.ceil(min(u0, u1, u2))), 0)
        j1 = min(int(math.floor(max(u0, u1, u2))), W - 1)
        z0, z1, z2 = tz[k, 0], tz[k, 1], tz[k, 2]
        c0, c1, c2 = col[k, 0], col[k, 1], col[k, 2]
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                w0 = ((u1 - j) * (v2 - i) - (u2 - j) * (v1 - i)) * inva
                w1 = ((u2 - j) * (v0 - i) - (u0 - j) * (v2 - i)) * inva
                w2 = 1.0 - w0 - w1
                if w0 < -1e-9 or w1 < -1e-9 or w2 < -1e-9:
                    continue
                if persp:
                    z = 1.0 / (w0 / z0 + w1 / z1 + w2 / z2)
                else:
                    z = w0 * z0 + w1 * z1 + w2 * z2
                if z < zbuf[i, j]:
                    if opaque_pass:
                        zbuf[i, j] = z
                        label[i, j] = -1 - gid[k]
                        img[i, j, 0] = int(c0 + 0.5)
                        img[i, j, 1] = int(c1 + 0.5)
                        img[i, j, 2] = int(c2 + 0.5)
                    else:
                        img[i, j, 0] = int(img[i, j, 0] * (1.0 - a) + c0 * a + 0.5)
                        img[i, j, 1] = int(img[i, j, 1] * (1.0 - a) + c1 * a + 0.5)
                        img[i, j, 2] = int(img[i, j, 2] * (1.0 - a) + c2 * a + 0.5)
                        label[i, j] = -1 - gid[k]


@njit(cache=True)
def _floor_band(img, zbuf, vline, fc):
    """Paint the table below the floor row vline[j] (pixel centre rows; edge pixel blended by
    its covered fraction); covered pixels get depth -inf (the table is in front)."""
    H, W = zbuf.shape
    for j in range(W):
        start = max(int(math.floor(vline[j] - 0.5)), 0)
        for i in range(start, H):
            c = i - vline[j] + 0.5
            if c <= 0.0:
                continue
            if c >= 1.0:
                img[i, j, 0] = int(fc[0] + 0.5)
                img[i, j, 1] = int(fc[1] + 0.5)
                img[i, j, 2] = int(fc[2] + 0.5)
            else:
                for ch in range(3):
                    img[i, j, ch] = int(img[i, j, ch] * (1.0 - c) + fc[ch] * c + 0.5)
            if c >= 0.5:
                zbuf[i, j] = -np.inf


# --------------------------------------------------------------------------- walls

def _box_triangles(row):
    c, R, h = row[0:3], row[3:12].reshape(3, 3), row[12:15]
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    pts = c + (corners * h) @ R
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = []
    for a, b, cc, d in quads:
        tris += [(pts[a], pts[b], pts[cc]), (pts[a], pts[cc], pts[d])]
    return np.array(tris)


def _cylinder_triangles(row, sides=24):
    a, ax, L, rc, cap = row[0:3], row[3:6], row[6], row[7], row[8]
    e1 = np.cross(ax, [1.0, 0, 0] if abs(ax[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(ax, e1)
    th = np.linspace(0, 2 * np.pi, sides + 1)
    ring = np.cos(th)[:, None] * e1 + np.sin(th)[:, None] * e2
    b0, b1 = a, a + L * ax     # a capsule gets cones of height rc for its hemispheres
    tris = []
    for s in range(sides):
        p, q = ring[s] * rc, ring[s + 1] * rc
        tris += [(b0 + p, b0 + q, b1 + q), (b0 + p, b1 + q, b1 + p),
                 (b0, b0 + q, b0 + p), (b1, b1 + p, b1 + q)]
    if cap == geo.CAP_ROUND:
        for s in range(sides):
            p, q = ring[s] * rc, ring[s + 1] * rc
            tris += [(b0 + p, b0 + q, b0 - rc * ax), (b1 + p, b1 + q, b1 + rc * ax)]
    return np.array(tris)


def _collect_walls(walls, default_color, default_alpha):
    """-> triangles (m,3,3), colours (m,3), alphas (m,), group ids (m,) >= 1, outline flags
    per group, floor z of up-facing planes (or None)."""
    tris, cols, alph, gids = [], [], [], []
    outline = {}
    floor = None
    if walls is None:
        walls = []
    items = [walls] if hasattr(walls, "ptypes") else list(walls)
    next_gid = 1
    for item in items:
        if hasattr(item, "ptypes"):
            ptypes = np.asarray(item.ptypes)
            world = np.asarray(item.world)
            active = np.asarray(getattr(item, "active", np.ones(len(ptypes))))
            group = np.asarray(getattr(item, "group", np.full(len(ptypes), -1)))
            owner = np.asarray(getattr(item, "owner", np.full(len(ptypes), -1)))
            base = next_gid
            keys = {}
            for k in range(len(ptypes)):
                if active[k] == 0:
                    continue
                t, row = int(ptypes[k]), world[k]
                if t == geo.PLANE:
                    n = row[3:6]
                    if n[2] > 0.999:
                        floor = row[2] if floor is None else max(floor, row[2])
                    continue
                if t == geo.TRIANGLE:
                    tk = row[0:9].reshape(1, 3, 3)
                elif t == geo.BOX:
                    tk = _box_triangles(row)
                elif t == geo.CYLINDER:
                    tk = _cylinder_triangles(row)
                else:
                    continue
                key = ("g", int(group[k])) if group[k] >= 0 else (
                    ("o", int(owner[k])) if owner[k] >= 0 else ("k", k))
                if key not in keys:
                    keys[key] = base + len(keys)
                    outline[keys[key]] = True
                tris.append(tk)
                cols.append(np.tile(np.asarray(default_color, float), (len(tk), 1)))
                alph.append(np.full(len(tk), default_alpha))
                gids.append(np.full(len(tk), keys[key]))
            next_gid = base + len(keys)
            continue
        if not isinstance(item, dict) or "polygon" not in item:
            raise ValueError("walls must be a primitive table (sim.walls) or a list of dicts "
                             "{'polygon': (k,3) array, 'color': (b,g,r)}")
        poly = np.asarray(item["polygon"], dtype=np.float64)
        if poly.ndim != 2 or poly.shape[1] != 3 or poly.shape[0] < 3 or not np.all(np.isfinite(poly)):
            raise ValueError(f"walls polygon must be a finite (k>=3, 3) array, got shape {poly.shape}")
        tk = np.stack([np.repeat(poly[:1], len(poly) - 2, 0), poly[1:-1], poly[2:]], axis=1)
        a = float(item.get("alpha", 1.0))
        if not 0.0 < a <= 1.0:
            raise ValueError(f"walls alpha must be in (0, 1], got {a!r}")
        tris.append(tk)
        cols.append(np.tile(np.asarray(item.get("color", default_color), float), (len(tk), 1)))
        alph.append(np.full(len(tk), a))
        gids.append(np.full(len(tk), next_gid))
        outline[next_gid] = bool(item.get("outline", True))
        next_gid += 1
    if not tris:
        return (np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64),
                outline, floor)
    return (np.concatenate(tris), np.concatenate(cols), np.concatenate(alph),
            np.concatenate(gids).astype(np.int64), outline, floor)


# --------------------------------------------------------------------------- colours

def _grain_colors(n, colors, scalar, ids, texture, vmin, vmax, cmap):
    if scalar is not None:
        if colors is not None:
            raise ValueError("give colors or scalar, not both")
        c = np.asarray(scalar, dtype=np.float64)
        if c.shape != (n,):
            raise ValueError(f"scalar must have shape (n,) = ({n},), got {c.shape}")
        finite = c[np.isfinite(c)]
        lo = float(vmin) if vmin is not None else (float(finite.min()) if finite.size else 0.0)
        hi = float(vmax) if vmax is not None else (float(finite.max()) if finite.size else 1.0)
        t = (c - lo) / (hi - lo) if hi > lo else np.zeros(n)
        t = np.clip(np.nan_to_num(t, nan=0.0), 0.0, 1.0)
        lut = cv2.applyColorMap(np.arange(256, dtype=np.uint8).reshape(-1, 1), cmap)[:, 0, :]
        return lut[np.round(t * 255).astype(np.int64)].astype(np.float64)
    if colors is None:
        base = np.tile(np.asarray(MATERIAL_BGR, float), (n, 1))
        jitter = True
    else:
        c = np.asarray(colors, dtype=np.float64)
        if c.shape == (3,):
            base, jitter = np.tile(c, (n, 1)), True
        elif c.shape == (n, 3):
            base, jitter = c.copy(), False
        else:
            raise ValueError(f"colors must be None, a (3,) BGR colour or an (n,3) BGR array "
                             f"(per-particle values: use scalar=), got shape {c.shape} for n = {n}")
    if jitter and texture > 0 and n:
        idv = np.arange(n, dtype=np.uint64) if ids is None else np.asarray(ids).astype(np.uint64)
        h = (idv * np.uint64(2654435761) + np.uint64(97)) % np.uint64(2**32)
        h = ((h ^ (h >> np.uint64(13))) * np.uint64(1274126177)) % np.uint64(2**32)
        base = base * (1.0 + texture * (2.0 * (h.astype(np.float64) / 2**32) - 1.0))[:, None]
    return np.clip(base, 0, 255)


# --------------------------------------------------------------------------- frame

def render_frame(pos, radius, camera: Camera, colors=None, walls=None, background=BACKGROUND_BGR,
                 floor_z=None, *, scalar=None, ids=None, texture=0.12, vmin=None, vmax=None,
                 cmap=cv2.COLORMAP_VIRIDIS, light=DEFAULT_LIGHT, ambient=0.3,
                 wall_color=HOPPER_BGR, wall_alpha=1.0, floor_color=FLOOR_BGR,
                 outline_color=OUTLINE_BGR, return_depth=False):
    """Draw spheres (and walls, floor) seen by ``camera``; returns a uint8 BGR image (H, W, 3).

    ``pos`` (n,3) m, ``radius`` (n,) m (or one radius).  ``colors``: None (textured material
    grey), one (3,) BGR colour or (n,3) BGR; ``scalar`` (n,): per-particle values mapped by
    ``cmap`` over [``vmin``, ``vmax``] (default: their range).  ``ids`` (n,) key the grain
    texture (pass ``sim.ids``).  ``floor_z`` (m) overrides the floor found in a primitive
    table; None and no floor plane: no table band.  ``light`` (right, up, towards viewer),
    ``ambient`` in [0, 1].  ``return_depth=True`` also
    returns the z-buffer (m along the view, inf where nothing is drawn).
    """
    if not isinstance(camera, Camera):
        raise ValueError("camera must be a dem.render.render.Camera")
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 3)
    n = pos.shape[0]
    radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,))
    W, H = camera.image_size
    bg = np.asarray(background, dtype=np.float64)
    if bg.shape != (3,):
        raise ValueError(f"background must be a (b, g, r) colour, got {background!r}")
    img = np.empty((H, W, 3), dtype=np.uint8)
    img[:] = np.clip(np.round(bg), 0, 255).astype(np.uint8)
    zbuf = np.full((H, W), np.inf, dtype=np.float32)
    label = np.full((H, W), -1, dtype=np.int32)    # sphere index, -1 nothing, -1-g wall group g
    L = np.asarray(light, dtype=np.float64)
    L = L / np.linalg.norm(L)
    right, up, fwd = camera.basis
    persp = camera.eye_distance is not None

    tris, tcol, talpha, tgid, outline, plane_floor = _collect_walls(walls, wall_color, wall_alpha)
    if floor_z is None:
        floor_z = plane_floor
    if len(tris):
        tu, tv, tz, _ = camera.project(tris.reshape(-1, 3))
        tu, tv, tz = tu.reshape(-1, 3), tv.reshape(-1, 3), tz.reshape(-1, 3)
        if persp:
            tz = tz + camera.eye_distance        # 1/z interpolation needs the distance to the eye
        nrm = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
        ncam = np.stack([nrm @ right, nrm @ up, -(nrm @ fwd)], axis=1)
        f = ambient + (1 - ambient) * np.abs(ncam @ L)
        tcol = np.clip(tcol * f[:, None], 0, 255)
        _raster_triangles(tu, tv, tz, tcol, talpha, tgid, persp, zbuf, img, label, True)
        if persp:
            zbuf[np.isfinite(zbuf)] -= camera.eye_distance

    if n:
        u, v, depth, scale = camera.project(pos)
        rpx = radius * scale
        rpx = np.nan_to_num(rpx, nan=-1.0)
        col = _grain_colors(n, colors, scalar, ids, float(texture), vmin, vmax, cmap)
        order = np.argsort(depth - radius, kind="stable")    # nearest first: early depth rejects
        _splat_spheres(u[order], v[order], depth[order], rpx[order], radius[order], order.astype(np.int32),
                       zbuf, label)
        _shade_spheres(u, v, rpx, col, L[0], L[1], L[2], float(ambient), label, img)

    if len(tris) and np.any(talpha < 1.0):
        zb = zbuf + camera.eye_distance if persp else zbuf
        _raster_triangles(tu, tv, tz, tcol, talpha, tgid, persp, zb, img, label, False)

    if len(tris):
        _draw_outlines(img, label, tu, tv, tgid, outline, outline_color)

    if floor_z is not None:
        vline = camera.floor_row(float(floor_z))
        if np.all(np.isfinite(vline)):
            _floor_band(img, zbuf, vline, np.asarray(floor_color, dtype=np.float64))
    if return_depth:
        return img, zbuf
    return img


def _draw_outlines(img, label, tu, tv, tgid, outline, color):
    """Outline each group's projected silhouette where that group is the visible surface."""
    H, W = label.shape
    for g, on in outline.items():
        if not on:
            continue
        sel = tgid == g
        if not np.any(sel):
            continue
        pu, pv = tu[sel], tv[sel]
        ok = np.all(np.isfinite(pu), axis=1) & np.all(np.isfinite(pv), axis=1)
        if not np.any(ok):
            continue
        pu, pv = pu[ok], pv[ok]
        x0 = int(max(np.floor(pu.min()) - 2, 0))
        x1 = int(min(np.ceil(pu.max()) + 3, W))
        y0 = int(max(np.floor(pv.min()) - 2, 0))
        y1 = int(min(np.ceil(pv.max()) + 3, H))
        if x0 >= x1 or y0 >= y1:
            continue
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        polys = np.stack([pu - x0, pv - y0], axis=-1).clip(-1e6, 1e6)
        cv2.fillPoly(mask, [np.round(p).astype(np.int32) for p in polys], 255)
        edge = mask - cv2.erode(mask, np.ones((3, 3), np.uint8), borderValue=0)
        m = (edge > 0) & (label[y0:y1, x0:x1] == -1 - g)
        img[y0:y1, x0:x1][m] = color


def render_simulation(sim, camera: Camera, walls=True, colors=None, color_by=None, **kw):
    """Render the current state of a :class:`dem.Simulation`.

    ``walls=True`` draws ``sim.walls`` (triangles, boxes, cylinders; the floor plane as the
    table band), False none, or anything :func:`render_frame` accepts.  ``color_by``:
    None, ``"speed"`` (|v|, m/s), ``"z"`` (m) or ``"material"`` colours by that scalar.  Other keywords go to :func:`render_frame`.
    """
    if color_by is not None:
        if color_by == "speed":
            kw["scalar"] = np.linalg.norm(sim.vel, axis=1)
        elif color_by == "z":
            kw["scalar"] = sim.pos[:, 2].copy()
        elif color_by == "material":
            kw["scalar"] = sim.mat.astype(np.float64)
        else:
            raise ValueError(f"color_by must be None, 'speed', 'z' or 'material', got {color_by!r}")
    w = sim.walls if walls is True else (None if walls is False else walls)
    return render_frame(sim.pos, sim.rad, camera, colors=colors, walls=w, ids=sim.ids, **kw)


# --------------------------------------------------------------------------- video

def sidecar_path(video_path: str) -> str:
    """The sidecar JSON of a video: ``<video>.json`` (``run.mp4`` -> ``run.mp4.json``)."""
    return os.fspath(video_path) + ".json"


def _atomic_write(path: str, data: bytes) -> None:
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".tmp_", suffix=os.path.splitext(path)[1])
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


class VideoRecorder:
    """Grab rendered frames during a run into an MP4 (+ PNGs, + sidecar JSON).

    ``VideoRecorder(path, camera, fps, every_s, frames_dir=None, **render_kw)``; ``render_kw``
    go to :func:`render_simulation` (``walls``, ``color_by``, ``floor_z``, ...).  Call the
    object with the simulation (it is a ``sim.run`` callback and never stops the run), or
    :meth:`add_frame` with an image and a time.  :meth:`close` finalises the files.
    """

    def __init__(self, path, camera: Camera, fps: float, every_s: float, frames_dir=None,
                 **render_kw):
        if not isinstance(camera, Camera):
            raise ValueError("camera must be a dem.render.render.Camera")
        try:
            fps_v = float(fps)
        except (TypeError, ValueError):
            fps_v = float("nan")
        if not (math.isfinite(fps_v) and fps_v > 0):
            raise ValueError(f"fps must be a finite number > 0 frames/s, got {fps!r}")
        try:
            every = float(every_s)
        except (TypeError, ValueError):
            every = float("nan")
        if not (math.isfinite(every) and every > 0):
            raise ValueError(f"every_s must be a finite number > 0 s, got {every_s!r}")
        path = os.fspath(path)
        ext = os.path.splitext(path)[1].lower()
        fourcc = {".mp4": "mp4v", ".m4v": "mp4v", ".mov": "mp4v", ".avi": "MJPG"}.get(ext)
        if fourcc is None:
            raise ValueError(f"path must end in .mp4 (or .avi), got {path!r}")
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder) or not os.access(folder, os.W_OK | os.X_OK):
            raise ValueError(f"path: folder {folder!r} does not exist or is not writable")
        if frames_dir is not None:
            frames_dir = os.fspath(frames_dir)
            try:
                os.makedirs(frames_dir, exist_ok=True)
            except OSError as e:
                raise ValueError(f"frames_dir: cannot create {frames_dir!r}: {e}") from None
            if not os.access(frames_dir, os.W_OK | os.X_OK):
                raise ValueError(f"frames_dir: {frames_dir!r} is not writable")
        self.path, self.camera, self.fps, self.every_s = path, camera, fps_v, every
        self.frames_dir, self.render_kw = frames_dir, render_kw
        self.frame_times: list[float] = []
        self.frame_files: list[str] = []
        self._next_due = None
        self.floor_z = render_kw.get("floor_z")
        fd, self._tmp = tempfile.mkstemp(dir=folder, prefix=".tmp_", suffix=ext)
        os.close(fd)
        W, H = camera.image_size
        self._writer = cv2.VideoWriter(self._tmp, cv2.VideoWriter_fourcc(*fourcc), fps_v, (W, H))
        if not self._writer.isOpened():
            self._writer.release()
            os.unlink(self._tmp)
            raise ValueError(f"path: OpenCV cannot open a {fourcc!r} video writer for {path!r} "
                             f"at {W}x{H} px")
        self.closed = False

    @property
    def n_frames(self) -> int:
        return len(self.frame_times)

    def __call__(self, sim) -> bool:
        t = float(sim.time)
        if self._next_due is None or t >= self._next_due - 1e-9 * self.every_s:
            if self._next_due is None:
                self._next_due = t
            while self._next_due <= t + 1e-9 * self.every_s:
                self._next_due += self.every_s
            if self.floor_z is None and self.render_kw.get("walls", True) is True:
                for k in range(len(sim.walls)):
                    if sim.walls.ptypes[k] == geo.PLANE and sim.walls.world[k, 5] > 0.999:
                        z = float(sim.walls.world[k, 2])
                        self.floor_z = z if self.floor_z is None else max(self.floor_z, z)
            self.add_frame(render_simulation(sim, self.camera, **self.render_kw), t)
        return False

    def add_frame(self, image, t: float) -> None:
        """Append one BGR uint8 frame of the camera's size, taken at simulated time t (s)."""
        if self.closed:
            raise ValueError("recorder is closed")
        W, H = self.camera.image_size
        img = np.asarray(image)
        if img.shape != (H, W, 3) or img.dtype != np.uint8:
            raise ValueError(f"image must be uint8 of shape {(H, W, 3)}, got {img.dtype} {img.shape}")
        self._writer.write(np.ascontiguousarray(img))
        if self.frames_dir is not None:
            name = f"frame_{len(self.frame_times):05d}.png"
            ok, buf = cv2.imencode(".png", img)
            if not ok:
                raise RuntimeError("PNG encoding failed")
            _atomic_write(os.path.join(self.frames_dir, name), buf.tobytes())
            self.frame_files.append(name)
        self.frame_times.append(float(t))

    def metadata(self) -> dict:
        cam = self.camera
        floor_row = None
        if self.floor_z is not None:
            floor_row = float(cam.floor_row(self.floor_z, [0.5 * (cam.width - 1)])[0])
        return {
            "video": os.path.basename(self.path),
            "fps": self.fps,
            "every_s": self.every_s,
            "n_frames": self.n_frames,
            "frame_times_s": self.frame_times,
            "px_per_m": cam.px_per_m,
            "image_size": list(cam.image_size),
            "camera": cam.to_dict(),
            "floor_z_m": self.floor_z,
            "floor_row_px": floor_row,
            "frames_dir": None if self.frames_dir is None else os.path.abspath(self.frames_dir),
            "frame_files": self.frame_files,
            "pixel_convention": "pixel (row i, col j) centre at (u, v) = (j, i); view centre at "
                                "((W-1)/2, (H-1)/2)",
        }

    def close(self) -> None:
        """Finalise: move the video into place and write the sidecar JSON (both atomically)."""
        if self.closed:
            return
        self.closed = True
        self._writer.release()
        if not self.frame_times:
            os.unlink(self._tmp)
            raise ValueError(f"no frames were recorded for {self.path!r}; nothing written")
        os.chmod(self._tmp, 0o644)
        os.replace(self._tmp, self.path)
        _atomic_write(sidecar_path(self.path), (json.dumps(self.metadata(), indent=1) + "\n").encode())

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.closed = True
            self._writer.release()
            if os.path.exists(self._tmp):
                os.unlink(self._tmp)
        return False

    def __del__(self):
        try:
            if not self.closed:
                self._writer.release()
                if os.path.exists(self._tmp):
                    os.unlink(self._tmp)
        except Exception:
            pass

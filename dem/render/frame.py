"""One rendered frame: spheres, walls and the table band seen by a camera, z-buffered.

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
"""
from __future__ import annotations

import cv2
import numpy as np

from dem.render.camera import Camera
from dem.render.colors import (BACKGROUND_BGR, DEFAULT_LIGHT, FLOOR_BGR, HOPPER_BGR, OUTLINE_BGR,
                               grain_colors)
from dem.render.raster import floor_band, raster_triangles, shade_spheres, splat_spheres
from dem.render.walls import wall_triangles

__all__ = ["render_frame", "render_simulation"]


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
        raise ValueError("camera must be a dem.render.Camera")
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

    tris, tcol, talpha, tgid, outline, plane_floor = wall_triangles(walls, wall_color, wall_alpha)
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
        raster_triangles(tu, tv, tz, tcol, talpha, tgid, persp, zbuf, img, label, True)
        if persp:
            zbuf[np.isfinite(zbuf)] -= camera.eye_distance

    if n:
        u, v, depth, scale = camera.project(pos)
        rpx = radius * scale
        rpx = np.nan_to_num(rpx, nan=-1.0)
        col = grain_colors(n, colors, scalar, ids, float(texture), vmin, vmax, cmap)
        order = np.argsort(depth - radius, kind="stable")    # nearest first: early depth rejects
        splat_spheres(u[order], v[order], depth[order], rpx[order], radius[order], order.astype(np.int32),
                      zbuf, label)
        shade_spheres(u, v, rpx, col, L[0], L[1], L[2], float(ambient), label, img)

    if len(tris) and np.any(talpha < 1.0):
        zb = zbuf + camera.eye_distance if persp else zbuf
        raster_triangles(tu, tv, tz, tcol, talpha, tgid, persp, zb, img, label, False)

    if len(tris):
        _draw_outlines(img, label, tu, tv, tgid, outline, outline_color)

    if floor_z is not None:
        vline = camera.floor_row(float(floor_z))
        if np.all(np.isfinite(vline)):
            floor_band(img, zbuf, vline, np.asarray(floor_color, dtype=np.float64))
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
    None, ``"speed"`` (|v|, m/s), ``"z"`` (m) or ``"material"`` colours by that scalar.  Other
    keywords go to :func:`render_frame`.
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


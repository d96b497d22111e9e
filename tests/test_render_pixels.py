"""Pixel-exact guard of the renderer: frames, depth buffers, PNG frames, sidecar and camera
framings pinned by hash.

Written against the single-file renderer before it was split into modules; any change that
should leave the pictures alone (moving code, renaming) must leave these hashes unchanged.
Covered: textured grey and colormapped spheres, orthographic and rolled perspective views,
every wall kind (plane floor, triangle mesh, box, flat cylinder, capsule, translucent polygon,
outlines), the floor band, the z-buffer, the video recorder's PNG frames and sidecar, and the
hopper film's default framing (``make_recorder`` and ``calib.fit.trial.camera_for``).
"""
from __future__ import annotations

import hashlib
import json
import os
from types import SimpleNamespace

import numpy as np
import pytest

from _hashing import array_digest

from dem import geometry
from dem.render import Camera, VideoRecorder, render_frame, render_simulation


_digest = array_digest


def _wall_table():
    """A primitive table (what ``sim.walls`` offers the renderer) with every drawn kind."""
    rows, types, groups, owners = [], [], [], []

    def add(t, row, group=-1, owner=-1):
        types.append(t)
        rows.append(row)
        groups.append(group)
        owners.append(owner)

    add(geometry.PLANE, geometry.plane_row((0, 0, 0.002), (0, 0, 1)))
    add(geometry.PLANE, geometry.plane_row((0.045, 0, 0), (-1, 0, 0)))
    for tri in geometry.triangle_rows([[[-0.04, 0.01, 0.05], [-0.01, 0.01, 0.05], [-0.03, 0.0, 0.03]],
                                       [[-0.01, 0.01, 0.05], [-0.02, -0.01, 0.03], [-0.03, 0.0, 0.03]]]):
        add(geometry.TRIANGLE, tri, group=0)
    rot = np.array([[np.cos(0.4), -np.sin(0.4), 0], [np.sin(0.4), np.cos(0.4), 0], [0, 0, 1.0]])
    add(geometry.BOX, geometry.box_row((0.025, 0.0, 0.04), (0.006, 0.004, 0.003), rot), owner=1)
    add(geometry.CYLINDER, geometry.cylinder_row((0.0, 0.0, 0.035), (0.3, 0.1, 1.0), 0.02, 0.003),
        owner=2)
    add(geometry.CYLINDER, geometry.cylinder_row((-0.03, -0.01, 0.012), (1, 0, 0.2), 0.015, 0.002,
                                                 caps="round"))
    n = len(types)
    return _Table(ptypes=np.array(types, np.int64), world=np.array(rows),
                  active=np.ones(n, np.int64), group=np.array(groups, np.int64),
                  owner=np.array(owners, np.int64))


class _Table(SimpleNamespace):
    def __len__(self):
        return len(self.ptypes)


def _grains(n=400, seed=3):
    rng = np.random.default_rng(seed)
    pos = rng.uniform((-0.04, -0.02, 0.0), (0.04, 0.02, 0.06), (n, 3))
    rad = rng.uniform(0.0008, 0.0025, n)
    ids = rng.permutation(n).astype(np.int64) + 11
    return pos, rad, ids


_QUAD = {"polygon": [[-0.035, -0.015, 0.02], [0.035, -0.015, 0.02], [0.035, -0.015, 0.055],
                     [-0.035, -0.015, 0.055]], "color": (40, 120, 200), "alpha": 0.45}

#: pinned results of the single-file renderer (sha256 of the arrays, 16 hex digits)
EXPECTED = {
    "ortho": "1429b1dcd2203345",
    "perspective": "6b9acb0929c46bd5",
    "video": "e32d02649847a051",
    "framing": "fa6285e95d7f4de5",
}


def test_orthographic_frame_pixels():
    pos, rad, ids = _grains()
    cam = Camera(center=(0.0, 0.0, 0.03), width_m=0.1, image_size=(320, 240))
    img, depth = render_frame(pos, rad, cam, walls=[_wall_table(), _QUAD], ids=ids,
                              return_depth=True)
    assert _digest(img, depth) == EXPECTED["ortho"]


def test_perspective_rolled_scalar_frame_pixels():
    pos, rad, ids = _grains(seed=5)
    cam = Camera(center=(0.0, 0.0, 0.03), width_m=0.11, image_size=(240, 300), roll_deg=7.5,
                 view_dir=(0.3, 1.0, -0.25), eye_distance=0.25)
    img, depth = render_frame(pos, rad, cam, walls=_wall_table(), scalar=pos[:, 2], vmin=0.01,
                              ambient=0.25, wall_alpha=0.7, return_depth=True)
    a = render_frame(pos, rad, cam, colors=(30, 160, 90), ids=ids, floor_z=0.01)
    b = render_frame(pos[:50], rad[:50], cam, colors=np.tile((200.0, 20, 90), (50, 1)))
    assert _digest(img, depth, a, b) == EXPECTED["perspective"]


def test_video_frames_and_sidecar(tmp_path):
    pos, rad, ids = _grains(n=150)
    sim = SimpleNamespace(pos=pos, rad=rad, ids=ids, vel=np.zeros_like(pos),
                          mat=np.zeros(len(pos), np.int64), walls=_wall_table(), time=0.0)
    cam = Camera(center=(0.0, 0.0, 0.03), width_m=0.1, image_size=(160, 120))
    frames = tmp_path / "frames"
    with VideoRecorder(tmp_path / "v.mp4", cam, fps=25, every_s=0.01, frames_dir=frames,
                       color_by="speed") as rec:
        for k in range(4):
            sim.time = 0.0067 * k
            sim.vel = sim.vel + 0.01 * k
            sim.pos = sim.pos + np.array([0.0, 0.0, -0.001])
            rec(sim)
    meta = json.loads(open(str(tmp_path / "v.mp4") + ".json").read())
    meta["frames_dir"] = os.path.basename(meta["frames_dir"])
    pngs = [open(frames / f, "rb").read() for f in sorted(os.listdir(frames))]
    side = json.dumps(meta, sort_keys=True).encode()
    first = render_simulation(sim, cam, walls=False, color_by="z")
    got = _digest(np.frombuffer(b"".join(pngs) + side, np.uint8), first)
    assert got == EXPECTED["video"]


def test_hopper_framing(tmp_path):
    from calib.fit.trial import camera_for
    from dem.trials.hopper import HopperGeometry, make_recorder

    rec = make_recorder(str(tmp_path), HopperGeometry(0.02), floor_half=0.09, image_size=(320, 240))
    wide = make_recorder(str(tmp_path), HopperGeometry(0.03), floor_half=0.5)
    dicts = [rec.camera.to_dict(), wide.camera.to_dict(), camera_for(None, 0.024),
             camera_for(None, 0.03, image_size=(960, 720))]
    rec.add_frame(np.zeros((240, 320, 3), np.uint8), 0.0)
    rec.close()
    wide.add_frame(np.zeros((720, 960, 3), np.uint8), 0.0)
    wide.close()
    # one framing: the trial's film over a wide floor is the calibration's default camera
    assert {k: v for k, v in dicts[1].items() if k != "px_per_m"} == dicts[3]
    got = hashlib.sha256(json.dumps(dicts, sort_keys=True).encode()).hexdigest()[:16]
    assert got == EXPECTED["framing"]

"""Renderer and video writer (dem.render): geometry of the drawn discs, shading, occlusion,
walls and floor, colour mapping, MP4 + PNG + sidecar output, bad arguments."""
import json
import os

import cv2
import numpy as np
import pytest

from dem import Material, ContactLaw, Simulation, geometry
from dem.render import (BACKGROUND_BGR, FLOOR_BGR, Camera, VideoRecorder, render_frame,
                        render_simulation, sidecar_path)

BG = np.array(BACKGROUND_BGR)


def _mask(img):
    return np.any(img.astype(int) != BG, axis=2)


def _cam(**kw):
    base = dict(center=(0.0, 0.0, 0.0), width_m=0.1, image_size=(400, 300))
    base.update(kw)
    return Camera(**base)


def test_single_sphere_position_and_area():
    cam = _cam()
    p = np.array([[0.0123, 0.004, -0.0071]])
    r = 0.005
    img = render_frame(p, [r], cam)
    assert img.shape == (300, 400, 3) and img.dtype == np.uint8
    m = _mask(img)
    ii, jj = np.nonzero(m)
    # expected centre: view centre at ((W-1)/2, (H-1)/2), x right, z up
    u0 = 199.5 + 0.0123 * cam.px_per_m
    v0 = 149.5 + 0.0071 * cam.px_per_m
    assert abs(jj.mean() - u0) < 1.0 and abs(ii.mean() - v0) < 1.0
    u, v, _, _ = cam.project(p)
    assert abs(u[0] - u0) < 1e-9 and abs(v[0] - v0) < 1e-9
    area = np.pi * (r * cam.px_per_m) ** 2
    assert abs(m.sum() - area) / area < 0.03
    assert cam.px_per_m == pytest.approx(4000.0)


def test_portrait_and_shape():
    cam = _cam(image_size=(240, 500), width_m=0.05)
    img = render_frame(np.zeros((0, 3)), np.zeros(0), cam)
    assert img.shape == (500, 240, 3)
    assert np.all(img == BG)


def test_shading_brighter_towards_light():
    cam = _cam()
    img = render_frame([[0, 0, 0]], [0.01], cam, light=(-1.0, 1.0, 1.0)).astype(float).sum(2)
    c = (149.5, 199.5)
    rr = 0.5 * 0.01 * cam.px_per_m
    upper_left = img[int(c[0] - rr), int(c[1] - rr)]
    lower_right = img[int(c[0] + rr), int(c[1] + rr)]
    assert upper_left > lower_right + 60
    img2 = render_frame([[0, 0, 0]], [0.01], cam, light=(1.0, -1.0, 1.0)).astype(float).sum(2)
    assert img2[int(c[0] + rr), int(c[1] + rr)] > img2[int(c[0] - rr), int(c[1] - rr)] + 60


def test_nearer_sphere_occludes():
    cam = _cam()
    red, blue = (0, 0, 255), (255, 0, 0)
    pos = np.array([[0.0, 0.01, 0.0], [0.004, -0.01, 0.0]])   # second is nearer (smaller y)
    for order in ([0, 1], [1, 0]):
        img = render_frame(pos[order], [0.006, 0.006], cam,
                           colors=np.array([red, blue], float)[order], light=(0, 0, 1), ambient=1.0)
        u, v, _, _ = cam.project([[0.002, 0, 0]])      # in the overlap
        px = img[int(round(v[0])), int(round(u[0]))]
        assert px[0] > 200 and px[2] < 50               # blue (the nearer) on top
    # intersecting spheres: the per-pixel sphere depth decides (the lens-shaped cut)
    pos = np.array([[0.0, 0.0, 0.0], [0.006, 0.0, 0.0]])
    img = render_frame(pos, [0.005, 0.005], cam, colors=np.array([red, blue], float),
                       light=(0, 0, 1), ambient=1.0)
    u, v, _, _ = cam.project([[0.0021, 0, 0], [0.0039, 0, 0]])
    assert img[int(v[0]), int(round(u[0]))][2] > 200   # nearer the red centre: red surface nearer
    assert img[int(v[1]), int(round(u[1]))][0] > 200


def test_floor_band_below_floor_line():
    cam = _cam()
    z0 = -0.01
    img = render_frame([[0.0, 0.0, z0 + 0.002]], [0.004], cam, floor_z=z0)
    row = 149.5 + 0.01 * cam.px_per_m                  # 189.5: floor line between rows 189, 190
    assert row == pytest.approx(cam.floor_row(z0)[0])
    assert np.all(img[191:, :] == np.array(FLOOR_BGR))
    assert np.all(img[:189, :5] == BG)
    # the sphere, partly below the line, is hidden there (table edge in front)
    u, _, _, _ = cam.project([[0.0, 0.0, 0.0]])
    assert np.all(img[195, int(u[0])] == np.array(FLOOR_BGR))
    assert not np.all(img[185, int(u[0])] == BG)
    # the vertical profile of the band edge gives the line to sub-pixel accuracy
    col = img[:, 10, 1].astype(float)
    frac = (col[188:192] - BG[1]) / (FLOOR_BGR[1] - BG[1])
    assert 190.0 - frac.sum() + 2.0 == pytest.approx(row + 0.5 - 0.0, abs=0.51)


def test_floor_from_plane_and_triangle_walls():
    sim = Simulation(domain_lo=(-0.05, -0.05, 0.0), domain_hi=(0.05, 0.05, 0.1))
    steel = sim.add_material(Material("steel", rigid=True))
    sim.walls.add(geometry.PLANE, geometry.plane_row((0, 0, 0.01), (0, 0, 1)), steel)
    sim.walls.add(geometry.PLANE, geometry.plane_row((0.04, 0, 0), (-1, 0, 0)), steel)
    tri = np.array([[[-0.02, 0.0, 0.05], [0.02, 0.0, 0.05], [0.0, 0.0, 0.03]]])
    sim.walls.add_mesh(tri, steel)
    cam = _cam(center=(0, 0, 0.04), width_m=0.1)
    img = render_frame(np.zeros((0, 3)), np.zeros(0), cam, walls=sim.walls)
    u, v, _, _ = cam.project([[0.0, 0.0, 0.045], [0.0, 0.0, 0.006], [0.03, 0, 0.045]])
    assert img[int(v[0]), int(u[0])].mean() < 80          # dark hopper triangle
    assert np.all(img[int(v[1]), int(u[1])] == np.array(FLOOR_BGR))
    assert np.all(img[int(v[2]), int(u[2])] == BG)
    # a wall nearer than a sphere hides it, one behind it does not
    img2 = render_frame([[0.0, 0.01, 0.045]], [0.003], cam, walls=sim.walls)
    img3 = render_frame([[0.0, -0.01, 0.045]], [0.003], cam, walls=sim.walls)
    assert np.array_equal(img2[int(v[0]), int(u[0])], img[int(v[0]), int(u[0])])
    assert not np.array_equal(img3[int(v[0]), int(u[0])], img[int(v[0]), int(u[0])])


def test_polygon_dict_walls_and_alpha():
    cam = _cam()
    quad = np.array([[-0.02, 0.0, 0.01], [0.02, 0.0, 0.01], [0.02, 0.0, -0.01], [-0.02, 0.0, -0.01]])
    img = render_frame(np.zeros((0, 3)), np.zeros(0), cam,
                       walls=[{"polygon": quad, "color": (0, 200, 0), "outline": False}],
                       light=(0, 0, 1), ambient=1.0)
    m = np.all(img == (0, 200, 0), axis=2)
    assert abs(m.sum() - 0.04 * 0.02 * cam.px_per_m ** 2) / m.sum() < 0.03
    half = render_frame(np.zeros((0, 3)), np.zeros(0), cam,
                        walls=[{"polygon": quad, "color": (0, 0, 0), "alpha": 0.5, "outline": False}],
                        light=(0, 0, 1), ambient=1.0)
    assert abs(int(half[150, 200, 0]) - BG[0] // 2) <= 1


def test_colors_by_scalar_and_explicit():
    cam = _cam()
    pos = np.array([[-0.03, 0, 0], [0.0, 0, 0], [0.03, 0, 0]])
    kw = dict(light=(0, 0, 1), ambient=1.0)
    img = render_frame(pos, [0.005] * 3, cam, scalar=np.array([0.0, 0.5, 1.0]),
                       cmap=cv2.COLORMAP_JET, **kw)
    u, v, _, _ = cam.project(pos)
    lut = cv2.applyColorMap(np.arange(256, dtype=np.uint8).reshape(-1, 1), cv2.COLORMAP_JET)[:, 0]
    for k, t in enumerate([0, 128, 255]):
        assert np.abs(img[int(v[k]), int(round(u[k]))].astype(int) - lut[t]).max() <= 2
    img2 = render_frame(pos, [0.005] * 3, cam, scalar=np.array([5.0, 5.0, 10.0]), vmin=0, vmax=10,
                        cmap=cv2.COLORMAP_JET, **kw)
    assert np.abs(img2[int(v[0]), int(round(u[0]))].astype(int) - lut[128]).max() <= 2
    img3 = render_frame(pos, [0.005] * 3, cam, colors=(10, 20, 30), texture=0.0, **kw)
    assert np.array_equal(img3[int(v[2]), int(round(u[2]))], [10, 20, 30])
    with pytest.raises(ValueError, match="colors"):
        render_frame(pos, [0.005] * 3, cam, colors=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="scalar"):
        render_frame(pos, [0.005] * 3, cam, scalar=np.zeros(2))


def test_grain_texture_follows_ids_not_order():
    cam = _cam()
    pos = np.array([[-0.02, 0, 0], [0.02, 0, 0]])
    a = render_frame(pos, [0.005, 0.005], cam, ids=[7, 9])
    b = render_frame(pos[::-1], [0.005, 0.005], cam, ids=[9, 7])
    assert np.array_equal(a, b)


def test_camera_roll_and_perspective():
    cam = _cam(roll_deg=90.0)       # camera rolled counter-clockwise: world +x points down
    u, v, _, _ = cam.project([[0.01, 0, 0], [0, 0, 0.01]])
    assert u[0] == pytest.approx(199.5) and v[0] == pytest.approx(149.5 + 40.0)
    assert u[1] == pytest.approx(199.5 + 40.0) and v[1] == pytest.approx(149.5)
    persp = _cam(eye_distance=0.5)
    _, _, _, s_near = persp.project([[0, -0.1, 0]])
    _, _, _, s_far = persp.project([[0, 0.1, 0]])
    assert s_near[0] == pytest.approx(persp.px_per_m * 0.5 / 0.4)
    assert s_far[0] == pytest.approx(persp.px_per_m * 0.5 / 0.6)
    img = render_frame([[0, -0.1, 0]], [0.005], persp)
    area = np.pi * (0.005 * s_near[0]) ** 2
    assert abs(_mask(img).sum() - area) / area < 0.03


@pytest.mark.parametrize("kw, name", [(dict(image_size=(0, 10)), "image_size"),
                                      (dict(image_size=(10, -3)), "image_size"),
                                      (dict(width_m=0.0), "width_m"),
                                      (dict(view_dir=(0, 0, 1)), "up"),
                                      (dict(eye_distance=-1.0), "eye_distance")])
def test_camera_bad_arguments(kw, name):
    with pytest.raises(ValueError, match=name):
        _cam(**kw)


def _pile_sim():
    sim = Simulation(domain_lo=(-0.03, -0.01, 0.0), domain_hi=(0.03, 0.01, 0.06), record_every=50)
    sand = sim.add_material(Material("sand", density=2500.0, youngs=5e6, poisson=0.3))
    steel = sim.add_material(Material("steel", rigid=True))
    law = ContactLaw("hertz", restitution=0.3, friction=0.5)
    sim.set_contact(sand, sand, law)
    sim.set_contact(sand, steel, law)
    sim.walls.add(geometry.PLANE, geometry.plane_row((0, 0, 0), (0, 0, 1)), steel)
    x = np.linspace(-0.01, 0.01, 5)
    pos = np.array([[a, 0.0, z] for a in x for z in (0.01, 0.016)])
    sim.add_particles(pos, np.full(len(pos), 0.002), sand)
    return sim


def test_video_recorder_during_run(tmp_path):
    sim = _pile_sim()
    cam = Camera(center=(0, 0, 0.02), width_m=0.06, image_size=(320, 240))
    path = tmp_path / "run.mp4"
    frames = tmp_path / "frames"
    with VideoRecorder(path, cam, fps=10, every_s=0.004, frames_dir=frames) as rec:
        rec(sim)                                          # t = 0 frame
        sim.run(duration=0.02, callback=rec)
    n = rec.n_frames
    assert n >= 5
    cap = cv2.VideoCapture(str(path))
    got = 0
    while True:
        ok, fr = cap.read()
        if not ok:
            break
        assert fr.shape == (240, 320, 3)
        got += 1
    cap.release()
    assert got == n
    meta = json.loads(open(sidecar_path(path)).read())
    assert sidecar_path(path).endswith("run.mp4.json")
    assert meta["n_frames"] == n and len(meta["frame_times_s"]) == n
    t = np.array(meta["frame_times_s"])
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert np.all(t >= 0.004 * np.arange(n) - 1e-9)           # first record at/after each due time
    assert meta["fps"] == 10 and meta["px_per_m"] == pytest.approx(cam.px_per_m)
    assert meta["floor_z_m"] == 0.0 and meta["camera"]["image_size"] == [320, 240]
    pngs = sorted(os.listdir(frames))
    assert pngs[0] == "frame_00000.png" and len(pngs) == n
    first = cv2.imread(str(frames / pngs[0]))
    assert np.array_equal(first, render_simulation(_pile_sim(), cam))   # lossless t = 0 frame
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".tmp_")]


def test_video_add_frame_count(tmp_path):
    cam = Camera(width_m=0.05, image_size=(160, 120))
    path = tmp_path / "still.mp4"
    rec = VideoRecorder(path, cam, fps=25, every_s=0.01)
    for k in range(7):
        rec.add_frame(render_frame([[0.001 * k, 0, 0.05]], [0.004], cam), 0.01 * k)
    assert not path.exists()                              # only after close (atomic)
    rec.close()
    cap = cv2.VideoCapture(str(path))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 7
    assert int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)) == 160
    assert int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) == 120
    cap.release()
    with pytest.raises(ValueError, match="closed"):
        rec.add_frame(np.zeros((120, 160, 3), np.uint8), 1.0)


@pytest.mark.parametrize("kw, name", [(dict(fps=0), "fps"), (dict(fps=-5), "fps"),
                                      (dict(fps=float("nan")), "fps"),
                                      (dict(every_s=0), "every_s")])
def test_video_bad_arguments(tmp_path, kw, name):
    args = dict(path=tmp_path / "a.mp4", camera=Camera(), fps=30, every_s=0.01)
    args.update(kw)
    with pytest.raises(ValueError, match=name):
        VideoRecorder(**args)


def test_video_bad_path(tmp_path):
    with pytest.raises(ValueError, match="path"):
        VideoRecorder(tmp_path / "missing" / "a.mp4", Camera(), fps=30, every_s=0.01)
    with pytest.raises(ValueError, match="path"):
        VideoRecorder(tmp_path / "a.txt", Camera(), fps=30, every_s=0.01)
    # a folder nobody can write in, root included (CI runs as root, which a chmod 0o500 folder
    # does not stop): procfs refuses new entries in /proc/self whatever the caller's rights
    assert not os.access("/proc/self", os.W_OK)
    with pytest.raises(ValueError, match="path"):
        VideoRecorder("/proc/self/a.mp4", Camera(), fps=30, every_s=0.01)
    if os.geteuid() != 0:                                 # and a chmod-ed folder for the others
        ro = tmp_path / "ro"
        ro.mkdir()
        os.chmod(ro, 0o500)
        try:
            with pytest.raises(ValueError, match="path"):
                VideoRecorder(ro / "a.mp4", Camera(), fps=30, every_s=0.01)
        finally:
            os.chmod(ro, 0o700)
    with pytest.raises(ValueError, match="image"):
        rec = VideoRecorder(tmp_path / "b.mp4", Camera(image_size=(64, 48)), fps=30, every_s=0.01)
        rec.add_frame(np.zeros((10, 10, 3), np.uint8), 0.0)


def test_zbuffer_matches_brute_force():
    """The culled, banded splatting gives exactly the per-pixel nearest sphere surface."""
    rng = np.random.default_rng(3)
    cam = Camera(center=(0, 0, 0), width_m=0.05, image_size=(203, 157))
    n = 300
    pos = np.c_[rng.uniform(-0.025, 0.025, n), rng.uniform(-0.02, 0.02, n),
                rng.uniform(-0.02, 0.02, n)]
    rad = rng.uniform(0.001, 0.005, n)
    _, depth = render_frame(pos, rad, cam, return_depth=True)
    u, v, d, s = cam.project(pos)
    jj, ii = np.meshgrid(np.arange(203), np.arange(157))
    ref = np.full((157, 203), np.inf)
    for k in range(n):
        q = ((jj - u[k]) ** 2 + (ii - v[k]) ** 2) / (rad[k] * s[k]) ** 2
        z = np.where(q <= 1, d[k] - rad[k] * np.sqrt(np.clip(1 - q, 0, 1)), np.inf)
        ref = np.minimum(ref, z)
    assert np.array_equal(np.isinf(depth), np.isinf(ref))
    fin = np.isfinite(ref)
    assert np.abs(depth[fin] - ref[fin]).max() < 1e-8

"""Synthetic hopper-test frames and videos with known ground truth.

The scene follows the project's side-view convention (see
``studies/vision_accuracy/README.md``):

* a wall (background) above a horizontal floor line (a table edge), the table
  surface below it, in a different tone;
* a trapezoidal hopper near the top centre, its outlet above the floor, held
  by an optional rig (two posts and a cross-bar);
* a pile on the floor whose side-view upper profile is built from two straight
  flanks of known angles, joined by a rounded tip (soft minimum) and ending in
  a toe (soft plus) at the floor, with a small grain-scale roughness;
* an optional ArUco marker of known size on the wall.

Heights are written in the *scene* frame (floor horizontal, before the camera
degradations).  With ``h(x)`` the profile height above the floor::

    sL = (x - xL) tan(aL),  sR = (xR - x) tan(aR)          straight flanks
    s  = -tau_tip * log(exp(-sL/tau_tip) + exp(-sR/tau_tip))   rounded tip
    h  = tau_toe * log(1 + exp(s/tau_toe))                  toe

so the flank angles are exact away from the tip and the toe.

Degradations (:class:`Degradations`), each with a strength parameter, applied
in this order: the pile's own cast shadow on the background and the shading
of its far flank (:mod:`calib.vision.synthetic_shadow`), lighting gradient and soft
shadow band (multiplicative, scene frame), motion blur of the falling stream, camera tilt and a perspective
homography (one warp; optionally also a pinhole camera turned about its
centre, ``camera_pitch_deg``/``camera_yaw_deg``), Gaussian sensor noise, JPEG
compression.  Videos add
the codec's own compression (mp4v for ``.mp4``, MJPG for ``.avi``).

Everything is seeded: the same arguments give the same pixels.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
from dataclasses import dataclass

import cv2
import numpy as np

from calib.vision.synthetic_shadow import cast_shadow_map, self_shade_factor

__all__ = [
    "Scene",
    "Degradations",
    "render_still",
    "write_video",
    "pile_profile",
    "camera_rotation_homography",
]


@dataclass
class Scene:
    """Geometry and tones of a synthetic hopper test (pixels unless noted)."""

    width: int = 960
    height: int = 540
    angle_left_deg: float = 32.0
    angle_right_deg: float = 32.0
    pile_height_frac: float | None = None  # of image height; None -> auto fit
    pile_center_frac: float = 0.5  # x of the apex, fraction of width
    floor_frac: float = 0.80  # y of the floor line, fraction of height
    tip_round: float = 0.07  # tau_tip as a fraction of pile height
    toe_round: float = 0.05  # tau_toe as a fraction of pile height
    roughness_px: float = 0.5  # std of grain-scale bumps on the profile
    material: str = "dark"  # "dark" or "light"
    hopper: bool = True
    rig: bool = False
    marker: bool = False
    marker_size_m: float = 0.06
    frame_width_m: float = 0.8  # physical width spanned by the image
    seed: int = 0

    @property
    def px_per_m(self) -> float:
        return self.width / self.frame_width_m

    @property
    def floor_y(self) -> float:
        return self.floor_frac * self.height

    def pile_height_px(self) -> float:
        """Height of the straight-flank triangle (before tip rounding)."""
        cot = 1.0 / np.tan(np.radians(self.angle_left_deg)) + 1.0 / np.tan(
            np.radians(self.angle_right_deg)
        )
        if self.pile_height_frac is not None:
            return self.pile_height_frac * self.height
        # fit the base inside 56 % of the width and below the hopper outlet
        return float(min(0.30 * self.height, 0.56 * self.width / cot))


@dataclass
class Degradations:
    """Camera and scene degradations; 0 disables each one.

    Strength 1.0 is the "realistic" level used in the accuracy tests.
    """

    tilt_deg: float = 0.0  # camera roll, degrees (realistic: 3)
    perspective: float = 0.0  # keystone: corner shift as fraction of size (realistic: 0.03)
    lighting: float = 0.0  # gradient depth (realistic: 0.35 => +-35 % across frame)
    shadow: float = 0.0  # soft shadow darkening (realistic: 0.3)
    noise_sigma: float = 0.0  # Gaussian noise std, grey levels (realistic: 6)
    jpeg_quality: int = 0  # 0 = off, else JPEG quality (realistic: 60)
    motion_blur_px: int = 0  # vertical blur length of the falling stream (realistic: 25)
    portrait: bool = False  # swap width and height of the frame
    # pinhole camera turned about its centre (a physical keystone, unlike the corner-shift
    # ``perspective`` above): pitch about the image x axis, yaw about the image y axis, focal
    # length as a fraction of the frame's long side, principal point at the frame centre
    camera_pitch_deg: float = 0.0
    camera_yaw_deg: float = 0.0
    focal_frac: float = 1.0
    lighting_dir: float = 1.0  # +1: the gradient brightens to the right, -1: to the left
    # the pile's own cast shadow (:mod:`calib.vision.synthetic_shadow`): depth (fraction of the light
    # blocked; 0 = off), displacement (fractions of the pile height, dx > 0: shadow right of the
    # pile, dy > 0: downwards, onto the floor), penumbra (Gaussian sigma / pile height)
    cast_shadow: float = 0.0
    cast_shadow_dx: float = 0.3
    cast_shadow_dy: float = 0.1
    cast_shadow_soft: float = 0.05
    cast_shadow_stretch: float = 1.4  # lamp ~45 deg off the camera axis
    self_shade: float = 0.0  # darkening of the flank turned away from the lamp

    @classmethod
    def realistic(cls, **over) -> "Degradations":
        d = cls(
            tilt_deg=3.0,
            perspective=0.03,
            lighting=0.35,
            shadow=0.3,
            noise_sigma=6.0,
            jpeg_quality=60,
            motion_blur_px=25,
        )
        return dataclasses.replace(d, **over)


# ----------------------------------------------------------------------------
# geometry
# ----------------------------------------------------------------------------


def pile_profile(scene: Scene, x: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """Height above floor of the pile's upper profile at columns ``x``.

    ``scale`` (0..1] shrinks the pile self-similarly (same angles), used for
    a growing pile in videos.
    """
    hp = scene.pile_height_px() * scale
    aL = np.radians(scene.angle_left_deg)
    aR = np.radians(scene.angle_right_deg)
    # pile_center_frac places the middle of the base; the apex sits off it
    # for an asymmetric pile
    xc = scene.pile_center_frac * scene.width + 0.5 * (1 / np.tan(aL) - 1 / np.tan(aR)) * scene.pile_height_px()
    xL = xc - hp / np.tan(aL)
    xR = xc + hp / np.tan(aR)
    sL = (x - xL) * np.tan(aL)
    sR = (xR - x) * np.tan(aR)
    tt = max(scene.tip_round * hp, 1e-6)
    s = -tt * np.logaddexp(-sL / tt, -sR / tt)
    tf = max(scene.toe_round * hp, 1e-6)
    return tf * np.logaddexp(0.0, s / tf)


def _truth(scene: Scene) -> dict:
    hp = scene.pile_height_px()
    aL = np.radians(scene.angle_left_deg)
    aR = np.radians(scene.angle_right_deg)
    x = np.linspace(0, scene.width, 8 * scene.width)
    h = pile_profile(scene, x)
    out = {
        "repose_angle_left_deg": scene.angle_left_deg,
        "repose_angle_right_deg": scene.angle_right_deg,
        "repose_angle_deg": 0.5 * (scene.angle_left_deg + scene.angle_right_deg),
        "pile_height_px": float(h.max()),
        # base width between the straight flank lines at the floor
        "pile_base_width_px": float(hp / np.tan(aL) + hp / np.tan(aR)),
        "px_per_m": scene.px_per_m,
    }
    if scene.hopper:
        hp = _hopper_poly(scene)
        out["hopper_rim_width_px"] = float(hp[1, 0] - hp[0, 0])
        out["hopper_rim_width_m"] = float(hp[1, 0] - hp[0, 0]) / scene.px_per_m
    return out


def _hopper_poly(scene: Scene) -> np.ndarray:
    W, H = scene.width, scene.height
    xc = scene.pile_center_frac * W
    top_y = 0.06 * H
    out_y = scene.floor_y - scene.pile_height_px() * 1.25 - 0.04 * H
    out_y = min(max(out_y, top_y + 0.12 * H), top_y + 0.30 * H)
    top_hw = 0.11 * W if W >= H else 0.16 * W
    out_hw = 0.018 * W if W >= H else 0.03 * W
    return np.array(
        [[xc - top_hw, top_y], [xc + top_hw, top_y], [xc + out_hw, out_y], [xc - out_hw, out_y]],
        np.float64,
    )


def camera_rotation_homography(W: int, H: int, pitch_deg: float, yaw_deg: float, focal_frac: float = 1.0):
    """Image-to-image homography of a pinhole camera (square pixels, principal
    point at the frame centre, focal length ``focal_frac * max(W, H)``) turned by
    ``pitch`` about its x axis and ``yaw`` about its y axis: ``K R K^-1``, preceded
    by the shift in the scene plane (a camera translation parallel to it) that
    keeps the scene point seen at the frame centre there."""
    f = focal_frac * max(W, H)
    K = np.array([[f, 0, W / 2.0], [0, f, H / 2.0], [0, 0, 1.0]])
    a, b = np.radians(pitch_deg), np.radians(yaw_deg)
    Rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    Ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    G = K @ Rx @ Ry @ np.linalg.inv(K)
    q = np.linalg.solve(G, [W / 2.0, H / 2.0, 1.0])
    q = q[:2] / q[2]
    return G @ np.array([[1, 0, q[0] - W / 2.0], [0, 1, q[1] - H / 2.0], [0, 0, 1.0]])


def _tones(scene: Scene):
    if scene.material == "dark":
        return dict(wall=(178, 182, 186), table=(118, 122, 130), mat=(62, 66, 72), hopper=(40, 42, 46))
    if scene.material == "light":
        return dict(wall=(96, 98, 100), table=(58, 60, 64), mat=(205, 212, 218), hopper=(150, 155, 160))
    raise ValueError("material must be 'dark' or 'light'")


def _fill(img: np.ndarray, pts: np.ndarray, color) -> None:
    """Anti-aliased polygon fill with 1/16 px vertex precision."""
    p = np.round(np.asarray(pts) * 16).astype(np.int32).reshape(-1, 1, 2)
    cv2.fillPoly(img, [p], color, lineType=cv2.LINE_AA, shift=4)


def _fill_exact(img: np.ndarray, pts: np.ndarray, color, ss: int = 8) -> None:
    """Polygon fill with area coverage (8x8 supersampling; pixel (i, j) covers
    [j-0.5, j+0.5] x [i-0.5, i+0.5]), so the drawn object has exactly its nominal
    size -- unlike ``_fill`` (OpenCV's anti-aliased fill extends each edge by
    about 0.9 px).  Used for the hopper, whose rim width is a scale reference."""
    pts = np.asarray(pts, float)
    H, W = img.shape[:2]
    x0, y0 = max(int(np.floor(pts[:, 0].min())) - 1, 0), max(int(np.floor(pts[:, 1].min())) - 1, 0)
    x1, y1 = min(int(np.ceil(pts[:, 0].max())) + 2, W), min(int(np.ceil(pts[:, 1].max())) + 2, H)
    if x1 <= x0 or y1 <= y0:
        return
    big = np.zeros(((y1 - y0) * ss, (x1 - x0) * ss), np.uint8)
    q = ((pts - [x0, y0] + 0.5) * ss - 0.5) * 16
    cv2.fillPoly(big, [np.round(q).astype(np.int32).reshape(-1, 1, 2)], 255, lineType=cv2.LINE_8, shift=4)
    a = big.reshape(y1 - y0, ss, x1 - x0, ss).mean((1, 3)).astype(np.float32) / 255.0
    sub = img[y0:y1, x0:x1]
    col = np.asarray(color, np.float32)
    if sub.ndim == 3:
        sub[:] = sub * (1 - a[..., None]) + col * a[..., None]
    else:
        sub[:] = sub * (1 - a) + col * a


class _Renderer:
    """Pre-computes the static layers of a scene; renders frames fast."""

    def __init__(self, scene: Scene, deg: Degradations):
        if deg.portrait and scene.width > scene.height:
            scene = dataclasses.replace(scene, width=scene.height, height=scene.width)
        self.scene = scene
        self.deg = deg
        W, H = scene.width, scene.height
        rng = np.random.default_rng(scene.seed)
        tones = _tones(scene)
        self.tones = tones
        fy = scene.floor_y
        bg = np.empty((H, W, 3), np.float32)
        bg[:] = tones["wall"]
        bg[int(np.ceil(fy)):] = tones["table"]
        # sub-pixel floor edge
        r0 = int(np.floor(fy))
        a = fy - r0
        bg[r0] = (1 - a) * np.float32(tones["table"]) + a * np.float32(tones["wall"])
        # faint wall texture
        bg += cv2.GaussianBlur(rng.normal(0, 3.0, (H, W)).astype(np.float32), (0, 0), 3)[..., None]
        if scene.rig:
            post = (70, 70, 74) if scene.material == "dark" else (40, 40, 44)
            pw = 0.014 * W
            for xp in (0.045 * W, 0.955 * W - pw):
                _fill(bg, [[xp, 0.02 * H], [xp + pw, 0.02 * H], [xp + pw, fy], [xp, fy]], post)
            _fill(bg, [[0.045 * W, 0.02 * H], [0.955 * W, 0.02 * H], [0.955 * W, 0.045 * H], [0.045 * W, 0.045 * H]], post)
        self.hopper = _hopper_poly(scene)
        if scene.hopper:
            hp = self.hopper
            xc = 0.5 * (hp[0, 0] + hp[1, 0])
            if scene.rig:
                for dx in (-0.6, 0.6):
                    xr = xc + dx * (hp[1, 0] - xc)
                    _fill(bg, [[xr - 2, 0.045 * H], [xr + 2, 0.045 * H], [xr + 2, hp[0, 1]], [xr - 2, hp[0, 1]]], (60, 60, 60))
        if scene.marker:
            side = scene.marker_size_m * scene.px_per_m
            d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
            n = int(round(side))
            mk = cv2.aruco.generateImageMarker(d, 7, n).astype(np.float32)
            x0 = int(0.09 * W)
            y0 = int(0.30 * H) if W >= H else int(0.25 * H)
            q = max(4, n // 6)
            bg[y0 - q : y0 + n + q, x0 - q : x0 + n + q] = 250
            bg[y0 : y0 + n, x0 : x0 + n] = mk[..., None] * (240 / 255.0) + 10
            self.marker_px = float(n)
        # material texture (static grains)
        g = rng.normal(0, 1, (H, W)).astype(np.float32)
        self.mat_tex = np.float32(tones["mat"]) + 14 * cv2.GaussianBlur(g, (0, 0), 1.0)[..., None]
        # profile roughness, per column (grain scale ~ 3 px)
        rough = cv2.GaussianBlur(rng.normal(0, 1, (1, W * 4)).astype(np.float32), (0, 0), 6).ravel()
        rough *= scene.roughness_px / max(rough.std(), 1e-9)
        self.rough_x = np.arange(W * 4) / 4.0
        self.rough = rough
        self.bg = bg
        xs = np.arange(0, W, 0.25)
        self.apex_x = float(xs[np.argmax(pile_profile(scene, xs))])
        self.shade = self_shade_factor(W, self.apex_x, 0.1 * scene.pile_height_px(),
                                       1 if deg.cast_shadow_dx >= 0 else -1, deg.self_shade)[None, :, None]
        # lighting field (scene frame)
        yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
        light = np.ones((H, W), np.float32)
        if deg.lighting:
            light *= 1.0 + deg.lighting * (0.75 * deg.lighting_dir * (2 * xx / W - 1) + 0.25 * (2 * yy / H - 1))
            r2 = ((xx - 0.3 * W) ** 2 + (yy - 0.3 * H) ** 2) / (W * W + H * H)
            light *= 1.0 - deg.lighting * 0.5 * r2
        if deg.shadow:
            sh = np.zeros((H, W), np.float32)
            # diagonal band cast by a rig part, crossing the right flank
            xc = scene.pile_center_frac * W
            _fill(sh, [[xc + 0.05 * W, 0], [xc + 0.17 * W, 0], [xc + 0.30 * W, fy], [xc + 0.18 * W, fy]], 1.0)
            sh = cv2.GaussianBlur(sh, (0, 0), 0.015 * max(W, H))
            light *= 1.0 - deg.shadow * sh
        self.light = light[..., None]
        # geometric warp: tilt about the centre + keystone
        cx, cy = W / 2.0, H / 2.0
        R = cv2.getRotationMatrix2D((cx, cy), deg.tilt_deg, 1.0)
        Rh = np.vstack([R, [0, 0, 1]])
        p = deg.perspective
        src = np.float32([[0, 0], [W, 0], [W, H], [0, H]])
        dst = np.float32([[p * W, p * 0.3 * H], [W - p * W, 0], [W, H], [0, H - p * 0.5 * H]])
        P = cv2.getPerspectiveTransform(src, dst)
        self.M = (P @ Rh) if (p or deg.tilt_deg) else None
        if deg.camera_pitch_deg or deg.camera_yaw_deg:
            self.M = camera_rotation_homography(W, H, deg.camera_pitch_deg, deg.camera_yaw_deg,
                                                deg.focal_frac) @ (np.eye(3) if self.M is None else self.M)

    def _lit_toe(self, scale: float) -> float:
        """Column of the toe of the flank facing the lamp (the cast shadow's stretch keeps it)."""
        x = np.arange(0, self.scene.width, 0.5)
        on = x[pile_profile(self.scene, x, max(scale, 1e-3)) > 0.5]
        if on.size == 0:
            return self.apex_x
        return float(on[0] if self.deg.cast_shadow_dx >= 0 else on[-1])

    # ------------------------------------------------------------------
    def frame(self, scale: float, flowing: bool, hopper_fill: float, rng: np.random.Generator) -> np.ndarray:
        sc, deg = self.scene, self.deg
        W, H = sc.width, sc.height
        fy = sc.floor_y
        img = self.bg.copy()
        if sc.hopper:
            hp = self.hopper
            _fill_exact(img, hp, self.tones["hopper"])
            if hopper_fill > 0:
                # material inside, below a level that drops as it empties
                inner = hp.copy()
                inner[:2, 1] += 0.01 * H
                inner[0, 0] += 0.012 * W
                inner[1, 0] -= 0.012 * W
                ytop, ybot = inner[0, 1], inner[2, 1]
                lev = ybot - (ybot - ytop) * np.sqrt(hopper_fill)
                t = (lev - ytop) / max(ybot - ytop, 1e-9)
                xl = inner[0, 0] + t * (inner[3, 0] - inner[0, 0])
                xr = inner[1, 0] + t * (inner[2, 0] - inner[1, 0])
                _fill(img, [[xl, lev], [xr, lev], inner[2], inner[3]], self.tones["mat"])
            # metallic highlight
            _fill(img, [hp[0] + [0.02 * W, 0], hp[0] + [0.03 * W, 0], hp[3] + [0.004 * W, 0], hp[3]], (120, 122, 126))
        if scale > 0:
            x = np.arange(0, W, 0.5)
            h0 = pile_profile(sc, x, scale)
            h = h0 + np.interp(x, self.rough_x, self.rough) * np.clip(h0 / 3.0 - 0.5, 0.0, 1.0)
            keep = h > 0.05
            if keep.sum() > 2:
                xs, hs = x[keep], h[keep]
                pts = np.concatenate([np.c_[xs, fy - hs], [[xs[-1], fy], [xs[0], fy]]])
                alpha = np.zeros((H, W), np.float32)
                _fill(alpha, pts, 1.0)
                a = alpha[..., None]
                if deg.cast_shadow:
                    sh = cast_shadow_map(alpha, sc.pile_height_px() * scale, fy, self._lit_toe(scale), deg.cast_shadow_dx,
                                         deg.cast_shadow_dy, deg.cast_shadow_soft, deg.cast_shadow_stretch)
                    img = img * (1.0 - deg.cast_shadow * sh)[..., None]
                img = img * (1 - a) + (self.mat_tex * self.shade if deg.self_shade else self.mat_tex) * a
        if flowing and sc.hopper:
            hp = self.hopper
            xc = 0.5 * (hp[2, 0] + hp[3, 0])
            sw = 0.7 * (hp[2, 0] - hp[3, 0])
            top = hp[2, 1]
            bot = fy - pile_profile(sc, np.array([xc]), max(scale, 1e-3))[0] + 2
            st = np.zeros((H, W), np.float32)
            _fill(st, [[xc - sw / 2, top], [xc + sw / 2, top], [xc + sw / 2, bot], [xc - sw / 2, bot]], 1.0)
            grains = (rng.random((H, W)) < 0.35).astype(np.float32)
            st = st * (0.55 + 0.45 * grains)
            if deg.motion_blur_px > 1:
                k = np.ones((int(deg.motion_blur_px), 1), np.float32) / int(deg.motion_blur_px)
                st = cv2.filter2D(st, -1, k)
            a = np.clip(st, 0, 1)[..., None]
            img = img * (1 - a) + np.float32(self.tones["mat"]) * a
        img = img * self.light
        if self.M is not None:
            img = cv2.warpPerspective(img, self.M, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        if deg.noise_sigma:
            img = img + rng.normal(0, deg.noise_sigma, img.shape).astype(np.float32)
        out = np.clip(img + 0.5, 0, 255).astype(np.uint8)
        if deg.jpeg_quality:
            ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(deg.jpeg_quality)])
            out = cv2.imdecode(buf, cv2.IMREAD_COLOR)
        return out


def render_still(scene: Scene | None = None, deg: Degradations | None = None, seed: int | None = None):
    """Render the final (settled) pile. Returns ``(bgr_uint8, truth_dict)``."""
    scene = scene or Scene()
    deg = deg or Degradations()
    if seed is not None:
        scene = dataclasses.replace(scene, seed=seed)
    r = _Renderer(scene, deg)
    rng = np.random.default_rng(scene.seed + 1)
    img = r.frame(1.0, False, 0.0, rng)
    truth = _truth(r.scene)
    if scene.marker:
        truth["marker_px"] = r.marker_px
    return img, truth


def write_video(
    path: str,
    scene: Scene | None = None,
    deg: Degradations | None = None,
    fps: float = 30.0,
    n_frames: int = 60,
    onset_frame: int = 10,
    end_frame: int = 40,
    no_flow: bool = False,
) -> dict:
    """Write a hopper-test video; returns its truth.

    Frames ``< onset_frame``: empty floor, full hopper.  Frames
    ``onset_frame..end_frame`` (inclusive): the stream falls and the pile grows
    (area linear in time, so height ~ sqrt of the discharged fraction).  Frames
    ``> end_frame``: static final pile, empty hopper, no stream.  ``.mp4`` is
    written with mp4v, ``.avi`` with MJPG.  The file is written atomically.
    """
    scene = scene or Scene()
    deg = deg or Degradations()
    r = _Renderer(scene, deg)
    W, H = r.scene.width, r.scene.height
    ext = os.path.splitext(path)[1].lower()
    fourcc = {".mp4": "mp4v", ".avi": "MJPG"}.get(ext)
    if fourcc is None:
        raise ValueError("video path must end in .mp4 or .avi")
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(suffix=ext, dir=d)
    os.close(fd)
    try:
        vw = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*fourcc), fps, (W, H))
        if not vw.isOpened():
            raise RuntimeError(f"cannot open VideoWriter for {path}")
        rng = np.random.default_rng(scene.seed + 2)
        for k in range(n_frames):
            if no_flow or k < onset_frame:
                m, flowing = 0.0, False
            elif k <= end_frame:
                m, flowing = (k - onset_frame + 1) / (end_frame - onset_frame + 1), True
            else:
                m, flowing = 1.0, False
            vw.write(r.frame(np.sqrt(m), flowing, 1.0 - m, rng))
        vw.release()
        um = os.umask(0)
        os.umask(um)
        os.chmod(tmp, 0o666 & ~um)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    truth = _truth(r.scene)
    truth.update(
        fps=fps,
        frame_count=n_frames,
        onset_frame=None if no_flow else onset_frame,
        end_frame=None if no_flow else end_frame,
        flow_onset_s=None if no_flow else onset_frame / fps,
        flow_end_s=None if no_flow else end_frame / fps,
    )
    if scene.marker:
        truth["marker_px"] = r.marker_px
    return truth

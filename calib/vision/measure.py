"""Hopper-test measurement pipeline: angle of repose, pile size, flow timing.

Public entry points
-------------------
* :func:`measure_image` - any BGR/RGB/grey ``uint8`` array (a still, or a
  frame rendered by the future DEM renderer: this is the hook for the
  vision-vs-geometry check, pending until the renderer exists);
* :func:`measure_video` - a video file (MP4/AVI/anything OpenCV decodes);
* :func:`write_audit` - the annotated audit image.

Pipeline (details in each module and in ``studies/vision_accuracy/README.md``):
floor line (:mod:`calib.vision.floor`) -> background model + relative-contrast
segmentation (:mod:`calib.vision.segment`) -> perspective correction from vertical
and horizontal reference edges (:mod:`calib.vision.perspective`) -> upper contour in
the corrected floor frame and robust flank fits (:mod:`calib.vision.flanks`) -> scale
(:mod:`calib.vision.scale`: user, ArUco marker or the hopper's top rim); for
videos, flow events and discharge curve (:mod:`calib.vision.flow`) and the final
angle on the temporal mean of all frames after the flow stopped, with the
scatter of individual post-flow frames added to the uncertainty.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass, field

import cv2
import numpy as np
from dem.util.files import atomic_open

from calib.errors import FlowNotStoppedError, InputError, MeasurementError, NoFlowError
from calib.vision.flanks import PileGeometry, fit_flanks
from calib.vision.floor import detect_floor
from calib.vision.flow import FlowTracker
from calib.vision.perspective import Rectification, rectify
from calib.vision.scale import check_scale_args, hopper_rim_width_px, resolve_scale
from calib.vision.shadow import ShadowCheck, detect_shadow, spare_tip
from calib.vision.flank_checks import FLANK_SCATTER_DEG, check_flanks, widen_uncertainty
from calib.vision.segment import contrast, illumination_model, segment_pile, to_gray
from calib.vision.video_io import as_bgr, iter_frames, open_video, read_image

__all__ = ["MeasurementResult", "measure_image", "measure_video", "measure_file", "write_audit", "atomic_write_bytes"]


@dataclass
class MeasurementResult:
    repose_angle_left_deg: float
    repose_angle_right_deg: float
    repose_angle_deg: float
    repose_angle_uncertainty_deg: float
    pile_height_px: float
    pile_base_width_px: float
    pile_height_m: float | None
    pile_base_width_m: float | None
    px_per_m: float | None
    scale_source: str | None
    frames_used: list
    flowed: bool | None
    flow_onset_s: float | None
    flow_end_s: float | None
    discharge_duration_s: float | None
    discharge_curve: dict | None
    fps: float | None
    frame_count: int
    floor_tilt_deg: float
    material_polarity: str
    source: str | None = None
    perspective: str | None = None  # perspective correction applied ("vertical+horizontal", ...) or why not
    perspective_correction_deg: float = 0.0  # mean angle change made by the perspective correction
    shadow_check: str | None = None  # cast-shadow removal (calib.shadow): what was done, or why not
    flank_checks: dict | None = None  # per flank: edge_contrast, grain_score_inside (calib.flank_checks)
    warnings: list = field(default_factory=list)  # why the uncertainty was widened, one line each
    # internals for the audit image (not serialised)
    _audit: dict = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if not f.name.startswith("_")}
        _check_finite(d)
        return d

    def to_json(self, indent=2) -> str:
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)


def _check_finite(obj, key="result"):
    if isinstance(obj, float) and not math.isfinite(obj):
        raise MeasurementError(f"measurement produced a non-finite value for {key}")
    if isinstance(obj, dict):
        for k, v in obj.items():
            _check_finite(v, k)
    if isinstance(obj, (list, tuple)):
        for v in obj:
            _check_finite(v, key)


def atomic_write_bytes(path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file beside it, then rename)."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)


def _geometry(gray, background, floor, polarity=None, lo=0.2, hi=0.7, rect=None, rect_img=None, perspective=True,
              colour=None, exclude=None):
    """Segment and fit.  ``rect``: a :class:`calib.vision.perspective.Rectification` to
    reuse; else one is estimated on ``rect_img`` (default ``gray``) when
    ``perspective`` is true.  ``colour``: ``(bgr, background_bgr)``, to find and
    remove the pile's cast shadow (:mod:`calib.vision.shadow`); ``exclude``: a shadow mask
    found before (the per-frame fits of a video reuse the final image's)."""
    d = contrast(gray, background)
    mask, pol, thr = segment_pile(d, floor, polarity, exclude=exclude)
    shadow = None
    kept = None
    if colour is not None:
        shadow = detect_shadow(colour[0], colour[1], gray, background, d, mask, pol, thr, floor)
        if shadow.shadow.any():
            kept = (mask, pol, thr)
            mask, pol, thr = segment_pile(d, floor, pol, thresh=thr, exclude=shadow.shadow)
            spared = spare_tip(shadow.shadow, mask, floor)
            if spared is not shadow.shadow:
                shadow.shadow = spared
                mask, pol, thr = segment_pile(d, floor, pol, thresh=thr, exclude=spared)
    if rect is None:
        if perspective:
            rect = rectify(gray if rect_img is None else rect_img, floor, mask)
        else:
            rect = Rectification(floor, "off", 0, 0, 0.0, [], [])
    geo = fit_flanks(mask, rect.floor, lo, hi, edge_img=(pol * d).astype(np.float32))
    if kept is not None:
        geo, mask, pol, thr, shadow = _keep_removal_if_flanks_agree(geo, (mask, pol, thr), kept, d, rect,
                                                                    lo, hi, shadow)
    return geo, mask, pol, thr, rect, d, shadow


#: a shadow removal is undone when it leaves the flanks this much (deg) further apart than without
SHADOW_WORSENS_DEG = 2.0


def _keep_removal_if_flanks_agree(geo, removed, kept, d, rect, lo, hi, shadow):
    """A cast shadow beside one flank makes the flanks disagree; removing it makes them agree.
    When the removal (``geo`` from the segmentation ``removed``: mask, polarity, threshold)
    instead leaves them more than :data:`SHADOW_WORSENS_DEG` further apart than the plain
    segmentation ``kept``, it took grains (e.g. an evenly lit rendered pile) and is undone;
    ``shadow.status`` says so. Returns ``(geo, mask, polarity, threshold, shadow)``."""
    mask0, pol0, thr0 = kept
    try:
        geo0 = fit_flanks(mask0, rect.floor, lo, hi, edge_img=(pol0 * d).astype(np.float32))
    except MeasurementError:
        return (geo, *removed, shadow)
    apart = abs(geo.left.angle_deg - geo.right.angle_deg)
    apart0 = abs(geo0.left.angle_deg - geo0.right.angle_deg)
    if apart <= apart0 + SHADOW_WORSENS_DEG:
        return (geo, *removed, shadow)
    undone = ShadowCheck(np.zeros_like(shadow.shadow), shadow.score, shadow.separation,
                         f"undone: removing {int(shadow.shadow.sum())} px left the flanks {apart:.1f} deg "
                         f"apart against {apart0:.1f} without")
    return geo0, mask0, pol0, thr0, undone



def _uncorrected_deg(geo: PileGeometry, rect, floor) -> float:
    """Mean flank angle of the fitted lines measured in the plain (tilt-only) floor frame."""
    if not rect.applied:
        return 0.5 * (geo.left.angle_deg + geo.right.angle_deg)
    out = []
    for F in (geo.left, geo.right):
        (cu, cv), (du, dv) = F.point, F.direction
        ts = (np.array(geo.window) * geo.height_px - cv) / dv
        x, y = rect.floor.from_floor_frame(cu + ts * du, cv + ts * dv)
        u, v = floor.to_floor_frame(x, y)
        out.append(math.degrees(math.atan2(abs(v[1] - v[0]), abs(u[1] - u[0]))))
    return 0.5 * (out[0] + out[1])


def _shadow_status(sh: ShadowCheck | None, mask) -> str:
    if sh is None:
        return "off"
    if sh.status == "applied":
        n = int(np.count_nonzero(sh.shadow))
        return f"applied: {n} px removed as shadow ({100.0 * n / max(int(np.count_nonzero(mask)), 1):.1f} % " \
               f"of the pile's area; cue separation {sh.separation:.1f})"
    return f"{sh.status} (cue separation {sh.separation:.1f})" if sh.status == "no shadow found" else sh.status


def _result(geo: PileGeometry, floor, pol, scale, source, extra_unc=0.0, rect=None, checks=None,
            shadow=None, flank_scatter_deg=FLANK_SCATTER_DEG, **kw):
    L, R = geo.left.angle_deg, geo.right.angle_deg
    unc = math.hypot(0.5 * math.hypot(geo.left_unc_deg, geo.right_unc_deg), extra_unc)
    warnings = []
    if checks is not None:
        unc, warnings, _ = widen_uncertainty(unc, L, R, checks, flank_scatter_deg)
    px_per_m, src = scale
    m = (lambda x: round(x / px_per_m, 6)) if px_per_m else (lambda x: None)
    return MeasurementResult(
        repose_angle_left_deg=round(L, 3),
        repose_angle_right_deg=round(R, 3),
        repose_angle_deg=round(0.5 * (L + R), 3),
        repose_angle_uncertainty_deg=round(unc, 3),
        pile_height_px=round(geo.height_px, 2),
        pile_base_width_px=round(geo.base_width_px, 2),
        pile_height_m=m(geo.height_px),
        pile_base_width_m=m(geo.base_width_px),
        px_per_m=None if px_per_m is None else round(px_per_m, 4),
        scale_source=src,
        floor_tilt_deg=round(floor.tilt_deg, 3),
        material_polarity="light" if pol > 0 else "dark",
        source=source,
        perspective=None if rect is None else rect.status,
        perspective_correction_deg=0.0 if rect is None else round(0.5 * (L + R) - _uncorrected_deg(geo, rect, floor), 3),
        shadow_check=shadow,
        flank_checks=checks,
        warnings=warnings,
        **kw,
    )


def measure_image(img, px_per_m=None, marker_size_m=None, aruco_dict="DICT_4X4_50",
                  require_scale=False, window=(0.2, 0.7), source=None, perspective=True,
                  object_width_m=None, shadows=True, flank_scatter_deg=FLANK_SCATTER_DEG) -> MeasurementResult:
    """Measure the settled pile in one image (``uint8`` grey/BGR/RGB array).

    ``perspective``: correct the camera's keystone from the frame's vertical and
    horizontal reference edges (:mod:`calib.vision.perspective`) when there are any.
    ``object_width_m``: outer width of the hopper's top rim, for the scale
    (:func:`calib.vision.scale.hopper_rim_width_px`).  ``shadows``: find and remove the
    pile's cast shadow (:mod:`calib.vision.shadow`; the background's colour is the
    illumination model of each channel).  ``flank_scatter_deg``: the flank difference
    beyond which the uncertainty is widened (:mod:`calib.vision.flank_checks`)."""
    check_scale_args(px_per_m, marker_size_m, object_width_m)
    bgr = as_bgr(img)
    gray = to_gray(bgr)
    floor = detect_floor(gray)
    bg = illumination_model(gray, floor)
    colour = (bgr, np.dstack([illumination_model(bgr[..., c], floor) for c in range(3)])) if shadows else None
    geo, mask, pol, thr, rect, d, sh = _geometry(gray, bg, floor, None, *window, perspective=perspective,
                                                 colour=colour)
    checks = check_flanks(geo, rect.floor, d, pol, mask, sh)
    scale = resolve_scale(gray, px_per_m, marker_size_m, aruco_dict, require_scale, object_width_m,
                          lambda: hopper_rim_width_px(d, rect.floor, geo.apex_u, geo.height_px))
    r = _result(geo, floor, pol, scale, source, rect=rect, checks=checks, shadow=_shadow_status(sh, mask),
                flank_scatter_deg=flank_scatter_deg, frames_used=[0, 0], flowed=None, flow_onset_s=None,
                flow_end_s=None, discharge_duration_s=None, discharge_curve=None, fps=None, frame_count=1)
    r._audit = dict(image=bgr, mask=mask, floor=rect.floor, geo=geo, rect=rect,
                    shadow=None if sh is None else sh.shadow, score=None if sh is None else sh.score)
    return r


def _median_frames(frames) -> np.ndarray:
    """Per-pixel median (float32) of a few frames; an odd count by partition (no float64 copy)."""
    st = np.stack(frames)
    if len(frames) % 2:
        return np.partition(st, len(frames) // 2, axis=0)[len(frames) // 2].astype(np.float32)
    return np.median(st, 0).astype(np.float32)


def _read_video(path, n_bg, fps):
    """One pass over the video: flow tracker, background frames (colour), temporal mean of
    the settled frames (grey) and a few settled frames kept (colour, evenly spaced)."""
    cap, fps, _ = open_video(path, fps)
    try:
        tracker, bg_full, acc, n_acc, first_acc = None, [], None, 0, 0
        keep, keep_stride, last_bgr, k = [], 1, None, -1
        for k, fr in enumerate(iter_frames(cap)):
            gray = cv2.cvtColor(fr, cv2.COLOR_BGR2GRAY) if fr.ndim == 3 else fr
            if tracker is None:
                tracker = FlowTracker(gray.shape, n_bg=n_bg)
            if k < n_bg:
                bg_full.append(fr)
            if tracker.push(gray):
                acc, keep, keep_stride = None, [], 1
            else:
                if acc is None:
                    acc, n_acc, first_acc = np.zeros(gray.shape, np.float32), 0, k
                cv2.accumulate(gray, acc)
                n_acc += 1
                if (k - first_acc) % keep_stride == 0:
                    keep.append(fr)
                    if len(keep) > 6:
                        keep, keep_stride = keep[::2], keep_stride * 2
            last_bgr = fr
    finally:
        cap.release()
    return dict(fps=fps, tracker=tracker, bg_full=bg_full, acc=acc, n_acc=n_acc, first_acc=first_acc,
                keep=keep, last_bgr=last_bgr, n=k + 1)


def measure_video(path, px_per_m=None, marker_size_m=None, aruco_dict="DICT_4X4_50",
                  require_scale=False, fps=None, window=(0.2, 0.7), n_bg=5, perspective=True,
                  object_width_m=None, shadows=True, flank_scatter_deg=FLANK_SCATTER_DEG) -> MeasurementResult:
    """Measure a hopper-test video file.  The perspective correction and the
    hopper rim (``object_width_m``) are measured on the final settled image
    (empty hopper, no stream), the pile excluded.  ``shadows``: remove the pile's
    cast shadow against the empty rig's colour background (:mod:`calib.vision.shadow`)."""
    check_scale_args(px_per_m, marker_size_m, object_width_m)
    v = _read_video(path, n_bg, fps)
    n, fps, tracker, acc = v["n"], v["fps"], v["tracker"], v["acc"]
    if n == 0:
        raise InputError(f"video has zero frames: {path}")
    if n < n_bg + 3:
        raise InputError(f"video too short: {n} frames (need at least {n_bg + 3}): {path}")
    onset, end = tracker.events()
    if onset is None:
        raise NoFlowError(f"nothing flows: no frame departs from the initial background: {path}")
    if acc is None or end >= n - 1:
        raise FlowNotStoppedError(f"flow has not stopped by the last frame ({n - 1}): no settled pile: {path}")
    first_acc = max(v["first_acc"], end + 1)
    bg3 = _median_frames(v["bg_full"])
    bgf = bg3 if bg3.ndim == 2 else cv2.cvtColor(bg3, cv2.COLOR_BGR2GRAY)
    final = acc / max(v["n_acc"], 1)
    floor = detect_floor(bgf)
    colour = (np.mean(np.stack(v["keep"]), 0, dtype=np.float32), bg3) if shadows else None
    geo, mask, pol, _, rect, d, sh = _geometry(final, bgf, floor, None, *window, perspective=perspective,
                                               colour=colour)
    checks = check_flanks(geo, rect.floor, d, pol, mask, sh)
    # frame-to-frame scatter of the mean angle over individual settled frames
    per = []
    for fr in v["keep"]:
        g = cv2.cvtColor(fr, cv2.COLOR_BGR2GRAY) if fr.ndim == 3 else fr
        try:
            gg = _geometry(g, bgf, floor, pol, *window, rect=rect, exclude=None if sh is None else sh.shadow)[0]
            per.append(0.5 * (gg.left.angle_deg + gg.right.angle_deg))
        except MeasurementError:
            pass
    scatter = float(np.std(per)) if len(per) >= 2 else 0.0
    def rim_px():  # the hopper is part of the temporal background: contrast against the still model
        return hopper_rim_width_px(contrast(final, illumination_model(final, floor)), rect.floor,
                                   geo.apex_u, geo.height_px)

    scale = resolve_scale(final.astype(np.uint8), px_per_m, marker_size_m, aruco_dict, require_scale,
                          object_width_m, rim_px)
    t, rel = tracker.discharge_curve(mask, fps)
    r = _result(geo, floor, pol, scale, os.fspath(path), extra_unc=scatter, rect=rect, checks=checks,
                shadow=_shadow_status(sh, mask), flank_scatter_deg=flank_scatter_deg,
                frames_used=[int(first_acc), int(n - 1)], flowed=True,
                flow_onset_s=round(onset / fps, 6), flow_end_s=round(end / fps, 6),
                discharge_duration_s=round((end - onset + 1) / fps, 6),
                discharge_curve={"t_s": t, "relative": rel}, fps=round(fps, 6), frame_count=int(n))
    r._audit = dict(image=v["last_bgr"], mask=mask, floor=rect.floor, geo=geo, rect=rect,
                    shadow=None if sh is None else sh.shadow, score=None if sh is None else sh.score)
    return r


def measure_file(path, kind="video", **kw) -> MeasurementResult:
    if kind == "image":
        img = read_image(path)
        return measure_image(img, source=os.fspath(path), **{k: v for k, v in kw.items() if k not in ("fps",)})
    return measure_video(path, **kw)


# ----------------------------------------------------------------------------
# audit image
# ----------------------------------------------------------------------------


def _wrap(text: str, width_px: int, scale: float, thick: int) -> list:
    """Split ``text`` at spaces into lines no wider than ``width_px`` in OpenCV's simplex font."""
    lines, cur = [], ""
    for word in text.split(" "):
        trial = word if not cur else cur + " " + word
        if cur and cv2.getTextSize(trial, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)[0][0] > width_px:
            lines.append(cur)
            cur = word
        else:
            cur = trial
    return lines + [cur] if cur else lines


def render_audit(result: MeasurementResult) -> np.ndarray:
    a = result._audit
    if a is None:
        raise MeasurementError("result carries no audit data")
    img = a["image"].copy()
    mask, floor, geo = a["mask"], a["floor"], a["geo"]
    H, W = img.shape[:2]
    over = img.copy()
    over[mask > 0] = (0.5 * over[mask > 0] + np.array([0, 110, 0])).astype(np.uint8)
    sh = a.get("shadow")
    if sh is not None and sh.any():  # removed as cast shadow: violet
        over[sh > 0] = (0.5 * over[sh > 0] + np.array([110, 0, 90])).astype(np.uint8)
    img = over
    lw = max(1, round(max(H, W) / 600))
    fs = max(0.4, max(H, W) / 1800)
    x0, x1 = 0, W - 1
    cv2.line(img, (x0, int(round(floor.y_at(x0)))), (x1, int(round(floor.y_at(x1)))), (255, 0, 0), lw, cv2.LINE_AA)
    rect = a.get("rect")
    if rect is not None and rect.applied:
        for x0_, y0_, x1_, y1_ in rect.vertical_edges + rect.horizontal_edges:
            cv2.line(img, (int(round(x0_)), int(round(y0_))), (int(round(x1_)), int(round(y1_))), (255, 0, 255), lw, cv2.LINE_AA)
    uv, xy = geo.contour_uv, geo.contour_xy
    lo, hi = geo.window
    v = uv[:, 1]
    tip = v > hi * geo.height_px
    toe = (v < lo * geo.height_px) & (v > 1.5)
    for sel, col in ((tip, (0, 0, 255)), (toe, (0, 165, 255))):
        for x, y in xy[sel].astype(int):
            cv2.circle(img, (int(x), int(y)), lw, col, -1)
    for F, name in ((geo.left, "L"), (geo.right, "R")):
        flagged = any(w.startswith(("left" if name == "L" else "right") + " flank:") for w in result.warnings)
        col = (0, 0, 255) if flagged else (0, 255, 255)
        (cu, cv), (du, dv) = F.point, F.direction
        ts = np.array([(lo * geo.height_px - 0.4 * geo.height_px - cv) / dv, (hi * geo.height_px + 0.2 * geo.height_px - cv) / dv])
        xs, ys = floor.from_floor_frame(cu + ts * du, cv + ts * dv)
        cv2.line(img, (int(xs[0]), int(ys[0])), (int(xs[1]), int(ys[1])), col, lw, cv2.LINE_AA)
        xm, ym = floor.from_floor_frame(cu, cv)
        cv2.putText(img, f"{name} {F.angle_deg:.2f} deg" + (" (flagged)" if flagged else ""),
                    (int(xm) + (-int(170 * fs * 1.5) if name == "L" else 10), int(ym)),
                    cv2.FONT_HERSHEY_SIMPLEX, fs, col, lw, cv2.LINE_AA)
    for frac in (lo, hi):
        xs, ys = floor.from_floor_frame(np.array([geo.apex_u - geo.base_width_px * 0.7, geo.apex_u + geo.base_width_px * 0.7]),
                                        np.array([frac, frac]) * geo.height_px)
        cv2.line(img, (int(xs[0]), int(ys[0])), (int(xs[1]), int(ys[1])), (200, 200, 200), 1, cv2.LINE_AA)
    txt = f"repose {result.repose_angle_deg:.2f} +- {result.repose_angle_uncertainty_deg:.2f} deg  tilt {floor.tilt_deg:.2f} deg"
    cv2.putText(img, txt, (10, int(30 * fs * 1.5)), cv2.FONT_HERSHEY_SIMPLEX, fs, (255, 255, 255), lw + 1, cv2.LINE_AA)
    y = int(30 * fs * 1.5)
    for w in result.warnings:  # why the uncertainty was widened, wrapped to the frame's width
        for line in _wrap("WARNING: " + w, W - 20, fs * 0.6, lw):
            y += int(22 * fs * 1.5 * 0.8)
            cv2.putText(img, line, (10, y), cv2.FONT_HERSHEY_SIMPLEX, fs * 0.6, (0, 0, 255), lw, cv2.LINE_AA)
    legend = _wrap("green: segmentation  violet: removed as shadow  blue: floor  magenta: perspective edges  "
                   "yellow: flank fits (red: flagged)  red dots: excluded tip  orange: excluded toe", W - 20, fs * 0.7, lw)
    for i, line in enumerate(legend):
        cv2.putText(img, line, (10, H - 10 - int(20 * fs * 1.5 * 0.7) * (len(legend) - 1 - i)),
                    cv2.FONT_HERSHEY_SIMPLEX, fs * 0.7, (255, 255, 255), lw, cv2.LINE_AA)
    return img


def write_audit(result: MeasurementResult, out_dir: str, stem: str = "measure") -> dict:
    """Write ``<stem>_audit.png`` and ``<stem>.json`` atomically into out_dir."""
    os.makedirs(out_dir, exist_ok=True)
    img = render_audit(result)
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    if not ok:
        raise MeasurementError("could not encode the audit image")
    p_img = os.path.join(out_dir, f"{stem}_audit.png")
    p_json = os.path.join(out_dir, f"{stem}.json")
    atomic_write_bytes(p_img, buf.tobytes())
    atomic_write_bytes(p_json, (result.to_json() + "\n").encode())
    return {"audit_png": p_img, "json": p_json}

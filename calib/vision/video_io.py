"""Reading stills and videos, with clear errors for bad input.

``open_video`` validates the file and returns a :class:`cv2.VideoCapture`
plus its metadata; ``iter_frames`` yields BGR ``uint8`` frames.  Any array
source (e.g. frames rendered in memory by the future DEM renderer) can be
measured directly with :func:`calib.vision.measure.measure_image` /
:func:`calib.vision.measure.measure_frames` instead.
"""

from __future__ import annotations

import math
import os

import cv2
import numpy as np

from calib.errors import InputError

__all__ = ["read_image", "open_video", "iter_frames", "as_bgr"]


def _check_file(path: str) -> None:
    if not os.path.exists(path):
        raise InputError(f"file not found: {path}")
    if os.path.isdir(path):
        raise InputError(f"is a directory, not a file: {path}")
    if os.path.getsize(path) == 0:
        raise InputError(f"file is empty (zero bytes): {path}")


def as_bgr(img: np.ndarray) -> np.ndarray:
    """Validate an image array and return it as 3-channel uint8 (BGR order kept).

    Grey (H, W), (H, W, 1), BGR/RGB (H, W, 3) and BGRA (H, W, 4) uint8 arrays
    are accepted.  The angle measurement works on grey levels, so RGB vs BGR
    channel order does not matter.
    """
    a = np.asarray(img)
    if a.dtype != np.uint8:
        raise InputError(f"image must be uint8, got {a.dtype}")
    if a.ndim == 2:
        a = cv2.cvtColor(a, cv2.COLOR_GRAY2BGR)
    elif a.ndim == 3 and a.shape[2] == 1:
        a = cv2.cvtColor(a[..., 0], cv2.COLOR_GRAY2BGR)
    elif a.ndim == 3 and a.shape[2] == 4:
        a = cv2.cvtColor(a, cv2.COLOR_BGRA2BGR)
    elif not (a.ndim == 3 and a.shape[2] == 3):
        raise InputError(f"image must be HxW, HxWx3 or HxWx4, got shape {a.shape}")
    if a.shape[0] < 32 or a.shape[1] < 32:
        raise InputError(f"image too small to measure: {a.shape[1]}x{a.shape[0]} px")
    return np.ascontiguousarray(a)


def read_image(path: str) -> np.ndarray:
    _check_file(path)
    img = cv2.imread(path, cv2.IMREAD_COLOR)
    if img is None:
        raise InputError(f"not a readable image file: {path}")
    return as_bgr(img)


def open_video(path: str, fps: float | None = None):
    """Open a video; returns ``(capture, fps, nominal_frame_count)``."""
    _check_file(path)
    cap = cv2.VideoCapture(path)
    if not cap.isOpened():
        cap.release()
        raise InputError(f"cannot decode as a video (not a video file, unsupported codec, or no frames): {path}")
    f = fps if fps is not None else cap.get(cv2.CAP_PROP_FPS)
    if f is None or not math.isfinite(f) or f <= 0 or f > 10000:
        cap.release()
        raise InputError(f"video has no valid frame rate ({f}); pass --fps: {path}")
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    return cap, float(f), n


def iter_frames(cap):
    while True:
        ok, fr = cap.read()
        if not ok or fr is None:
            break
        yield fr

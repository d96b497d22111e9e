"""Metric scale: explicit ``px_per_m``, or an ArUco marker of known side.

The angle of repose needs no scale; heights and widths in metres do.
A marker is searched for only when its side length is given (a marker of
unknown size gives no scale; no default size is assumed).
"""

from __future__ import annotations

import cv2
import numpy as np

from .errors import ScaleNotFoundError

__all__ = ["aruco_px_per_m", "resolve_scale"]


def aruco_px_per_m(gray: np.ndarray, marker_size_m: float, dictionary: str = "DICT_4X4_50"):
    """Mean side length of the detected markers (px) / marker side (m), or None."""
    if not hasattr(cv2.aruco, dictionary):
        raise ScaleNotFoundError(f"unknown ArUco dictionary: {dictionary}")
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    det = cv2.aruco.ArucoDetector(d, cv2.aruco.DetectorParameters())
    corners, ids, _ = det.detectMarkers(np.ascontiguousarray(gray))
    if ids is None or len(ids) == 0:
        return None
    sides = []
    for c in corners:
        c = c.reshape(4, 2)
        sides.extend(np.hypot(*(c - np.roll(c, -1, 0)).T))
    # detected corners sit on the centres of the outer corner pixels: +1 px
    return (float(np.mean(sides)) + 1.0) / marker_size_m


def resolve_scale(gray, px_per_m=None, marker_size_m=None, dictionary="DICT_4X4_50", require=False):
    """Returns ``(px_per_m or None, source)``; raises ScaleNotFoundError."""
    if px_per_m is not None:
        if not (np.isfinite(px_per_m) and px_per_m > 0):
            raise ScaleNotFoundError(f"invalid --px-per-m value: {px_per_m}")
        return float(px_per_m), "user"
    if marker_size_m is not None:
        if not (np.isfinite(marker_size_m) and marker_size_m > 0):
            raise ScaleNotFoundError(f"invalid marker size: {marker_size_m}")
        s = aruco_px_per_m(gray, marker_size_m, dictionary)
        if s is None:
            raise ScaleNotFoundError(f"scale not found: no ArUco marker ({dictionary}) detected in the frame")
        return s, "aruco"
    if require:
        raise ScaleNotFoundError("scale required but none available: give --px-per-m or --marker-size-m")
    return None, None


"""The pile's own cast shadow for the synthetic hopper scenes (:mod:`calib.vision.synthetic`).

A lamp to one side of the rig lights the pile; the pile casts a shadow onto the
backdrop behind it and onto the floor beside one flank.  In the side view the
backdrop's shadow is the pile's silhouette stretched sideways by ``stretch`` about the
toe of the lit flank (a cone lit from azimuth ``theta`` off the camera axis throws a silhouette
``1/cos(theta)`` times wider onto a backdrop parallel to the image: its flanks are
flatter, ``tan a' = tan a / stretch``) and displaced away from the lamp (``dx``, and
``dy`` downwards, both as fractions of the pile height), kept above the floor line and
blurred by the penumbra (Gaussian ``soft``, a fraction of the pile height; ``soft`` ~
0.01 is a hard shadow, 0.1 a soft one).  On the floor (the table surface below the
floor line, seen from slightly above) the shadow lies beside the toe, where the
displaced base is not covered by the pile: each such column of the floor is darkened
as the backdrop just above the floor line is, fading with the distance below the floor
line (1/e over ``floor_depth`` of the pile height).  The shadow
multiplies the background (wall, floor, hopper) by ``1 - depth * map``: it darkens
what it falls on and keeps that surface's texture and hue.  The pile itself is not
shadowed by its own shadow; ``self_shade`` darkens the flank turned away from the
lamp (a ramp across the apex), as a side light does.

Everything is deterministic (no random numbers here).
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["cast_shadow_map", "self_shade_factor"]


def cast_shadow_map(alpha: np.ndarray, pile_height_px: float, floor_y: float, anchor_x: float, dx: float,
                    dy: float, soft: float, stretch: float = 1.0, floor_depth: float = 0.06) -> np.ndarray:
    """Shadow map in [0, 1] (float32, the frame's shape) of a pile silhouette ``alpha``
    standing on the floor line at row ``floor_y`` (scene frame, floor horizontal).

    ``dx`` > 0 puts the shadow right of the pile (lamp on the left); ``anchor_x``: the column
    the stretch keeps (the lit flank's toe)."""
    H, W = alpha.shape
    M = np.float32([[stretch, 0, anchor_x * (1 - stretch) + dx * pile_height_px], [0, 1, dy * pile_height_px]])
    sh = cv2.warpAffine(alpha.astype(np.float32), M, (W, H), flags=cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    rows = np.arange(H, dtype=np.float32)[:, None]
    sh *= np.clip(floor_y - rows, 0.0, 1.0)  # the backdrop ends at the floor line
    # floor: beside the toe, where the displaced base is not behind the pile
    r = int(np.clip(np.floor(floor_y) - 1, 0, H - 1))
    r0 = max(int(np.floor(floor_y - max(dy, 0.0) * pile_height_px)) - 1, 0)
    beside = np.clip(alpha[r0] if dy > 0 else alpha[r], 0, 1)
    base = np.clip(sh[r] - alpha[r], 0.0, 1.0) if dy <= 0 else np.clip(sh[r] * (1.0 - beside), 0.0, 1.0)
    depth_px = max(floor_depth * pile_height_px, 1.0)
    below = np.exp(-np.clip(rows - floor_y, 0.0, None) / depth_px) * (rows >= floor_y)
    sh = sh + below * base[None, :]
    sig = max(soft * pile_height_px, 0.3)
    return np.clip(cv2.GaussianBlur(sh, (0, 0), sig), 0.0, 1.0)


def self_shade_factor(width: int, apex_x: float, ramp_px: float, side: int, depth: float) -> np.ndarray:
    """Per-column brightness factor of the material: 1 on the lit flank, ``1 - depth`` on the flank
    away from the lamp (``side`` = +1: that flank is on the right), a smooth ramp of
    ``ramp_px`` across the apex."""
    x = np.arange(width, dtype=np.float32)
    t = 0.5 * (1.0 + np.tanh(side * (x - apex_x) / max(ramp_px, 1.0)))
    return (1.0 - depth * t).astype(np.float32)

"""Colours of a rendered frame: the lab-video palette and the per-grain colours (BGR, 0-255)."""
from __future__ import annotations

import cv2
import numpy as np

BACKGROUND_BGR = (235, 235, 235)   # wall behind the set-up
MATERIAL_BGR = (92, 95, 100)       # base grain tone (before shading: ~60-95 on screen)
HOPPER_BGR = (52, 54, 58)          # hopper / walls (flat shaded: ~40-52)
FLOOR_BGR = (120, 124, 130)        # table band below the floor line
OUTLINE_BGR = (22, 22, 24)
DEFAULT_LIGHT = (-0.35, 0.45, 0.82)  # camera frame: right, up, towards the viewer


def grain_colors(n, colors, scalar, ids, texture, vmin, vmax, cmap):
    """Unshaded BGR colour (n, 3) float of each grain: ``scalar`` through ``cmap`` over [vmin,
    vmax], else ``colors`` (None: the material grey), with the per-grain tone jitter of
    +-``texture`` keyed on ``ids`` unless ``colors`` gives one colour per grain."""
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


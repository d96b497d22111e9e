"""Placing primitives in the world (SI units: m): body-frame rows -> world-frame rows, and the
axis-aligned bounding box of a row.  Numba kernels; layouts in :mod:`dem.engine.primitive_codes`.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from dem.engine.primitive_codes import BOX, CYLINDER, PLANE, TRIANGLE

_INF = np.inf


@njit(cache=True)
def primitive_aabb(ptype, params_row):
    """Axis-aligned bounding box ``(xmin, ymin, zmin, xmax, ymax, zmax)`` in m.

    A PLANE whose normal lies along an axis is bounded on that axis (its offset); every other
    plane (and an unknown type) returns -inf/+inf on all axes.
    """
    p = params_row
    if ptype == PLANE:
        lo = [-_INF, -_INF, -_INF]
        hi = [_INF, _INF, _INF]
        for a in range(3):
            if p[3 + (a + 1) % 3] == 0.0 and p[3 + (a + 2) % 3] == 0.0:
                lo[a] = p[a]
                hi[a] = p[a]
        return lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]
    if ptype == TRIANGLE:
        return (min(p[0], p[3], p[6]), min(p[1], p[4], p[7]),
                min(p[2], p[5], p[8]), max(p[0], p[3], p[6]),
                max(p[1], p[4], p[7]), max(p[2], p[5], p[8]))
    if ptype == CYLINDER:
        ax, ay, az = p[0], p[1], p[2]
        L, rc = p[6], p[7]
        bx, by, bz = ax + L * p[3], ay + L * p[4], az + L * p[5]
        if p[8] >= 0.5:
            ex = ey = ez = rc
        else:
            # half extent of a disc of radius rc with unit normal u along axis i
            ex = rc * np.sqrt(max(0.0, 1.0 - p[3] * p[3]))
            ey = rc * np.sqrt(max(0.0, 1.0 - p[4] * p[4]))
            ez = rc * np.sqrt(max(0.0, 1.0 - p[5] * p[5]))
        return (min(ax, bx) - ex, min(ay, by) - ey, min(az, bz) - ez,
                max(ax, bx) + ex, max(ay, by) + ey, max(az, bz) + ez)
    if ptype == BOX:
        h0, h1, h2 = p[12], p[13], p[14]
        ex = abs(p[3]) * h0 + abs(p[6]) * h1 + abs(p[9]) * h2
        ey = abs(p[4]) * h0 + abs(p[7]) * h1 + abs(p[10]) * h2
        ez = abs(p[5]) * h0 + abs(p[8]) * h1 + abs(p[11]) * h2
        return (p[0] - ex, p[1] - ey, p[2] - ez, p[0] + ex, p[1] + ey, p[2] + ez)
    return -_INF, -_INF, -_INF, _INF, _INF, _INF


@njit(cache=True)
def _xf_point(b, o, R, t, i):
    x, y, z = b[i], b[i + 1], b[i + 2]
    o[i] = R[0, 0] * x + R[0, 1] * y + R[0, 2] * z + t[0]
    o[i + 1] = R[1, 0] * x + R[1, 1] * y + R[1, 2] * z + t[1]
    o[i + 2] = R[2, 0] * x + R[2, 1] * y + R[2, 2] * z + t[2]


@njit(cache=True)
def _xf_dir(b, o, R, i):
    x, y, z = b[i], b[i + 1], b[i + 2]
    o[i] = R[0, 0] * x + R[0, 1] * y + R[0, 2] * z
    o[i + 1] = R[1, 0] * x + R[1, 1] * y + R[1, 2] * z
    o[i + 2] = R[2, 0] * x + R[2, 1] * y + R[2, 2] * z


@njit(cache=True)
def transform_primitive(ptype, body_row, R, t, out_row):
    """Write world-frame params of a body-frame primitive into ``out_row``.

    ``x_world = R @ x_body + t`` (R proper rotation 3x3, t in m).  Points are
    mapped with R and t, directions (normal, axis, box axes) with R only,
    scalars are copied.  ``out_row`` must not alias ``body_row``.
    """
    for k in range(body_row.shape[0]):
        out_row[k] = body_row[k]
    if ptype == PLANE:
        _xf_point(body_row, out_row, R, t, 0)
        _xf_dir(body_row, out_row, R, 3)
    elif ptype == TRIANGLE:
        _xf_point(body_row, out_row, R, t, 0)
        _xf_point(body_row, out_row, R, t, 3)
        _xf_point(body_row, out_row, R, t, 6)
    elif ptype == CYLINDER:
        _xf_point(body_row, out_row, R, t, 0)
        _xf_dir(body_row, out_row, R, 3)
    elif ptype == BOX:
        _xf_point(body_row, out_row, R, t, 0)
        # box axes are the rows e_j; world axis = R @ e_j
        _xf_dir(body_row, out_row, R, 3)
        _xf_dir(body_row, out_row, R, 6)
        _xf_dir(body_row, out_row, R, 9)


@njit(cache=True)
def transform_primitives(ptypes, body_params, R, t, out_params):
    """Vectorised ``transform_primitive`` over rows (n,) / (n, PARAM_WIDTH)."""
    for i in range(ptypes.shape[0]):
        transform_primitive(ptypes[i], body_params[i], R, t, out_params[i])


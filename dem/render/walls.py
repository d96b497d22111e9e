"""Walls as drawable triangles: the engine's primitive table and polygon dicts -> flat
triangles with colour, opacity and outline group (m, BGR)."""
from __future__ import annotations

import numpy as np

from dem.engine import geometry as geo


def box_triangles(row):
    """The 12 triangles (12, 3, 3) m of a BOX row's surface."""
    c, R, h = row[0:3], row[3:12].reshape(3, 3), row[12:15]
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    pts = c + (corners * h) @ R
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = []
    for a, b, cc, d in quads:
        tris += [(pts[a], pts[b], pts[cc]), (pts[a], pts[cc], pts[d])]
    return np.array(tris)


def cylinder_triangles(row, sides=24):
    """Triangles (m, 3, 3) m of a CYLINDER row: ``sides`` side quads and flat caps, plus a cone
    of height Rc on each end of a capsule (standing in for its hemispheres)."""
    a, ax, L, rc, cap = row[0:3], row[3:6], row[6], row[7], row[8]
    e1 = np.cross(ax, [1.0, 0, 0] if abs(ax[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(ax, e1)
    th = np.linspace(0, 2 * np.pi, sides + 1)
    ring = np.cos(th)[:, None] * e1 + np.sin(th)[:, None] * e2
    b0, b1 = a, a + L * ax     # a capsule gets cones of height rc for its hemispheres
    tris = []
    for s in range(sides):
        p, q = ring[s] * rc, ring[s + 1] * rc
        tris += [(b0 + p, b0 + q, b1 + q), (b0 + p, b1 + q, b1 + p),
                 (b0, b0 + q, b0 + p), (b1, b1 + p, b1 + q)]
    if cap == geo.CAP_ROUND:
        for s in range(sides):
            p, q = ring[s] * rc, ring[s + 1] * rc
            tris += [(b0 + p, b0 + q, b0 - rc * ax), (b1 + p, b1 + q, b1 + rc * ax)]
    return np.array(tris)


def floor_plane_z(table, active_only: bool = True):
    """Height (m) of the highest PLANE row of a primitive table (``ptypes``, ``world`` rows)
    whose normal is the world +z (n_z > 0.999), or None; ``active_only`` skips the rows whose
    ``active`` flag is 0."""
    ptypes, world = np.asarray(table.ptypes), np.asarray(table.world)
    active = np.asarray(getattr(table, "active", np.ones(len(ptypes)))) if active_only else None
    floor = None
    for k in range(len(ptypes)):
        if active is not None and active[k] == 0:
            continue
        if int(ptypes[k]) == geo.PLANE and world[k, 5] > 0.999:
            floor = world[k, 2] if floor is None else max(floor, world[k, 2])
    return floor


def _table_triangles(table, first_gid, color, alpha, out):
    """Append the drawable rows of a primitive table to ``out`` (lists of triangles, colours,
    alphas, group ids, outline flags); one outline group per mesh group, else per tool (owner),
    else per row, numbered from ``first_gid``.  Returns the next free group id."""
    tris, cols, alph, gids, outline = out
    ptypes = np.asarray(table.ptypes)
    world = np.asarray(table.world)
    active = np.asarray(getattr(table, "active", np.ones(len(ptypes))))
    group = np.asarray(getattr(table, "group", np.full(len(ptypes), -1)))
    owner = np.asarray(getattr(table, "owner", np.full(len(ptypes), -1)))
    keys = {}
    for k in range(len(ptypes)):
        if active[k] == 0:
            continue
        t, row = int(ptypes[k]), world[k]
        if t == geo.TRIANGLE:
            tk = row[0:9].reshape(1, 3, 3)
        elif t == geo.BOX:
            tk = box_triangles(row)
        elif t == geo.CYLINDER:
            tk = cylinder_triangles(row)
        else:
            continue        # planes are infinite: the floor band stands for the floor plane
        key = ("g", int(group[k])) if group[k] >= 0 else (
            ("o", int(owner[k])) if owner[k] >= 0 else ("k", k))
        if key not in keys:
            keys[key] = first_gid + len(keys)
            outline[keys[key]] = True
        tris.append(tk)
        cols.append(np.tile(np.asarray(color, float), (len(tk), 1)))
        alph.append(np.full(len(tk), alpha))
        gids.append(np.full(len(tk), keys[key]))
    return first_gid + len(keys)


def _polygon_triangles(item, gid, color, out):
    """Append a polygon dict ``{"polygon": (k,3) m, "color", "alpha", "outline"}`` to ``out``
    (fan-triangulated, group ``gid``)."""
    tris, cols, alph, gids, outline = out
    if not isinstance(item, dict) or "polygon" not in item:
        raise ValueError("walls must be a primitive table (sim.walls) or a list of dicts "
                         "{'polygon': (k,3) array, 'color': (b,g,r)}")
    poly = np.asarray(item["polygon"], dtype=np.float64)
    if poly.ndim != 2 or poly.shape[1] != 3 or poly.shape[0] < 3 or not np.all(np.isfinite(poly)):
        raise ValueError(f"walls polygon must be a finite (k>=3, 3) array, got shape {poly.shape}")
    tk = np.stack([np.repeat(poly[:1], len(poly) - 2, 0), poly[1:-1], poly[2:]], axis=1)
    a = float(item.get("alpha", 1.0))
    if not 0.0 < a <= 1.0:
        raise ValueError(f"walls alpha must be in (0, 1], got {a!r}")
    tris.append(tk)
    cols.append(np.tile(np.asarray(item.get("color", color), float), (len(tk), 1)))
    alph.append(np.full(len(tk), a))
    gids.append(np.full(len(tk), gid))
    outline[gid] = bool(item.get("outline", True))


def wall_triangles(walls, default_color, default_alpha):
    """Walls (a primitive table, a list of tables and polygon dicts, or None) -> triangles
    (m,3,3) m, BGR colours (m,3), alphas (m,), group ids (m,) >= 1, outline flags per group
    {gid: bool}, floor z (m) of the highest up-facing plane (or None)."""
    out = ([], [], [], [], {})
    tris, cols, alph, gids, outline = out
    floor = None
    if walls is None:
        walls = []
    items = [walls] if hasattr(walls, "ptypes") else list(walls)
    next_gid = 1
    for item in items:
        if hasattr(item, "ptypes"):
            z = floor_plane_z(item)
            if z is not None:
                floor = z if floor is None else max(floor, z)
            next_gid = _table_triangles(item, next_gid, default_color, default_alpha, out)
        else:
            _polygon_triangles(item, next_gid, default_color, out)
            next_gid += 1
    if not tris:
        return (np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64),
                outline, floor)
    return (np.concatenate(tris), np.concatenate(cols), np.concatenate(alph),
            np.concatenate(gids).astype(np.int64), outline, floor)

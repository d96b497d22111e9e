"""Active zone of a tool run: simulate only the soil the tool can disturb (SI units).

A tool moving through a settled bed disturbs the soil within a few tool depths of its path; the
rest of the bed stays at rest for the whole run. The zone split sorts the bed's particles by the
horizontal distance ``d`` (m) from their centre to the tool's *footprint*, the x-y rectangle that
bounds every part of the tool over its whole motion:

* active, ``d <= margin_m``: simulated as usual;
* shell, ``margin_m < d <= margin_m + shell_m``: fixed spheres (they never move; they touch the
  active particles with the same particle-particle law, bonds included): the rest of the bed as
  the active soil feels it;
* excluded, beyond the shell: not simulated; they return unchanged in the final bed.

The default shell is 2.5 largest radii thick: an excluded particle is then more than two largest
radii from every active one, so none touches it at the start, and none can reach it unless it
moves half a largest radius towards it, which a particle at the edge of a well-chosen zone does
not (that is what ``studies/anchor_zone`` checks: forces against the margin, down to the margin
where they agree with the whole bed).

The split is an approximation of the whole-bed run, not the same run, and a poor one for the seed
card: the fixed shell is a rigid wall, and at a margin of one insertion depth the mean holding force
was still 84 % above the whole bed's (``studies/anchor_zone/README.md``). Experimental: check the
margin on your own material before using it; the anchor summary states the margin and the counts.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dem.engine import geometry as geo


@dataclass
class ZoneSplit:
    """Boolean masks over the bed's particles, and the footprint they were measured from."""

    active: np.ndarray
    shell: np.ndarray
    footprint_m: tuple  # (x_lo, y_lo, x_hi, y_hi)
    margin_m: float
    shell_m: float

    @property
    def simulated(self) -> np.ndarray:
        return self.active | self.shell

    def counts(self) -> dict:
        n = int(self.active.size)
        a, s = int(self.active.sum()), int(self.shell.sum())
        return {"margin_m": self.margin_m, "shell_m": self.shell_m,
                "footprint_m": [float(v) for v in self.footprint_m], "active": a,
                "fixed_shell": s, "excluded": n - a - s, "bed_particles": n}


def tool_footprint(parts, motion, t_end: float, samples: int = 256) -> tuple:
    """(x_lo, y_lo, x_hi, y_hi) in m: the x-y bounding rectangle of the tool's primitives
    (``ToolSpec.parts``, body frame) over the motion from 0 to ``t_end`` s, sampled at the
    motion's waypoints and ``samples`` evenly spaced times. Each primitive's body-frame box is
    carried by its 8 corners, so the rectangle is conservative for a rotated tool."""
    corners = []
    for ptype, rows, _ in parts:
        for row in rows:
            lo_hi = np.asarray(geo.primitive_aabb(int(ptype), row), dtype=float)
            if not np.all(np.isfinite(lo_hi)):
                raise ValueError("a tool primitive without a finite bounding box (a plane) has no footprint")
            lo, hi = lo_hi[:3], lo_hi[3:]
            for k in range(8):
                corners.append([hi[a] if (k >> a) & 1 else lo[a] for a in range(3)])
    if not corners:
        raise ValueError("the tool has no primitives")
    corners = np.asarray(corners)
    ts = np.union1d(np.linspace(0.0, t_end, samples),
                    np.clip(np.asarray(motion.times, dtype=float), 0.0, t_end))
    R, x, _, _ = motion.poses(ts)
    world = np.einsum("tij,cj->tci", R, corners) + x[:, None, :]
    return (float(world[..., 0].min()), float(world[..., 1].min()),
            float(world[..., 0].max()), float(world[..., 1].max()))


def horizontal_distance(pos, footprint) -> np.ndarray:
    """Horizontal distance (m) from each centre ``pos`` (n, 3) to the rectangle ``footprint``
    (x_lo, y_lo, x_hi, y_hi); 0 inside it."""
    x_lo, y_lo, x_hi, y_hi = footprint
    dx = np.maximum(np.maximum(x_lo - pos[:, 0], pos[:, 0] - x_hi), 0.0)
    dy = np.maximum(np.maximum(y_lo - pos[:, 1], pos[:, 1] - y_hi), 0.0)
    return np.hypot(dx, dy)


def split_zone(pos, rad, footprint, margin_m: float, shell_m: float | None = None) -> ZoneSplit:
    """Sort the particles (centres ``pos`` (n, 3) m, radii ``rad`` (n,) m) into active, shell
    and excluded by their horizontal distance to ``footprint``; ``shell_m`` defaults to 2.5
    largest radii."""
    margin_m = float(margin_m)
    if not (np.isfinite(margin_m) and margin_m >= 0):
        raise ValueError(f"zone margin must be a finite number >= 0 m, got {margin_m}")
    r_max = float(np.max(rad))
    if margin_m < r_max:
        raise ValueError(f"zone margin must be at least the largest radius {r_max:.4g} m (else "
                         f"the tool could touch a fixed particle), got {margin_m}")
    shell_m = 2.5 * r_max if shell_m is None else float(shell_m)
    if not (np.isfinite(shell_m) and shell_m >= 2.0 * float(np.max(rad))):
        raise ValueError(f"zone shell must be at least two largest radii ({2 * r_max:.4g} m), "
                         f"got {shell_m}")
    d = horizontal_distance(np.asarray(pos, dtype=float), footprint)
    active = d <= margin_m
    shell = ~active & (d <= margin_m + shell_m)
    return ZoneSplit(active, shell, tuple(float(v) for v in footprint), margin_m, shell_m)

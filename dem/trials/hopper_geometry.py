"""The hopper's geometry and walls (SI units, z up, floor plane z = 0, axis x = y = 0): a
square pyramidal hopper (four trapezoidal faces at ``wall_angle_deg`` from the horizontal) with
a square outlet closed by a plate, an optional vertical extension on its top, and the optional
rough floor of glued grains. See :mod:`dem.trials.hopper` for the trial.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dem.engine import geometry as geo
from dem.engine.simulation import Simulation

TOP_HALF_M = 0.04           #: half side of the 8 x 8 cm top (m)
WALL_ANGLE_DEG = 60.0       #: hopper faces from the horizontal
OUTLET_Z_M = 0.16           #: outlet height above the floor (m)
FLOORS = ("flat", "rough")  #: floor variants: a plane, or glued grains on the plane


@dataclass(frozen=True)
class HopperGeometry:
    """Outlet side ``opening_m``, top half side ``top_half_m``, face angle ``wall_angle_deg``
    (deg from the horizontal) and outlet height ``outlet_z_m`` above the floor (m)."""

    opening_m: float = 0.032
    top_half_m: float = TOP_HALF_M
    wall_angle_deg: float = WALL_ANGLE_DEG
    outlet_z_m: float = OUTLET_Z_M

    @property
    def a(self) -> float:
        """Half side of the outlet (m)."""
        return 0.5 * self.opening_m

    @property
    def height_m(self) -> float:
        """Height of the hopper from the outlet to the top rim (m)."""
        return (self.top_half_m - self.a) * math.tan(math.radians(self.wall_angle_deg))

    @property
    def top_z_m(self) -> float:
        """Height of the top rim above the floor (m)."""
        return self.outlet_z_m + self.height_m

    def half_width(self, z):
        """Inner half width of the hopper at height z (m); the top half width above the rim."""
        z = np.asarray(z, dtype=float)
        w = self.a + (z - self.outlet_z_m) / math.tan(math.radians(self.wall_angle_deg))
        return np.clip(w, self.a, self.top_half_m)

    def faces(self) -> list[np.ndarray]:
        """The four faces, each a (4, 3) polygon (m): outlet edge first, then the top edge."""
        a, b, z0, zt = self.a, self.top_half_m, self.outlet_z_m, self.top_z_m
        out = []
        for s in (1.0, -1.0):
            out.append(np.array([[s * a, -a, z0], [s * a, a, z0], [s * b, b, zt], [s * b, -b, zt]]))
            out.append(np.array([[-a, s * a, z0], [a, s * a, z0], [b, s * b, zt], [-b, s * b, zt]]))
        return out


def check_opening(opening_m: float, top_half_m: float = TOP_HALF_M, name: str = "opening") -> float:
    """The outlet side (m), in (0, 2 top_half_m): the hopper's top side."""
    o = float(opening_m)
    if not math.isfinite(o) or o <= 0.0 or o >= 2.0 * top_half_m:
        raise ValueError(f"{name} must be in (0, {2 * top_half_m:g}) m (the hopper top side), "
                         f"got {opening_m!r}")
    return o


def check_outlet_z(outlet_z_m: float, name: str = "outlet_z_m") -> float:
    """The outlet height above the floor (m), in (0, 1]."""
    try:
        z = float(outlet_z_m)
    except (TypeError, ValueError):
        z = float("nan")
    if not math.isfinite(z) or z <= 0.0 or z > 1.0:
        raise ValueError(f"{name} must be in (0, 1] m (outlet height above the floor), "
                         f"got {outlet_z_m!r}")
    return z


def add_rough_floor(sim: Simulation, material: int, radius_m: float, half_m: float,
                    rng: np.random.Generator) -> np.ndarray:
    """Glued-grain floor: fixed spheres of ``radius_m`` (m) over |x|, |y| <= ``half_m``, one per
    cell of a square grid of spacing 2 r, each moved at random (seeded ``rng``) by up to r/2 in
    x and y and sunk by up to r/2 below its centre height z = 0, so that no straight channel runs
    between rows (a regular grid lets a grain roll along a channel almost as on a plane). They
    contact the particles with the law of ``material`` (a particle class: the floor is made of
    the same grains) and are static primitives (zero-length capsules), so the contact uses the
    wall convention R* = r and m* = m of the moving sphere. The plane z = 0 stays below them.
    Returns the primitive indices."""
    r = float(radius_m)
    s = 2.0 * r
    xs = np.arange(-half_m + 0.5 * s, half_m, s)
    gx, gy = np.meshgrid(xs, xs, indexing="ij")
    gx = gx.ravel() + rng.uniform(-0.5 * r, 0.5 * r, gx.size)
    gy = gy.ravel() + rng.uniform(-0.5 * r, 0.5 * r, gy.size)
    gz = -rng.uniform(0.0, 0.5 * r, gx.size)
    rows = [geo.cylinder_row((x, y, z), (0.0, 0.0, 1.0), 0.0, r, caps="round")
            for x, y, z in zip(gx, gy, gz)]
    return sim.walls.add(geo.CYLINDER, np.array(rows), material)


def add_hopper_walls(sim: Simulation, geom: HopperGeometry, wall_mat: int, plate_margin: float,
                     extension_m: float = 0.0) -> dict:
    """Floor plane, 4 faces, outlet plate (and an optional vertical extension above the top)."""
    idx = {"floor": sim.walls.add(geo.PLANE, geo.plane_row((0, 0, 0), (0, 0, 1)), wall_mat)}
    idx["faces"] = np.concatenate([sim.walls.add_polygon(f, wall_mat) for f in geom.faces()])
    p = geom.a + plate_margin
    z0 = geom.outlet_z_m
    idx["plate"] = sim.walls.add_polygon(
        np.array([[-p, -p, z0], [p, -p, z0], [p, p, z0], [-p, p, z0]]), wall_mat)
    if extension_m > 0:
        b, zt, ze = geom.top_half_m, geom.top_z_m, geom.top_z_m + extension_m
        ext = []
        for s in (1.0, -1.0):
            ext.append(sim.walls.add_polygon(np.array([[s * b, -b, zt], [s * b, b, zt], [s * b, b, ze], [s * b, -b, ze]]), wall_mat))
            ext.append(sim.walls.add_polygon(np.array([[-b, s * b, zt], [b, s * b, zt], [b, s * b, ze], [-b, s * b, ze]]), wall_mat))
        idx["extension"] = np.concatenate(ext)
    return idx


"""Mesh walls: one contact per touched point of a mesh (shared edges / vertices), both contacts
in a concave corner. Reference: a sphere resting on an infinite plane settles at m g / kn; a
double contact would give half that overlap."""
from __future__ import annotations

import math

import numpy as np
import pytest

from dem.engine.materials import ContactLaw, Material
from dem.engine.simulation import Simulation

R, RHO, KN, G = 0.01, 2500.0, 1e5, 9.81
MASS = RHO * 4.0 / 3.0 * math.pi * R**3
L = 0.04  # triangle size (m)


def _sim(triangles, start, gravity=(0.0, 0.0, -G), friction=0.5):
    sim = Simulation((-0.05, -0.05, -0.05), (0.05, 0.05, 0.05), gravity=gravity,
                     record_every=50, threads=1)
    s = sim.add_material(Material("s", density=RHO))
    w = sim.add_material(Material("w", rigid=True))
    law = ContactLaw("linear", kn=KN, ks=KN, restitution=0.3, friction=friction)
    sim.set_contact(s, s, law)
    sim.set_contact(s, w, law)
    sim.walls.add_mesh(np.asarray(triangles, dtype=float), w)
    sim.add_particles([start], [R], s)
    return sim


def _settle(sim):
    def at_rest(s_):
        return s_.time > 0.01 and float(np.abs(s_.vel[0]).max()) < 1e-9

    sim.run(duration=1.0, callback=at_rest)
    assert float(np.abs(sim.vel[0]).max()) < 1e-9, "did not come to rest"


@pytest.mark.parametrize("offset", [0.0, 0.3 * R])
def test_shared_edge_single_contact(offset):
    # two coplanar triangles sharing the edge x = 0 (along y); the sphere sits on that edge
    # (offset 0), or on the face of the second triangle with its contact disc crossing the edge
    tris = [[(0.0, -L, 0.0), (0.0, L, 0.0), (-L, 0.0, 0.0)],
            [(0.0, -L, 0.0), (L, 0.0, 0.0), (0.0, L, 0.0)]]
    sim = _sim(tris, (offset, 0.0, R))
    _settle(sim)
    assert R - sim.pos[0, 2] == pytest.approx(MASS * G / KN, rel=1e-3)
    assert abs(sim.pos[0, 0] - offset) < 1e-9 and abs(sim.pos[0, 1]) < 1e-9


@pytest.mark.parametrize("offset", [0.0, 0.2 * R])
def test_shared_vertex_single_contact(offset):
    # fan of 6 triangles around the origin; the sphere sits on the shared vertex (or off it,
    # inside one face, its contact disc covering the vertex and two edges)
    ring = [(L * math.cos(k * math.pi / 3), L * math.sin(k * math.pi / 3), 0.0) for k in range(6)]
    tris = [[(0.0, 0.0, 0.0), ring[k], ring[(k + 1) % 6]] for k in range(6)]
    sim = _sim(tris, (offset * math.cos(0.4), offset * math.sin(0.4), R))
    _settle(sim)
    assert R - sim.pos[0, 2] == pytest.approx(MASS * G / KN, rel=1e-3)


def test_concave_corner_feels_floor_and_wall():
    # floor (z = 0, x >= 0) and wall (x = 0, z >= 0) sharing the edge along y at the origin;
    # gravity tilted towards the wall, no friction: the sphere rests against both with
    # overlaps m g_z / kn (floor) and m g_x / kn (wall)
    tris = [[(0.0, -L, 0.0), (L, 0.0, 0.0), (0.0, L, 0.0)],
            [(0.0, -L, 0.0), (0.0, L, 0.0), (0.0, 0.0, L)]]
    gx = 4.0
    sim = _sim(tris, (R + 1e-4, 0.0, R + 1e-4), gravity=(-gx, 0.0, -G), friction=0.0)
    _settle(sim)
    assert R - sim.pos[0, 2] == pytest.approx(MASS * G / KN, rel=1e-3)
    assert R - sim.pos[0, 0] == pytest.approx(MASS * gx / KN, rel=1e-3)


def test_control_unmeshed_triangles_give_double_contact():
    """Control showing the tests above can fail: the same two triangles added as independent
    primitives (no mesh group) both push on the sphere, which then settles at half the overlap."""
    from dem import geometry as geo
    tris = [[(0.0, -L, 0.0), (0.0, L, 0.0), (-L, 0.0, 0.0)],
            [(0.0, -L, 0.0), (L, 0.0, 0.0), (0.0, L, 0.0)]]
    sim = _sim(tris[:1], (0.0, 0.0, R))
    sim.walls.add(geo.TRIANGLE, geo.triangle_rows(np.asarray(tris[1:], dtype=float)), 1)
    _settle(sim)
    assert R - sim.pos[0, 2] == pytest.approx(0.5 * MASS * G / KN, rel=1e-3)

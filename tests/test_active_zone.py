"""Fixed spheres (they never move, they carry their neighbours with the particle law, no contact
between two of them) and the active-zone split of a tool run (distances, footprint, counts)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from dem.trials.active_zone import horizontal_distance, split_zone, tool_footprint
from dem.engine.kinematics import PrescribedMotion
from dem.engine.materials import ContactLaw, Material
from dem.engine.simulation import Simulation
from dem.io.tool_spec import load_tool_spec

R, RHO, KN, G = 0.01, 2500.0, 1e5, 9.81
MASS = RHO * 4.0 / 3.0 * math.pi * R**3


def _two_sphere_sim(fixed):
    sim = Simulation((-0.1, -0.1, -0.1), (0.1, 0.1, 0.1), gravity=(0.0, 0.0, -G), threads=1)
    s = sim.add_material(Material("s", density=RHO))
    sim.set_contact(s, s, ContactLaw("linear", kn=KN, ks=KN, restitution=0.3, friction=0.5))
    sim.add_particles([[0.0, 0.0, 0.0], [0.0, 0.0, 2.0 * R]], [R, R], s, fixed=fixed,
                      velocities=[[0.1, 0.0, 0.0], [0.0, 0.0, 0.0]])
    return sim


def test_sphere_rests_on_a_fixed_sphere_at_mg_over_kn():
    sim = _two_sphere_sim([True, False])
    below = sim.pos[0].copy()
    assert np.all(sim.vel[0] == 0.0)  # a fixed sphere's velocity is zeroed when added
    sim.run(duration=0.3)
    sim.local_damping = 0.5
    sim.run(duration=0.5)
    fixed_row = int(np.flatnonzero(sim.fixed)[0])
    free_row = 1 - fixed_row
    assert np.array_equal(sim.pos[fixed_row], below), "the fixed sphere moved"
    assert np.all(sim.vel[fixed_row] == 0.0)
    # the free sphere sits on top: overlap m g / kn (the fixed one feels the same force, unused)
    overlap = 2.0 * R - (sim.pos[free_row, 2] - below[2])
    assert overlap == pytest.approx(MASS * G / KN, rel=1e-3)
    assert abs(sim.vel[free_row, 2]) < 1e-6


def test_free_sphere_falls_through_where_a_fixed_one_is_absent():
    """Control for the test above: without the fixed flag both spheres fall freely."""
    sim = _two_sphere_sim([False, False])
    sim.run(duration=0.1)
    assert sim.pos[:, 2].min() < -0.04


def test_no_contact_between_two_fixed_spheres():
    sim = _two_sphere_sim([True, True])
    sim.pos[1, 2] = 1.9 * R  # overlapping: a contact if either could move
    sim.prepare()
    assert sim.pair_j.size == 0
    sim.run(steps=10)
    assert np.all(sim.vel == 0.0)
    free = _two_sphere_sim([True, False])
    free.prepare()
    assert free.pair_j.size == 1


def test_fixed_flag_follows_the_spatial_sort():
    sim = Simulation((0, 0, 0), (1, 1, 1), gravity=(0.0, 0.0, -G), threads=1)
    s = sim.add_material(Material("s", density=RHO))
    sim.set_contact(s, s, ContactLaw("linear", kn=KN, ks=KN, restitution=0.3, friction=0.5))
    rng = np.random.default_rng(1)
    x = np.column_stack([rng.permutation(40) * 0.024 + 0.02, np.full(40, 0.5), np.full(40, 0.5)])
    fixed = np.arange(40) % 3 == 0
    ids = sim.add_particles(x, np.full(40, R), s, fixed=fixed)
    sim.run(steps=20)
    by_id = dict(zip(sim.ids.tolist(), sim.fixed.tolist()))
    assert [by_id[i] for i in ids.tolist()] == fixed.tolist()
    moved = np.abs(sim.pos[:, 2] - 0.5) > 0
    assert np.array_equal(moved, ~sim.fixed)


def test_horizontal_distance_to_a_rectangle():
    fp = (-1.0, -0.5, 1.0, 0.5)
    pos = np.array([[0.0, 0.0, 3.0], [2.0, 0.0, 0.0], [0.0, -1.5, 0.0], [4.0, 4.5, 0.0]])
    assert horizontal_distance(pos, fp) == pytest.approx([0.0, 1.0, 1.0, 5.0])


def test_split_counts_and_shell_rule():
    rng = np.random.default_rng(0)
    pos = rng.uniform(-0.1, 0.1, (2000, 3))
    rad = np.full(2000, 0.002)
    z = split_zone(pos, rad, (-0.02, -0.01, 0.02, 0.01), 0.03)
    d = horizontal_distance(pos, (-0.02, -0.01, 0.02, 0.01))
    assert z.shell_m == pytest.approx(0.005)
    assert np.array_equal(z.active, d <= 0.03)
    assert np.array_equal(z.shell, (d > 0.03) & (d <= 0.035))
    c = z.counts()
    assert c["active"] + c["fixed_shell"] + c["excluded"] == 2000 and c["excluded"] > 0
    for bad in (-1.0, 0.001):  # negative; less than the largest radius (the tool could touch the shell)
        with pytest.raises(ValueError, match="margin"):
            split_zone(pos, rad, (-0.02, -0.01, 0.02, 0.01), bad)
    with pytest.raises(ValueError, match="shell"):
        split_zone(pos, rad, (-0.02, -0.01, 0.02, 0.01), 0.03, shell_m=0.001)


def test_footprint_of_the_three_rod_anchor_over_its_drag():
    spec = load_tool_spec("three_rod")
    motion = PrescribedMotion([0.0, 1.0, 2.0], [[-0.1, 0, 0.1], [-0.1, 0, 0.0], [0.1, 0, 0.0]])
    x_lo, y_lo, x_hi, y_hi = tool_footprint(spec.parts, motion, 2.0)
    r = 0.00325
    assert (x_lo, x_hi) == pytest.approx((-0.1 - r, 0.1 + r), abs=1e-12)
    assert (y_lo, y_hi) == pytest.approx((-0.025 - r, 0.025 + r), abs=1e-12)
    tilted = PrescribedMotion([0.0, 1.0], [[0, 0, 0], [0, 0, 0]],
                              [[0, math.radians(10), 0], [0, math.radians(10), 0]])
    x_lo, _, x_hi, _ = tool_footprint(spec.parts, tilted, 1.0)
    assert x_hi >= 0.08 * math.sin(math.radians(10))  # the rods' tops lean forward

"""SJKR cohesion: attraction k pi R* delta (R* = R for a wall) on every contact.

A sphere resting on a plane balances m g + k pi R delta = kn delta, so it settles at
delta = m g / (kn - k pi R); the attraction re-forms on every new contact, so after a lift-off
and a fall back the sphere returns to the same cohesive equilibrium.
"""
from __future__ import annotations

import math

import pytest

from dem import geometry as geo
from dem.engine.materials import ContactLaw, Material
from dem.engine.simulation import Simulation

R, RHO, KN, G = 0.01, 2500.0, 1e5, 9.81
MASS = RHO * 4.0 / 3.0 * math.pi * R**3
K_COH = 0.6 * KN / (math.pi * R)  # attraction stiffness 0.6 kn: overlap 2.5 x m g / kn


def _sim():
    sim = Simulation((-0.05, -0.05, -0.05), (0.05, 0.05, 0.1), gravity=(0.0, 0.0, -G),
                     record_every=20, threads=1)
    s = sim.add_material(Material("s", density=RHO))
    w = sim.add_material(Material("w", rigid=True))
    law = ContactLaw("linear", kn=KN, ks=KN, restitution=0.3, friction=0.5,
                     cohesion_energy_density=K_COH)
    sim.set_contact(s, s, law)
    sim.set_contact(s, w, law)
    sim.walls.add(geo.PLANE, geo.plane_row((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)), w)
    sim.add_particles([[0.0, 0.0, R]], [R], s)
    return sim


def _settle(sim, max_time=1.0):
    t0 = sim.time

    def at_rest(s_):
        return s_.time - t0 > 0.01 and abs(s_.vel[0, 2]) < 1e-9

    sim.run(duration=max_time, callback=at_rest)
    assert abs(sim.vel[0, 2]) < 1e-9, "did not come to rest"
    return R - sim.pos[0, 2]


def test_cohesive_equilibrium_overlap():
    sim = _sim()
    overlap = _settle(sim)
    assert overlap == pytest.approx(MASS * G / (KN - K_COH * math.pi * R), rel=1e-3)
    # and clearly not the cohesionless m g / kn
    assert overlap > 2.0 * MASS * G / KN


def test_cohesion_reforms_after_lift_off():
    sim = _sim()
    expected = MASS * G / (KN - K_COH * math.pi * R)
    assert _settle(sim) == pytest.approx(expected, rel=1e-3)
    sim.vel[0, 2] = 0.2  # launch upwards: flight time ~2 v / g = 40 ms
    state = {"max_z": 0.0}

    def up(s_):
        state["max_z"] = max(state["max_z"], s_.pos[0, 2])
        return s_.vel[0, 2] < 0.0 and s_.pos[0, 2] < R

    sim.run(duration=0.2, callback=up)
    assert state["max_z"] > R + 1e-3, "the sphere did not lift off"
    assert _settle(sim) == pytest.approx(expected, rel=1e-3)

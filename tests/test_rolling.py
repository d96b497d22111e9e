"""Rolling resistance: a sphere rolling without slip on a plane stops after s = v0^2 / (2 a).

Both rolling models give this: the spring model (epsd2) reaches its cap mu_r R* Fn within a few
steps and slides on it; the constant-torque model (cdt) applies the cap from the start.

Derivation of a (sphere of mass m, radius R, rolling in +x, spin omega about +y, v = omega R):
the rolling-resistance law gives a moment of magnitude M = mu_r R* Fn opposing the rolling,
with R* = R for a wall and Fn = m g (the sphere rests on the plane). Friction F at the contact
point keeps the no-slip constraint. Taking moments about the contact point (F and the normal
force have no arm there), I_contact d(omega)/dt = -M with I_contact = 2/5 m R^2 + m R^2 =
7/5 m R^2, and a = R d(omega)/dt, so a = M R / I_contact = mu_r R m g R / (7/5 m R^2)
= (5/7) mu_r g. The friction needed is |F| = m a = (5/7) mu_r m g, so mu >= (5/7) mu_r avoids
slip; we take mu = 1.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from dem import geometry as geo
from dem.engine.materials import ContactLaw, Material
from dem.engine.simulation import Simulation

R, RHO, KN, G = 0.01, 2500.0, 1e5, 9.81
MASS = RHO * 4.0 / 3.0 * math.pi * R**3
V0 = 0.3


def _rolling_sim(mu_r, model="spring"):
    sim = Simulation((-0.05, -0.05, -0.05), (0.5, 0.05, 0.05), gravity=(0.0, 0.0, -G),
                     record_every=20, threads=1)
    s = sim.add_material(Material("s", density=RHO))
    w = sim.add_material(Material("w", rigid=True))
    law = ContactLaw("linear", kn=KN, ks=KN, restitution=0.3, friction=1.0,
                     rolling_friction=mu_r, rolling_model=model)
    sim.set_contact(s, s, law)
    sim.set_contact(s, w, law)
    sim.walls.add(geo.PLANE, geo.plane_row((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)), w)
    # start at the static overlap m g / kn so that there is no bounce; rolling: omega_y = v / R
    sim.add_particles([[0.0, 0.0, R - MASS * G / KN]], [R], s, velocities=[[V0, 0.0, 0.0]],
                      omegas=[[0.0, V0 / R, 0.0]])
    return sim


@pytest.mark.parametrize("model", ["spring", "constant"])
@pytest.mark.parametrize("mu_r", [0.05, 0.1])
def test_rolling_resistance_stopping_distance(mu_r, model):
    sim = _rolling_sim(mu_r, model)
    a = 5.0 / 7.0 * mu_r * G
    s_expected = V0**2 / (2.0 * a)
    state = {"max_slip": 0.0}

    def stopped(s_):
        slip = abs(s_.vel[0, 0] - s_.omg[0, 1] * R)
        state["max_slip"] = max(state["max_slip"], slip)
        return s_.vel[0, 0] <= 0.0

    sim.run(duration=3.0 * V0 / a, callback=stopped)
    assert sim.vel[0, 0] <= 1e-3 * V0, "the sphere did not stop"
    assert sim.time == pytest.approx(V0 / a, rel=0.03)
    assert sim.pos[0, 0] == pytest.approx(s_expected, rel=0.03)
    assert state["max_slip"] < 1e-2 * V0  # rolled without slipping


def test_no_rolling_resistance_keeps_rolling():
    sim = _rolling_sim(0.0)
    t_run = 0.3
    sim.run(duration=t_run)
    assert sim.vel[0, 0] == pytest.approx(V0, rel=1e-3)
    assert sim.omg[0, 1] * R == pytest.approx(V0, rel=1e-3)
    assert sim.pos[0, 0] == pytest.approx(V0 * sim.time, rel=1e-3)


def test_constant_torque_model_keeps_no_history_and_rejects_unknown_models():
    sim = _rolling_sim(0.1, "constant")
    sim.run(duration=0.02)
    assert sim.omg[0, 1] * R < V0  # it decelerates...
    assert np.all(sim.cand_hist[:, 3:6] == 0.0)  # ...with no moment history
    with pytest.raises(ValueError, match="rolling_model must be 'spring' or 'constant'"):
        ContactLaw("linear", kn=KN, ks=KN, rolling_friction=0.1, rolling_model="cdt")

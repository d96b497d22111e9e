"""SJKR cohesion as LIGGGHTS 3.8 defines it (``cohesion sjkr``): attraction k A while touching,
A the area of the circle where the two surfaces cut (pair), or where the plane cuts the sphere
(wall). The areas here come from the geometry of the intersection circle (its radius a from the
chord of two circles), not from the formula the engine uses.

A sphere resting on a plane balances m g + k pi delta (2 R - delta) = kn delta; the attraction
re-forms on every new contact, so after a lift-off and a fall back the sphere returns to the same
cohesive equilibrium.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from dem import geometry as geo
from dem.engine.contact import contact_law, law_row, sjkr_area
from dem.engine.materials import ContactLaw, Material, pair_table
from dem.engine.simulation import Simulation

R, RHO, KN, G = 0.01, 2500.0, 1e5, 9.81
MASS = RHO * 4.0 / 3.0 * math.pi * R**3
K_COH = 0.3 * KN / (math.pi * R)  # small-overlap attraction stiffness 2 pi R k = 0.6 kn


def circle_area_pair(ri, rj, delta):
    """pi a^2, a the radius of the circle where spheres ri, rj at distance ri + rj - delta cut:
    the plane of the circle lies at x = (d^2 + ri^2 - rj^2) / (2 d) from i's centre."""
    d = ri + rj - delta
    x = (d * d + ri * ri - rj * rj) / (2.0 * d)
    return math.pi * (ri * ri - x * x)


def circle_area_wall(r, delta):
    """pi a^2 of the circle a plane at distance r - delta from the centre cuts from the sphere."""
    d = r - delta
    return math.pi * (r * r - d * d)


def resting_overlap(kn, k, r, m, g):
    """Root of kn delta = m g + k pi delta (2 r - delta) (the stable one, near m g / kn)."""
    a, b, c = k * math.pi, kn - 2.0 * k * math.pi * r, -m * g
    return (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)


CASES = [(0.001, 0.001, 1e-6), (0.001, 0.001, 4e-4), (0.0012, 0.0024, 3e-6),
         (0.0012, 0.0024, 6e-4), (0.002, 0.0005, 3e-4)]


@pytest.mark.parametrize("ri, rj, delta", CASES)
def test_sjkr_area_is_the_intersection_circle(ri, rj, delta):
    r_eff = ri * rj / (ri + rj)
    got = sjkr_area(delta, r_eff, 1.0 / (ri + rj))
    assert got == pytest.approx(circle_area_pair(ri, rj, delta), rel=1e-12)
    # symmetric, and about 2 pi R* delta only for small overlaps
    assert sjkr_area(delta, r_eff, 1.0 / (rj + ri)) == got
    small = delta / min(ri, rj) < 1e-2
    assert (got == pytest.approx(2.0 * math.pi * r_eff * delta, rel=1e-2)) == small


@pytest.mark.parametrize("r, delta", [(0.001, 1e-7), (0.001, 5e-4), (0.0024, 1.5e-3)])
def test_sjkr_area_wall_is_the_plane_cut(r, delta):
    assert sjkr_area(delta, r, 0.0) == pytest.approx(circle_area_wall(r, delta), rel=1e-12)


def _law_tuple(k, model="linear"):
    mats = [Material("s", density=RHO, youngs=5e6, poisson=0.3)]
    law = ContactLaw(model, kn=KN, ks=KN, restitution=0.5, friction=0.5,
                     cohesion_energy_density=k)
    return law_row(pair_table(mats, {(0, 0): law}), 0, 0)


def _fn(law, delta, r_eff, inv_rsum):
    out = contact_law(law, delta, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, r_eff, inv_rsum,
                      1e-5, 1e-6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return out[0]


@pytest.mark.parametrize("model", ["linear", "hertz"])
@pytest.mark.parametrize("ri, rj, delta", CASES)
def test_law_subtracts_k_times_area(model, ri, rj, delta):
    k = 3e4
    r_eff = ri * rj / (ri + rj)
    diff = _fn(_law_tuple(k, model), delta, r_eff, 1 / (ri + rj)) - \
        _fn(_law_tuple(0.0, model), delta, r_eff, 1 / (ri + rj))
    assert -diff == pytest.approx(k * circle_area_pair(ri, rj, delta), rel=1e-10)
    wall = _fn(_law_tuple(k, model), delta, ri, 0.0) - _fn(_law_tuple(0.0, model), delta, ri, 0.0)
    assert -wall == pytest.approx(k * circle_area_wall(ri, delta), rel=1e-10)


def test_no_cohesion_when_apart():
    law = _law_tuple(3e4)
    assert _fn(law, -1e-6, 5e-4, 1.0 / 2e-3) == 0.0
    assert _fn(law, 0.0, 5e-4, 0.0) == 0.0


def _static_sim(k, positions, radii, wall: bool):
    sim = Simulation((-0.02, -0.02, -0.02), (0.02, 0.02, 0.02), gravity=(0.0, 0.0, 0.0),
                     record_every=1, threads=1)
    s = sim.add_material(Material("s", density=RHO))
    w = sim.add_material(Material("w", rigid=True))
    law = ContactLaw("linear", kn=KN, ks=KN, restitution=0.5, friction=0.5,
                     cohesion_energy_density=k)
    sim.set_contact(s, s, law)
    sim.set_contact(s, w, law)
    if wall:
        sim.walls.add(geo.PLANE, geo.plane_row((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)), w)
    # placed apart (the engine refuses large initial overlaps), then moved into place
    sim.add_particles([[0.008 * n, 0.0, 0.01] for n in range(len(radii))], radii, s)
    sim.prepare()
    sim.pos[:] = positions
    sim._rebuild()
    sim._prime_forces(np.array([0.0, 0.0, 0.0, 0.0, (0.5 * sim.skin) ** 2]), np.zeros(1, np.int64))
    return sim


@pytest.mark.parametrize("ri, rj, delta", CASES)
def test_engine_pair_force(ri, rj, delta):
    """Through the pair kernel: F = (kn delta - k A) n on i, minus that on j."""
    k = 3e4
    d = ri + rj - delta
    sim = _static_sim(k, [[0.0, 0.0, 0.0], [d, 0.0, 0.0]], [ri, rj], wall=False)
    fn = KN * delta - k * circle_area_pair(ri, rj, delta)
    for a, b in ((0, 1), (1, 0)):
        n = (sim.pos[a] - sim.pos[b]) / d
        np.testing.assert_allclose(sim.force[a], fn * n, rtol=1e-9, atol=1e-12 * abs(fn))


@pytest.mark.parametrize("r, delta", [(0.001, 1e-7), (0.001, 5e-4), (0.0024, 1.5e-3)])
def test_engine_wall_force(r, delta):
    k = 3e4
    sim = _static_sim(k, [[0.0, 0.0, r - delta]], [r], wall=True)
    fn = KN * delta - k * circle_area_wall(r, delta)
    np.testing.assert_allclose(sim.force[0], [0.0, 0.0, fn], rtol=1e-9, atol=1e-12 * abs(fn))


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
    assert overlap == pytest.approx(resting_overlap(KN, K_COH, R, MASS, G), rel=1e-3)
    # and clearly not the cohesionless m g / kn, nor the old pi R k delta attraction
    assert overlap > 2.0 * MASS * G / KN
    assert overlap > 1.2 * MASS * G / (KN - K_COH * math.pi * R)


def test_cohesion_reforms_after_lift_off():
    sim = _sim()
    expected = resting_overlap(KN, K_COH, R, MASS, G)
    assert _settle(sim) == pytest.approx(expected, rel=1e-3)
    sim.vel[0, 2] = 0.2  # launch upwards: flight time ~2 v / g = 40 ms
    state = {"max_z": 0.0}

    def up(s_):
        state["max_z"] = max(state["max_z"], s_.pos[0, 2])
        return s_.vel[0, 2] < 0.0 and s_.pos[0, 2] < R

    sim.run(duration=0.2, callback=up)
    assert state["max_z"] > R + 1e-3, "the sphere did not lift off"
    assert _settle(sim) == pytest.approx(expected, rel=1e-3)


def test_card_wall_cohesion_is_optional():
    from dem.io.card import card_from_dict, load_card

    card = load_card(None)
    assert card.surface_law("wall").cohesion_energy_density == 0.0
    d = card.data
    d["wall"]["cohesion_energy_density_J_per_m3"] = 2e4
    d["contact"]["cohesion_energy_density_J_per_m3"] = 3e4
    c2 = card_from_dict(d)
    assert c2.surface_law("wall").cohesion_energy_density == 2e4
    assert c2.surface_law("tool").cohesion_energy_density == 0.0
    assert c2.contact_law().cohesion_energy_density == 3e4
    d["tool"]["cohesion_energy_density_J_per_m3"] = -1.0
    with pytest.raises(ValueError, match="tool.cohesion_energy_density_J_per_m3"):
        card_from_dict(d)

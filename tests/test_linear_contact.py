"""Linear spring-dashpot contact: closed-form restitution and duration, static equilibrium,
energy conservation of an elastic collision, and input validation."""
from __future__ import annotations

import math

import numpy as np
import pytest

from dem import geometry as geo
from dem.trials.impact import run_impact
from dem.engine.materials import ContactLaw, Material
from dem.engine.simulation import Simulation

R, RHO, KN = 0.01, 2500.0, 1e5
MASS = RHO * 4.0 / 3.0 * math.pi * R**3
G = 9.81


@pytest.mark.parametrize("e", [0.1, 0.3, 0.7, 1.0])
@pytest.mark.parametrize("target", ["wall", "sphere"])
def test_linear_restitution_and_duration(target, e):
    res = run_impact("linear", target, R, RHO, None, 0.3, kn=KN, ks=KN, restitution=e,
                     friction=0.0, vn=1.0, steps_per_contact=1000)
    m_eff = MASS if target == "wall" else 0.5 * MASS
    ln_e = math.log(e)
    zeta = -ln_e / math.sqrt(math.pi**2 + ln_e**2)
    omega_n = math.sqrt(KN / m_eff)
    e_cf = math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta**2))
    t_cf = math.pi / (omega_n * math.sqrt(1.0 - zeta**2))
    # velocity Verlet evaluates the dashpot with the half-step velocity: a first-order error
    # (-0.2 % at e = 0.1 and 1000 steps per contact, -0.07 % at 4000)
    assert res.restitution == pytest.approx(e_cf, rel=5e-3)
    assert res.contact_duration_s == pytest.approx(t_cf, rel=2e-3)
    # elastic peak overlap v / omega_n
    if e == 1.0:
        assert res.max_overlap_m == pytest.approx(1.0 / omega_n, rel=2e-3)


def _resting_sim(kn=KN, restitution=0.3, cohesion=0.0):
    sim = Simulation((-0.05, -0.05, -0.05), (0.05, 0.05, 0.05), gravity=(0.0, 0.0, -G),
                     record_every=50, threads=1)
    s = sim.add_material(Material("s", density=RHO))
    w = sim.add_material(Material("w", rigid=True))
    law = ContactLaw("linear", kn=kn, ks=kn, restitution=restitution, friction=0.5,
                     cohesion_energy_density=cohesion)
    sim.set_contact(s, s, law)
    sim.set_contact(s, w, law)
    sim.walls.add(geo.PLANE, geo.plane_row((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)), w)
    sim.add_particles([[0.0, 0.0, R]], [R], s)
    return sim


def test_resting_sphere_overlap_mg_over_kn():
    sim = _resting_sim()

    def at_rest(s):
        return s.time > 0.01 and abs(s.vel[0, 2]) < 1e-9

    sim.run(duration=1.0, callback=at_rest)
    assert abs(sim.vel[0, 2]) < 1e-9, "did not come to rest"
    overlap = R - sim.pos[0, 2]
    assert overlap == pytest.approx(MASS * G / KN, rel=1e-3)
    assert sim.force[0, 2] == pytest.approx(0.0, abs=1e-6 * MASS * G)


@pytest.mark.parametrize("model", ["linear", "hertz"])
def test_elastic_collision_conserves_energy(model):
    """Off-centre frictionless elastic collision of two spheres (the normal turns during the
    contact), fine time step: kinetic energy after = before to 1e-6.

    The contact starts between two steps, so velocity Verlet has a phase-dependent energy error
    (about 2e-5 at dt = 0.02 sqrt(m/kn), 3e-7 at 0.001, the same as a hand-written Verlet of
    the bare spring): hence the fine step."""
    if model == "linear":
        law = ContactLaw("linear", kn=KN, ks=KN, restitution=1.0, friction=0.0)
        mat = Material("s", density=RHO)
    else:
        law = ContactLaw("hertz", restitution=1.0, friction=0.0)
        mat = Material("s", density=RHO, youngs=1e8, poisson=0.3)
    sim = Simulation((-0.1, -0.1, -0.1), (0.1, 0.1, 0.1), gravity=(0.0, 0.0, 0.0),
                     record_every=10, threads=1)
    s = sim.add_material(mat)
    sim.set_contact(s, s, law)
    sim.add_particles([[-0.81 * R, 0.0, 0.6 * R], [0.81 * R, 0.0, -0.6 * R]], [R, R], s,
                      velocities=[[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]],
                      omegas=[[0.0, 0.0, 5.0], [1.0, 0.0, 0.0]])
    sim.prepare()
    sim.dt = 0.001 * sim.dt_limit  # fine step
    ke0 = sim.kinetic_energy()
    state = {"touched": False}

    def separated(s_):
        d = np.linalg.norm(s_.pos[0] - s_.pos[1])
        if d < 2.0 * R:
            state["touched"] = True
        return state["touched"] and d > 2.0 * R + 1e-4

    sim.run(duration=0.05, callback=separated)
    assert state["touched"], "the spheres never collided"
    ke1 = sim.kinetic_energy()
    assert ke1 == pytest.approx(ke0, rel=1e-6)
    # momentum conserved and the collision really deflected the spheres
    assert np.allclose(sim.vel.sum(axis=0), 0.0, atol=1e-9)
    assert abs(sim.vel[0, 2]) > 0.1


# ---------------------------------------------------------------- input validation
def test_bad_radius():
    with pytest.raises(ValueError, match="radius"):
        run_impact("linear", "wall", -0.01, RHO, None, 0.3, kn=KN, ks=KN, vn=1.0)
    sim = _resting_sim()
    with pytest.raises(ValueError, match="radi"):
        sim.add_particles([[0.0, 0.0, 0.03]], [-0.01], 0)


def test_bad_density():
    with pytest.raises(ValueError, match="density"):
        Material("x", density=-1.0)
    with pytest.raises(ValueError, match="density"):
        run_impact("linear", "wall", R, -5.0, None, 0.3, kn=KN, ks=KN, vn=1.0)


@pytest.mark.parametrize("kn", [-1.0, 0.0, float("nan")])
def test_bad_kn(kn):
    with pytest.raises(ValueError, match="kn"):
        ContactLaw("linear", kn=kn, ks=KN)


@pytest.mark.parametrize("nu", [-1.0, -1.5, 0.5, 0.7, float("nan")])
def test_bad_poisson(nu):
    with pytest.raises(ValueError, match="poisson"):
        Material("x", density=RHO, youngs=1e9, poisson=nu)


def test_poisson_open_range_accepts_inside():
    Material("x", density=RHO, youngs=1e9, poisson=-0.99)
    Material("x", density=RHO, youngs=1e9, poisson=0.499)


def test_bad_friction():
    with pytest.raises(ValueError, match="friction"):
        ContactLaw("linear", kn=KN, ks=KN, friction=-0.1)


@pytest.mark.parametrize("e", [0.0, -0.2, 1.5, float("nan")])
def test_bad_restitution(e):
    with pytest.raises(ValueError, match="restitution"):
        ContactLaw("linear", kn=KN, ks=KN, restitution=e)


def test_nan_positions():
    sim = _resting_sim()
    with pytest.raises(ValueError, match="positions"):
        sim.add_particles([[0.0, float("nan"), 0.03]], [R], 0)


def test_dt_above_stability_limit_names_the_limit():
    # documented linear limit sqrt(2 m_min / (Z k_eff)), Z = 6, k_eff = max(kn, 3.5 ks)
    limit = math.sqrt(2.0 * MASS / (6.0 * 3.5 * KN))
    sim = Simulation((-0.05, -0.05, -0.05), (0.05, 0.05, 0.05), dt=2.0 * limit, threads=1)
    s = sim.add_material(Material("s", density=RHO))
    sim.set_contact(s, s, ContactLaw("linear", kn=KN, ks=KN))
    sim.add_particles([[0.0, 0.0, 0.0]], [R], s)
    with pytest.raises(ValueError, match="dt") as info:
        sim.run(steps=1)
    msg = str(info.value)
    assert "stability limit" in msg
    assert f"{limit:.4g}" in msg

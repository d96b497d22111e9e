"""The Hertz time-step limit: a fraction of the Rayleigh time of the smallest particle.

T_R = pi R sqrt(rho / G) / (0.1631 nu + 0.8766): the time a Rayleigh surface wave takes to cross
half the sphere (0.1631 nu + 0.8766 approximates the Rayleigh-wave speed over the shear-wave
speed; the form used in the DEM literature after Ning 1995 and Li, Xu & Thornton 2005). Common
practice (e.g. the EDEM guidance) is dt = 0.2-0.4 T_R; this engine allows 0.3 T_R
(HERTZ_LIMIT_FRACTION_OF_RAYLEIGH) and runs at half the limit by default. The expected values
are computed by hand below, not by the engine's helper.
"""
from __future__ import annotations

import math

import pytest

from dem import ContactLaw, Material, Simulation

GLASS = dict(density=2800.0, youngs=48e9, poisson=0.20)      # G = 20 GPa
AL = dict(density=2699.0, youngs=70e9, poisson=0.30)         # G = 26.923 GPa
T_R_GLASS_1MM = 1.292840e-6    # pi 1e-3 sqrt(2800 / 2e10) / (0.1631 * 0.2 + 0.8766) s
T_R_AL_05MM = 5.373639e-7      # pi 5e-4 sqrt(2699 / 2.6923e10) / (0.1631 * 0.3 + 0.8766) s


def _sim(materials, radii, dt=None):
    sim = Simulation((-0.1,) * 3, (0.1,) * 3, gravity=(0.0, 0.0, 0.0), dt=dt, threads=1)
    ids = [sim.add_material(Material(f"m{k}", **m)) for k, m in enumerate(materials)]
    for a in ids:
        for b in ids:
            if a <= b:
                sim.set_contact(a, b, ContactLaw("hertz", restitution=0.5, friction=0.5))
    for k, (mat, r) in enumerate(radii):
        sim.add_particles([[0.01 * k - 0.04, 0.0, 0.0]], [r], ids[mat])
    return sim


def test_rayleigh_formula_by_hand():
    g = GLASS["youngs"] / (2.0 * (1.0 + GLASS["poisson"]))
    t_r = math.pi * 1e-3 * math.sqrt(GLASS["density"] / g) / (0.1631 * GLASS["poisson"] + 0.8766)
    assert t_r == pytest.approx(T_R_GLASS_1MM, rel=1e-6)


def test_hertz_limit_is_0_3_rayleigh_of_the_smallest_particle_and_default_half_of_it():
    """One material, radii 1, 2, 3 mm: limit = 0.3 T_R(1 mm) (1e-6); the run uses 0.5 x the
    limit unless asked; a fraction f gives f x limit; above the limit is refused."""
    sim = _sim([GLASS], [(0, 3e-3), (0, 1e-3), (0, 2e-3)])
    assert sim.stable_time_step() == pytest.approx(0.3 * T_R_GLASS_1MM, rel=1e-6)
    sim.prepare()
    assert sim.dt == pytest.approx(0.15 * T_R_GLASS_1MM, rel=1e-6)
    sim.set_time_step(fraction=0.2)
    sim.prepare()
    assert sim.dt == pytest.approx(0.2 * 0.3 * T_R_GLASS_1MM, rel=1e-6)
    with pytest.raises(ValueError, match="fraction"):
        sim.set_time_step(fraction=1.5)
    bad = _sim([GLASS], [(0, 1e-3)], dt=1.01 * 0.3 * T_R_GLASS_1MM)
    with pytest.raises(ValueError, match="stability limit"):
        bad.prepare()


def test_hertz_limit_takes_the_smaller_rayleigh_time_of_two_materials():
    """Glass 1 mm (T_R 1.293 us) and aluminium 0.5 mm (T_R 0.537 us): the limit follows the
    aluminium sphere, 0.3 x 0.5374 us (1e-6), not the smallest radius of another material."""
    sim = _sim([GLASS, AL], [(0, 1e-3), (1, 0.5e-3), (0, 2e-3)])
    assert sim.stable_time_step() == pytest.approx(0.3 * T_R_AL_05MM, rel=1e-6)
    sim2 = _sim([GLASS, AL], [(0, 0.2e-3), (1, 0.5e-3)])   # a 0.2 mm glass sphere is smaller still
    assert sim2.stable_time_step() == pytest.approx(0.3 * 0.2 * T_R_GLASS_1MM, rel=1e-6)

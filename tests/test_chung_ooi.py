"""Chung & Ooi (2011) particle-impact benchmarks (../shared/reference/chung_ooi_2011.md).

Every quantity is checked against the published table AND against the closed form (Hertz,
Coulomb sliding), never against earlier engine output.
"""
from __future__ import annotations

import math

import pytest

from dem.trials.impact import run_impact

STEPS = 500  # steps per estimated contact time; the errors below are ~1e-3 at this resolution


def hertz_closed_form(target, radius, density, youngs, poisson, v):
    """(delta_max, F_max, t_c) of an elastic Hertz impact at relative normal speed v."""
    m = density * 4.0 / 3.0 * math.pi * radius**3
    if target == "wall":
        r_eff, m_eff, e_star = radius, m, youngs / (1.0 - poisson**2)
    else:  # two identical spheres
        r_eff, m_eff, e_star = 0.5 * radius, 0.5 * m, youngs / (2.0 * (1.0 - poisson**2))
    delta = (15.0 * m_eff * v**2 / (16.0 * e_star * math.sqrt(r_eff))) ** 0.4
    force = 4.0 / 3.0 * e_star * math.sqrt(r_eff) * delta**1.5
    t_c = 2.868 * (m_eff**2 / (r_eff * e_star**2 * v)) ** 0.2
    return delta, force, t_c


# (target, R, rho, E, nu, v, table delta_max m, table F_max N, table t_c s)
NORMAL_CASES = {
    "t1-glass": ("sphere", 0.010, 2800.0, 48e9, 0.20, 20.0, 274.1e-6, 10.70e3, 40.34e-6),
    "t1-limestone": ("sphere", 0.010, 2500.0, 20e9, 0.25, 20.0, 368.3e-6, 7.108e3, 54.20e-6),
    "t2-Al": ("wall", 0.10, 2699.0, 70e9, 0.30, 0.2, 49.72e-6, 11.37e3, 731.7e-6),
    "t2-Mg": ("wall", 0.10, 1800.0, 40e9, 0.35, 0.2, 52.12e-6, 7.233e3, 767.1e-6),
}


@pytest.mark.parametrize("case", list(NORMAL_CASES))
def test_elastic_normal_impact(case):
    target, r, rho, e_mod, nu, v, d_tab, f_tab, t_tab = NORMAL_CASES[case]
    res = run_impact("hertz", target, r, rho, e_mod, nu, restitution=1.0, friction=0.0, vn=v,
                     steps_per_contact=STEPS)
    d_cf, f_cf, t_cf = hertz_closed_form(target, r, rho, e_mod, nu, v)
    # the table itself must agree with the closed forms (guards the reference transcription)
    assert d_tab == pytest.approx(d_cf, rel=5e-3)
    assert f_tab == pytest.approx(f_cf, rel=5e-3)
    assert t_tab == pytest.approx(t_cf, rel=5e-3)
    for measured, table, closed in ((res.max_overlap_m, d_tab, d_cf),
                                    (res.max_normal_force_N, f_tab, f_cf),
                                    (res.contact_duration_s, t_tab, t_cf)):
        assert measured == pytest.approx(table, rel=0.02)
        assert measured == pytest.approx(closed, rel=0.02)
    assert res.restitution == pytest.approx(1.0, abs=1e-4)


T3_MATERIALS = {"Al-oxide": (4000.0, 380e9, 0.23), "cast-iron": (7000.0, 100e9, 0.25)}


@pytest.mark.parametrize("e", [0.2, 0.4, 0.6, 0.8, 1.0])
@pytest.mark.parametrize("material", list(T3_MATERIALS))
@pytest.mark.parametrize("model", ["hertz", "linear"])
def test_restitution_normal_impact(model, material, e):
    rho, e_mod, nu = T3_MATERIALS[material]
    if model == "hertz":
        res = run_impact("hertz", "wall", 0.0025, rho, e_mod, nu, restitution=e, friction=0.0,
                         vn=3.9, steps_per_contact=STEPS)
    else:  # kn = 1e6 N/m: contact time ~50-70 us, comparable to the Hertz one
        res = run_impact("linear", "wall", 0.0025, rho, None, nu, kn=1e6, ks=1e6,
                         restitution=e, friction=0.0, vn=3.9, steps_per_contact=STEPS)
    assert res.restitution == pytest.approx(e, rel=0.01)


# test 4: Al oxide, R = 2.5 mm, |v| = 3.9 m/s, mu = 0.092, e = 0.98
T4_TABLE = {5: (0.948, -19.3), 10: (0.687, -213.0), 20: (0.616, -510.6), 30: (0.684, -616.5),
            40: (0.781, -544.8), 50: (0.845, -457.0), 60: (0.893, -357.5), 70: (0.932, -246.2),
            80: (0.966, -126.3), 85: (0.983, -63.1)}
T4_R, T4_V, T4_MU, T4_E = 0.0025, 3.9, 0.092, 0.98


def _oblique_t4(angle_deg):
    th = math.radians(angle_deg)
    return run_impact("hertz", "wall", T4_R, 4000.0, 380e9, 0.23, restitution=T4_E,
                      friction=T4_MU, vn=T4_V * math.cos(th), vt=T4_V * math.sin(th),
                      steps_per_contact=STEPS)


@pytest.mark.parametrize("angle", [40, 50, 60, 70, 80, 85])
def test_oblique_gross_sliding(angle):
    th = math.radians(angle)
    assert math.tan(th) > 3.5 * T4_MU * (1.0 + T4_E)  # inside the gross-sliding range
    res = _oblique_t4(angle)
    et_tab, om_tab = T4_TABLE[angle]
    et_cf = 1.0 - T4_MU * (1.0 + T4_E) / math.tan(th)
    om_cf = 5.0 * T4_MU * (1.0 + T4_E) * T4_V * math.cos(th) / (2.0 * T4_R)
    assert res.tangential_restitution == pytest.approx(et_tab, rel=0.05)
    assert res.tangential_restitution == pytest.approx(et_cf, rel=0.05)
    assert res.rebound_omega_rad_s < 0.0  # sliding forward, starts rolling forward: C&O sign
    assert abs(res.rebound_omega_rad_s) == pytest.approx(abs(om_tab), rel=0.05)
    assert abs(res.rebound_omega_rad_s) == pytest.approx(om_cf, rel=0.05)


@pytest.mark.parametrize("angle", [5, 10, 20, 30])
def test_oblique_sticking_range(angle):
    """Sticking/partial-slip range: depends on the tangential stiffness model (Mindlin no-slip
    spring + Coulomb cap here vs. the paper's analytical solution), so a looser check.
    Measured at 500 steps/contact: e_t 0.959/0.697/0.621/0.685 (table 0.948/0.687/0.616/0.684),
    omega' -14.0/-204/-504/-614 rad/s (table -19.3/-213/-511/-617)."""
    res = _oblique_t4(angle)
    et_tab, om_tab = T4_TABLE[angle]
    assert res.tangential_restitution == pytest.approx(et_tab, rel=0.03)
    assert res.rebound_omega_rad_s < 0.0
    if angle >= 10:
        assert res.rebound_omega_rad_s == pytest.approx(om_tab, rel=0.05)
    else:  # 5 deg: tiny spin, most sensitive to the stiffness model: right sign and magnitude
        assert 0.5 * abs(om_tab) < abs(res.rebound_omega_rad_s) < 1.5 * abs(om_tab)


T5_MATERIALS = {"steel": (7850.0, 208e9, 0.30), "polyethylene": (1400.0, 1e9, 0.40)}


@pytest.mark.parametrize("ratio", [6.0, 10.0, 15.0])
@pytest.mark.parametrize("material", list(T5_MATERIALS))
def test_normalised_rebound_spin_plateau(material, ratio):
    rho, e_mod, nu = T5_MATERIALS[material]
    mu, vn, r = 0.3, 5.0, 0.0025
    res = run_impact("hertz", "wall", r, rho, e_mod, nu, restitution=1.0, friction=mu, vn=vn,
                     vt=ratio * mu * vn, steps_per_contact=STEPS)
    normalised = r * res.rebound_omega_rad_s / (mu * vn)
    assert normalised == pytest.approx(-5.0 * (1.0 + 1.0) / 2.0, rel=0.05)

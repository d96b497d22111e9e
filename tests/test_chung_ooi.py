"""Chung & Ooi (2011) particle-impact benchmarks (../shared/reference/chung_ooi_2011.md).

Every quantity is checked against the published table AND against the closed form (Hertz,
Coulomb sliding), never against earlier engine output.
"""
from __future__ import annotations

import math

import numpy as np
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


# ---------------------------------------------------------------- tests 6-8: spin
# Chung & Ooi's tests 6-8 keep the normal speed constant and vary the spin: 6, a spinning sphere
# on a rigid plane; 7, two identical spheres; 8, two spheres of unequal radii (R* and each
# sphere's own torque lever). The reference page gives no table for them, so the expectations
# are the rigid-body impulse closed forms (Maw, Barber & Fawcett 1976; Thornton & Yin 1991),
# exact for any tangential model with Coulomb friction while the contact slides throughout
# (|u0| > 3.5 mu (1 + e) vn, u0 the initial slip of the contact points), and in every regime
# the conservation of angular momentum (about the contact point for the plane; of the pair,
# exactly, for two spheres). Set-up after test 2: Al alloy, vn = 0.2 m/s; mu = 0.4, e = 1.
AL = (2699.0, 70e9, 0.30)
T6_MU, T6_VN = 0.4, 0.2


@pytest.mark.parametrize("omega", [1.0, 3.0, 10.0, 20.0, 40.0])
def test_t6_spinning_sphere_on_a_plane(omega):
    """Sphere R = 0.1 m spinning at omega about +y hits the plane at vn = 0.2 m/s, no sideways
    speed. Sliding throughout (R omega > 3.5 mu (1+e) vn = 0.56 m/s, omega > 5.6 rad/s):
    v_x' = mu (1+e) vn, omega' = omega - 5 mu (1+e) vn / (2R) (0.2 %; measured 0.16000 m/s and
    6.0016 / 16.0016 / 36.0016 rad/s at omega 10 / 20 / 40, closed form 0.16 and 6 / 16 / 36). Any omega: I omega + m R v_x
    is conserved (friction acts at the contact point; the lever r - delta makes it exact to
    ~delta/R = 5e-4, tolerance 2e-3 of I omega0)."""
    rho, e_mod, nu = AL
    r = 0.10
    res = run_impact("hertz", "wall", r, rho, e_mod, nu, restitution=1.0, friction=T6_MU,
                     vn=T6_VN, omega=omega, steps_per_contact=STEPS)
    m = rho * 4.0 / 3.0 * math.pi * r**3
    inertia = 0.4 * m * r**2
    w_out = -res.rebound_omega_rad_s        # run_impact reports the spin about t x n = -y
    assert res.restitution == pytest.approx(1.0, abs=1e-3)
    l0, l1 = inertia * omega, inertia * w_out + m * r * res.rebound_vt_m_s
    assert abs(l1 - l0) < 2e-3 * abs(l0), (l0, l1)
    jt = T6_MU * 2.0 * T6_VN                 # mu (1 + e) vn
    if r * omega > 3.5 * jt:                 # gross sliding: the closed forms
        assert res.rebound_vt_m_s == pytest.approx(jt, rel=2e-3)
        assert w_out == pytest.approx(omega - 2.5 * jt / r, rel=2e-3)
    else:                                    # sticking: the spin is reduced, not reversed
        assert 0.0 < res.rebound_vt_m_s < jt and 0.0 < w_out < omega


def _pair_impact(r1, r2, vn, w1, w2, mu, steps=STEPS, material=AL):
    """Sphere 1 (radius r1, above) and sphere 2 (r2, below) approach along z at the relative
    speed vn (zero total momentum), spins w1, w2 about +y; Hertz, e = 1, friction mu, no
    gravity. Returns (v1, w1, v2, w2 after; max normal force; contact duration; masses)."""
    from dem import ContactLaw, Material, Simulation

    rho, e_mod, nu = material
    m1, m2 = (rho * 4.0 / 3.0 * math.pi * r**3 for r in (r1, r2))
    m_eff, r_eff = m1 * m2 / (m1 + m2), r1 * r2 / (r1 + r2)
    e_star = e_mod / (2.0 * (1.0 - nu**2))
    t_c = 2.868 * (m_eff**2 / (r_eff * e_star**2 * vn)) ** 0.2
    span = 4.0 * (r1 + r2)
    sim = Simulation((-span,) * 3, (span,) * 3, gravity=(0.0, 0.0, 0.0), dt=t_c / steps,
                     record_every=1, skin=0.5 * min(r1, r2), threads=1)
    s = sim.add_material(Material("s", density=rho, youngs=e_mod, poisson=nu))
    sim.set_contact(s, s, ContactLaw("hertz", restitution=1.0, friction=mu))
    u1, u2 = m2 / (m1 + m2) * vn, m1 / (m1 + m2) * vn
    sim.add_particles([[0.0, 0.0, r1], [0.0, 0.0, -r2]], [r1, r2], s,
                      velocities=[[0.0, 0.0, -u1], [0.0, 0.0, u2]],
                      omegas=[[0.0, w1, 0.0], [0.0, w2, 0.0]], check_overlap=False)
    st = {"f": 0.0, "t_end": None, "prev": 0.0, "seen": False}

    def watch(_s):
        o = np.argsort(sim.ids)
        d = sim.pos[o[0]] - sim.pos[o[1]]
        dist = float(np.linalg.norm(d))
        delta = r1 + r2 - dist
        st["f"] = max(st["f"], float(sim.force[o[0]] @ d) / dist)
        if delta > 0.0:
            st["seen"] = True
        elif st["seen"]:
            prev = st["prev"]
            st["t_end"] = sim.time - sim.dt + (prev / (prev - delta)) * sim.dt
            return True
        st["prev"] = delta
        return False

    sim.run(steps=50 * steps, callback=watch)
    assert st["t_end"] is not None
    o = np.argsort(sim.ids)
    return (sim.vel[o[0]].copy(), sim.omg[o[0]].copy(), sim.vel[o[1]].copy(), sim.omg[o[1]].copy(),
            st["f"], st["t_end"], m1, m2, sim.pos[o].copy())


def _check_pair(r1, r2, vn, w1, w2, mu):
    rho, e_mod, nu = AL
    v1, o1, v2, o2, f_max, t_c, m1, m2, x = _pair_impact(r1, r2, vn, w1, w2, mu)
    i1, i2 = 0.4 * m1 * r1**2, 0.4 * m2 * r2**2
    # momentum and angular momentum of the pair: exact (the two levers meet at one point)
    p = m1 * v1 + m2 * v2
    assert np.abs(p).max() < 1e-9 * m1 * vn
    l0 = i1 * w1 + i2 * w2                    # (about y; the centres start on the z axis)
    l1 = (i1 * o1[1] + i2 * o2[1] + m1 * np.cross(x[0], v1)[1] + m2 * np.cross(x[1], v2)[1])
    assert abs(l1 - l0) < 1e-9 * max(abs(l0), i1 * abs(w1) + i2 * abs(w2)), (l0, l1)
    # normal: e = 1 and Hertz with R* = r1 r2 / (r1 + r2), m* = m1 m2 / (m1 + m2)
    vn_out = v1[2] - v2[2]
    assert vn_out == pytest.approx(vn, rel=2e-3)
    m_eff, r_eff = m1 * m2 / (m1 + m2), r1 * r2 / (r1 + r2)
    e_star = e_mod / (2.0 * (1.0 - nu**2))
    delta = (15.0 * m_eff * vn**2 / (16.0 * e_star * math.sqrt(r_eff))) ** 0.4
    assert f_max == pytest.approx(4.0 / 3.0 * e_star * math.sqrt(r_eff) * delta**1.5, rel=0.01)
    assert t_c == pytest.approx(2.868 * (m_eff**2 / (r_eff * e_star**2 * vn)) ** 0.2, rel=0.01)
    # tangential: slip of the contact points u = v1x - v2x - r1 w1 - r2 w2; while it slides
    # throughout, the impulse on 1 is J = -sign(u0) mu (1 + e) m* vn, and each sphere turns by
    # its own lever: dv1 = J/m1, dv2 = -J/m2, dw1 = -r1 J / I1, dw2 = -r2 J / I2
    u0 = -r1 * w1 - r2 * w2
    jn = m_eff * 2.0 * vn
    if abs(u0) > 3.5 * mu * 2.0 * vn:
        j = -math.copysign(mu * jn, u0)
        assert v1[0] == pytest.approx(j / m1, rel=2e-3)
        assert v2[0] == pytest.approx(-j / m2, rel=2e-3)
        assert o1[1] - w1 == pytest.approx(-r1 * j / i1, rel=2e-3)
        assert o2[1] - w2 == pytest.approx(-r2 * j / i2, rel=2e-3)
    else:  # sticking: the slip is reduced and the tangential impulse stays below mu Jn
        u1 = v1[0] - v2[0] - r1 * o1[1] - r2 * o2[1]
        assert abs(m1 * v1[0]) < mu * jn * (1 + 1e-6) and abs(u1) < abs(u0)
    return v1, o1, v2, o2


@pytest.mark.parametrize("omega", [1.0, 10.0, 40.0])
def test_t7_oblique_impact_of_two_identical_spheres(omega):
    """Two R = 0.1 m Al spheres, relative normal speed 0.2 m/s, both spinning at omega about +y
    (the contact points slide past each other at 2 R omega; slides throughout for omega > 2.8
    rad/s): closed forms (0.2 %; measured v1x 0.08001 m/s, dw -1.9995 rad/s against 0.08 and -2), pair momentum and angular momentum (1e-9), Hertz F_max and t_c
    with R* = R/2 (1 %). Opposite spins (run_impact's 'sphere' target) would roll without slip."""
    v1, o1, v2, o2 = _check_pair(0.1, 0.1, T6_VN, omega, omega, T6_MU)
    assert o1[1] == pytest.approx(o2[1], rel=1e-9)  # symmetric


@pytest.mark.parametrize("omega", [1.0, 10.0, 40.0])
def test_t8_oblique_impact_of_unequal_spheres(omega):
    """R1 = 0.1 m above R2 = 0.05 m (m1 = 8 m2, R* = R1/3), relative normal speed 0.2 m/s, the
    big one spinning at omega, the small one still: Hertz F_max and t_c with R* and m* (1 %),
    rebound velocities and spins from the impulse closed forms, each sphere turned by its own
    lever (dw2/dw1 = r2 I1 / (r1 I2) = (r1/r2)^4 = 16 for one density; 0.2 %; measured dw1
    -0.4444, dw2 -7.1090 rad/s against -0.4444 and -7.1111 at omega 10 and 40), pair
    momentum and angular momentum exact (1e-9: the levers li + lj = distance)."""
    v1, o1, v2, o2 = _check_pair(0.1, 0.05, T6_VN, omega, 0.0, T6_MU)

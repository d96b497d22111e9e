"""Contact bonds (linear model): breaking in tension at bond_tensile_N and in shear at
bond_shear_N, bond bookkeeping, no tension without a bond, install_bonds gap tolerance.

No external load exists in the API, so the load is applied by giving the two touching spheres
small opposite velocities: the bond spring decelerates them and its force rises smoothly
(monotonically, ~0.6 % of the strength per step with the fine step below) until it breaks.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from dem.engine.materials import ContactLaw, Material
from dem.engine.simulation import Simulation

R, RHO, KN = 0.01, 2500.0, 1e5
MASS = RHO * 4.0 / 3.0 * math.pi * R**3
M_EFF = 0.5 * MASS
T, S = 2.0, 1.5  # bond strengths (N)


def _pair_sim(bond=True, e=1.0, gap=0.0, velocities=None, skin=0.2 * R):
    sim = Simulation((-0.1, -0.1, -0.1), (0.1, 0.1, 0.1), gravity=(0.0, 0.0, 0.0),
                     record_every=1, skin=skin, threads=1)
    s = sim.add_material(Material("s", density=RHO))
    sim.set_contact(s, s, ContactLaw("linear", kn=KN, ks=KN, restitution=e, friction=0.5,
                                     bond_tensile_N=T, bond_shear_N=S))
    sim.add_particles([[0.0, 0.0, R + 0.5 * gap], [0.0, 0.0, -R - 0.5 * gap]], [R, R], s,
                      velocities=velocities)
    sim.prepare()
    sim.dt = 0.002 * sim.dt_limit  # load increment per step << strength
    if bond:
        assert sim.install_bonds(gap_tolerance=0.0 if gap == 0.0 else 2.0 * gap) == 1
    return sim


def _by_id(sim, pid):
    return int(np.flatnonzero(sim.ids == pid)[0])


def _load_until_break(sim, component):
    """Run, recording the largest tensile (component 'n') or shear ('t') force on particle 0."""
    state = {"max": 0.0, "intact_before": sim.bonds_intact, "broken_before": sim.bonds_broken}

    def watch(s_):
        i, j = _by_id(s_, 0), _by_id(s_, 1)
        d = s_.pos[i] - s_.pos[j]
        n = d / np.linalg.norm(d)
        f = s_.force[i]
        fn = float(f @ n)
        if component == "n":
            load = -fn  # tension pulls i towards j
        else:
            load = float(np.linalg.norm(f - fn * n))
        if s_.bonds_intact == 1:
            state["max"] = max(state["max"], load)
        return s_.bonds_intact == 0

    steps = int(2.0 * math.pi * math.sqrt(M_EFF / KN) / sim.dt)  # one period of the bond
    sim.run(steps=steps, callback=watch)
    return state


def test_bond_breaks_in_tension_at_strength():
    # each sphere at u: amplitude of the bond force sqrt(m* kn) 2u = 1.5 T
    u = 0.75 * T / math.sqrt(M_EFF * KN)
    sim = _pair_sim(velocities=[[0.0, 0.0, u], [0.0, 0.0, -u]])
    state = _load_until_break(sim, "n")
    assert state["intact_before"] == 1 and state["broken_before"] == 0
    assert sim.bonds_intact == 0 and sim.bonds_broken == 1
    assert state["max"] == pytest.approx(T, rel=0.02)
    # broken for good: the spheres fly apart with no further force
    sim.run(steps=2000)
    assert sim.bonds_intact == 0 and sim.bonds_broken == 1
    assert np.allclose(sim.force, 0.0)


def test_bond_breaks_in_shear_at_strength():
    # the contact points also move by the spheres' spin: the tangential spring sees the
    # effective mass 1/m_t = 2 (1/m + R^2/I) = 7/m, i.e. m_t = 2/7 m* (two free spheres)
    u = 0.75 * S / math.sqrt(2.0 / 7.0 * M_EFF * KN)
    sim = _pair_sim(velocities=[[u, 0.0, 0.0], [-u, 0.0, 0.0]])
    state = _load_until_break(sim, "t")
    assert sim.bonds_intact == 0 and sim.bonds_broken == 1
    assert state["max"] == pytest.approx(S, rel=0.02)


def test_bond_below_strength_holds():
    u = 0.95 * 0.5 * T / math.sqrt(M_EFF * KN)  # peak tension 0.95 T
    sim = _pair_sim(velocities=[[0.0, 0.0, u], [0.0, 0.0, -u]])
    state = _load_until_break(sim, "n")
    assert sim.bonds_intact == 1 and sim.bonds_broken == 0
    assert state["max"] == pytest.approx(0.95 * T, rel=0.02)


def test_unbonded_pair_carries_no_tension():
    u = 0.75 * T / math.sqrt(M_EFF * KN)
    sim = _pair_sim(bond=False, e=0.5, velocities=[[0.0, 0.0, u], [0.0, 0.0, -u]])
    state = _load_until_break(sim, "n")
    assert state["max"] <= 0.0
    assert sim.bonds_broken == 0
    assert sim.vel[_by_id(sim, 0), 2] == pytest.approx(u, rel=1e-12)


def test_install_bonds_gap_tolerance():
    g = 1e-4
    sim = Simulation((-0.1, -0.1, -0.1), (0.1, 0.1, 0.1), gravity=(0.0, 0.0, 0.0),
                     record_every=1, skin=0.2 * R, threads=1)
    s = sim.add_material(Material("s", density=RHO))
    sim.set_contact(s, s, ContactLaw("linear", kn=KN, ks=KN, restitution=1.0, friction=0.5,
                                     bond_tensile_N=1e3, bond_shear_N=1e3))
    # pair A (ids 0, 1): gap 0.5 g; pair B (ids 2, 3): gap 2 g, 5 R away along x
    u = 0.01
    sim.add_particles([[0.0, 0.0, R + 0.25 * g], [0.0, 0.0, -R - 0.25 * g],
                       [5 * R, 0.0, R + g], [5 * R, 0.0, -R - g]], [R] * 4, s,
                      velocities=[[0, 0, u], [0, 0, -u], [0, 0, u], [0, 0, -u]])
    assert sim.install_bonds(gap_tolerance=g) == 1
    assert sim.bonds_intact == 1
    pulls = []
    sim.run(steps=200, callback=lambda s: pulls.append(s.force[_by_id(s, 0), 2]) and False)
    # the bonded pair is held by its (unbroken) bond (it pulls particle 0 back at some point:
    # the pair oscillates about its bonded separation); the other flies apart freely
    assert sim.bonds_intact == 1
    assert min(pulls) < 0.0
    assert abs(sim.pos[_by_id(sim, 0), 2] - sim.pos[_by_id(sim, 1), 2]) < 2 * R + 2 * g
    assert sim.vel[_by_id(sim, 2), 2] == pytest.approx(u, rel=1e-12)
    assert np.allclose(sim.force[[_by_id(sim, 2), _by_id(sim, 3)]], 0.0)


# ---------------------------------------------------------------- combined tension and shear
# Opposite velocities (+-un along the line of centres, +-ut across it) load the bond's normal and
# shear springs at once. They are independent linear oscillators: normal force
# A_n sin(w_n t), A_n = 2 un sqrt(m* kn), w_n = sqrt(kn / m*); shear force A_t sin(w_t t),
# A_t = 2 ut sqrt(m_t ks), w_t = sqrt(ks / m_t), m_t = 2/7 m* (see the shear test). The criterion
# (docs/engine.md, PFC linearcbond) is independent: broken for good at the first step where
# tension > T or |Fs| > S, whatever the other component; then an ordinary frictional contact.
W_N = math.sqrt(KN / M_EFF)
M_T = 2.0 / 7.0 * M_EFF
W_T = math.sqrt(KN / M_T)


def _combined(an, at):
    """Run with tension amplitude an (N, > 0 pulls apart, < 0 pushes together first) and shear
    amplitude at (N); return the history of (t, tension, shear, overlap, |xi|, intact)."""
    un, ut = 0.5 * an / math.sqrt(M_EFF * KN), 0.5 * at / math.sqrt(M_T * KN)
    sim = _pair_sim(velocities=[[ut, 0.0, un], [-ut, 0.0, -un]])
    rows = []

    def watch(s):
        i, j = _by_id(s, 0), _by_id(s, 1)
        d = s.pos[i] - s.pos[j]
        dist = np.linalg.norm(d)
        n = d / dist
        fn = float(s.force[i] @ n)
        xi = float(np.linalg.norm(s.pair_hist[:, 0:3], axis=1).max()) if len(s.pair_hist) else 0.0
        rows.append((s.time, -fn, float(np.linalg.norm(s.force[i] - fn * n)), 2 * R - dist, xi,
                     s.bonds_intact))
        return False

    sim.run(steps=int(1.5 * math.pi / W_N / sim.dt), callback=watch)
    return sim, np.array(rows)


@pytest.mark.parametrize("an, at, mode", [(1.5 * T, 0.9 * S, "tension"), (0.9 * T, 1.5 * S, "shear"),
                                          (1.5 * T, 1.5 * S, "first")])
def test_bond_under_tension_and_shear_breaks_on_the_first_strength_reached(an, at, mode):
    """Tension and shear together: the bond breaks at the step where the first of the two
    reaches its strength (1.5 x strength amplitudes: tension at asin(T/A_n)/w_n, shear at
    asin(S/A_t)/w_t), with the other component at its closed-form value, at the overlap
    -T/kn (tension) or the shear spring |xi| = S/ks (shear) of the linear springs (2 %); a
    component below its strength alone never breaks it."""
    sim, h = _combined(an, at)
    assert sim.bonds_broken == 1 and sim.bonds_intact == 0
    last = np.flatnonzero(h[:, 5] == 1)[-1]
    t_b, ten, shear, overlap, xi = h[last, :5]
    t_n = math.asin(T / an) / W_N if an > T else math.inf
    t_s = math.asin(S / at) / W_T if at > S else math.inf
    if mode == "first":
        mode = "tension" if t_n < t_s else "shear"
        assert mode == "shear"  # w_t = sqrt(3.5) w_n: the shear spring gets there first
    want_t = min(t_n, t_s)
    assert t_b == pytest.approx(want_t, rel=0.02, abs=2 * sim.dt)
    if mode == "tension":
        assert ten == pytest.approx(T, rel=0.02) and overlap == pytest.approx(-T / KN, rel=0.02)
        assert shear == pytest.approx(at * math.sin(W_T * t_b), rel=0.02, abs=0.02 * S)
        assert shear < S
    else:
        assert shear == pytest.approx(S, rel=0.02) and xi == pytest.approx(S / KN, rel=0.02)
        assert ten == pytest.approx(an * math.sin(W_N * t_b), rel=0.02, abs=0.02 * T)
        assert ten < T
    # broken for good, no tension after the break: the spheres part (pulling) or the contact
    # goes on as an ordinary one and ends at zero overlap (pushing), never pulling
    after = h[last + 1:]
    assert np.all(after[:, 5] == 0) and np.all(after[:, 1] <= 1e-12)


def test_bond_broken_in_shear_while_pressed_then_carries_no_tension():
    """Pressed together (normal amplitude 0.9 T of compression) and sheared at 1.5 S: the bond
    breaks in shear during the compression; the rebound is an ordinary contact (e = 1): no
    tension at any step after the break, the contact ends at zero overlap and the spheres leave
    with their normal speed (elastic normal spring: 1e-3)."""
    an = -0.9 * T
    sim, h = _combined(an, 1.5 * S)
    last = np.flatnonzero(h[:, 5] == 1)[-1]
    assert sim.bonds_broken == 1 and h[last, 3] > 0.0          # broke while overlapping
    after = h[last + 1:]
    assert np.all(after[:, 1] <= 1e-12), after[:, 1].max()     # never pulls
    apart = after[after[:, 3] < 0.0]
    assert len(apart) and np.all(np.abs(apart[:, 1:3]) < 1e-12)  # no force once apart
    i, j = _by_id(sim, 0), _by_id(sim, 1)
    d = sim.pos[i] - sim.pos[j]
    vn = float((sim.vel[i] - sim.vel[j]) @ d / np.linalg.norm(d))
    assert vn == pytest.approx(abs(an) / math.sqrt(M_EFF * KN), rel=1e-3)

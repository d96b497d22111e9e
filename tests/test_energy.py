"""Energy bookkeeping over many bodies and many collisions (issue 25).

A cluster of linear spring-dashpot spheres collides with itself, no gravity, no walls. The
energy is the kinetic energy (translation + rotation) plus the elastic energy of every contact:
normal 1/2 kn delta^2, tangential 1/2 ks |xi|^2 (xi the tangential spring), rolling
|M_r|^2 / (2 k_r) with k_r = ks R*^2 (docs/engine.md, dem/engine/contact.py). With e = 1 and
friction and rolling limits so large that nothing slips, every force is a spring and the sum is
conserved while the contacts last, but the linear model drops what the tangential and rolling
springs hold where a contact ends (the history is cleared on separation and the Coulomb cap mu Fn
vanishes with Fn): that released energy is counted, and the balance must close. With dissipation
on, the energy never increases.
"""
from __future__ import annotations

import numpy as np
import pytest

from dem import ContactLaw, Material, Simulation

KN = KS = 1e4          # N/m
R, RHO = 0.001, 2500.0


def cluster(restitution, friction, rolling, side=5, seed=0):
    """side^3 spheres on a lattice with 10 % gaps, moving inwards (v = -x / 20 ms) with a random
    part and random spins: every sphere meets its neighbours many times while the cluster
    squeezes and rebounds."""
    m = RHO * 4.0 / 3.0 * np.pi * R**3
    dt = 0.02 * np.sqrt(m / KN)                  # ~110 steps per contact
    sim = Simulation((-0.05,) * 3, (0.05,) * 3, gravity=(0.0, 0.0, 0.0), dt=dt, record_every=20,
                     skin=0.3 * R, threads=1)
    s = sim.add_material(Material("s", density=RHO))
    sim.set_contact(s, s, ContactLaw("linear", kn=KN, ks=KS, restitution=restitution,
                                     friction=friction, rolling_friction=rolling))
    rng = np.random.default_rng(seed)
    g = (np.arange(side) - 0.5 * (side - 1)) * 2.2 * R
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    v = -x / 0.02 + rng.normal(0.0, 0.02, x.shape)
    w = rng.normal(0.0, 20.0, x.shape)
    sim.add_particles(x, np.full(len(x), R), s, velocities=v, omegas=w)
    return sim


def contact_energies(sim):
    """Per touching pair: key (from the particle ids), normal, tangential and rolling energy."""
    i, j = sim.pair_i.astype(np.int64), sim.pair_j.astype(np.int64)
    d = np.linalg.norm(sim.pos[i] - sim.pos[j], axis=1)
    delta = sim.rad[i] + sim.rad[j] - d
    on = delta > 0.0
    i, j, delta, h = i[on], j[on], delta[on], sim.pair_hist[on]
    r_eff = sim.rad[i] * sim.rad[j] / (sim.rad[i] + sim.rad[j])
    a, b = sim.ids[i], sim.ids[j]
    key = np.minimum(a, b) * sim.next_id + np.maximum(a, b)
    e_t = 0.5 * KS * np.sum(h[:, 0:3] ** 2, axis=1)
    e_r = np.sum(h[:, 3:6] ** 2, axis=1) / (2.0 * KS * r_eff**2)
    return key, 0.5 * KN * delta**2, e_t, e_r


def run_energy(sim, steps):
    """Runs ``steps`` steps recording every step: rows of (kinetic, normal, tangential, rolling,
    released), 'released' being the tangential and rolling spring energy that contacts held in
    their last touching step and that the model drops where they end (the spring history is
    cleared on separation, and the Coulomb cap mu Fn goes to zero with Fn there). Returns (E0,
    rows, number of contacts formed)."""
    rows, state = [], {"key": np.zeros(0, np.int64), "held": np.zeros(0), "released": 0.0,
                       "formed": 0}

    def watch(s):
        key, e_n, e_t, e_r = contact_energies(s)
        ended = ~np.isin(state["key"], key)
        state["released"] += float(state["held"][ended].sum())
        state["formed"] += int((~np.isin(key, state["key"])).sum())
        state["key"], state["held"] = key, e_t + e_r
        rows.append((s.kinetic_energy(), e_n.sum(), e_t.sum(), e_r.sum(), state["released"]))
        return False

    e0 = sim.kinetic_energy()
    sim.record_every = 1
    sim.run(steps=steps, callback=watch)
    return e0, np.array(rows), state["formed"]


@pytest.mark.parametrize("mu", [0.0, 1e6])
def test_elastic_many_bodies_balance_kinetic_and_spring_energy(mu):
    """64 spheres, e = 1, no gravity; mu = mu_r = 0 (normal springs only) or 1e6 (no slip, no
    rolling cap: tangential and rolling springs loaded in every contact). Kinetic + normal +
    tangential + rolling spring energy + the spring energy released where contacts end stays
    at E0 over > 200 contacts: to 1e-4 without friction (measured 2.1e-5), to 1e-2 with the
    springs (measured 4.2e-3; first order in dt: 9.0e-3 / 4.2e-3 / 1.9e-3 at dt = 0.04 / 0.02 /
    0.01 sqrt(m/kn), the work of the last, partly separated step; the released energy is 45 %
    of E0, so a tangential force doing work the spring does not store would show at once)."""
    sim = cluster(1.0, mu, mu, side=4)
    e0, rows, formed = run_energy(sim, 8000)
    dev = np.abs(rows.sum(axis=1) - e0).max() / e0
    assert formed > 200, formed
    if mu == 0.0:
        assert rows[:, 2:].max() == 0.0
        assert dev < 1e-4, dev
    else:
        assert rows[:, 2].max() > 0.02 * e0 and rows[:, 3].max() > 0.02 * e0, rows.max(axis=0) / e0
        assert rows[-1, 4] > 0.2 * e0
        assert dev < 1e-2, f"max |E - E0| / E0 = {dev:.3g} over {formed} contacts"


def test_dissipative_laws_never_gain_energy():
    """Same cluster, e = 0.5, mu = 0.3, mu_r = 0.05 (dashpot, Coulomb slip, rolling cap): the
    energy (kinetic + springs) never increases from one step to the next beyond 1e-9 E0
    (measured: largest step-to-step rise 2.2e-16 E0, i.e. rounding) and ends well below E0
    (measured 0.073 E0 after 288 contacts)."""
    sim = cluster(0.5, 0.3, 0.05, side=4)
    e0, rows, formed = run_energy(sim, 8000)
    total = np.r_[e0, rows[:, :4].sum(axis=1)]
    assert formed > 100, formed
    rise = np.max(np.diff(total)) / e0
    assert rise < 1e-9, rise
    assert total[-1] < 0.8 * e0

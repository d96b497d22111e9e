"""The sleeping far field (dem.engine.sleep): who sleeps, what a sleeping particle keeps (its
friction springs, its push on the awake soil), who wakes, and bad input."""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from dem import geometry as geo
from dem.engine.kinematics import PrescribedMotion
from dem.engine.materials import ContactLaw, Material
from dem.engine.simulation import Simulation
from dem.engine.sleep import SleepPolicy
from dem.io.card import card_from_dict
from dem.trials.bed import build_bed_simulation, load_bed
from dem.trials.fill import run_fill
from test_bin_fill import _card, _spec

R, RHO, KN, G = 0.005, 2500.0, 2e4, 9.81
MASS = RHO * 4.0 / 3.0 * math.pi * R**3


def _box_sim():
    sim = Simulation((-0.05, -0.05, 0.0), (0.05, 0.05, 0.3), gravity=(0.0, 0.0, -G), threads=1)
    s = sim.add_material(Material("s", density=RHO))
    steel = sim.add_material(Material("steel", rigid=True))
    law = ContactLaw("linear", kn=KN, ks=KN, restitution=0.3, friction=0.5)
    sim.set_contact(s, s, law)
    sim.set_contact(s, steel, law)
    sim.walls.add(geo.PLANE, geo.plane_row((0, 0, 0), (0, 0, 1)), steel)
    for a in (0, 1):
        for sign in (-1, 1):
            n = [0.0, 0.0, 0.0]
            n[a] = -sign
            p = [0.0, 0.0, 0.0]
            p[a] = 0.03 * sign
            sim.walls.add(geo.PLANE, geo.plane_row(p, n), steel)
    return sim, s, steel


@pytest.fixture(scope="module")
def settled_pile(tmp_path_factory):
    """A 6 x 5 cm test bin with 260 grains from ``dem fill``, bonds strong enough to hold (1e-2 N)
    and rolling resistance, damped to rest for 3000 steps (a grain or two still roll)."""
    out = str(tmp_path_factory.mktemp("sleepbed") / "bed.npz")
    run_fill(out, card=_card(), spec=_spec(length_m=0.06, width_m=0.05,
                                           layers=[("coarse", 60), ("fine", 200)]),
             seed=1, threads=1, progress=False)
    d = copy.deepcopy(_card().data)
    d["contact"]["bond_tensile_N"] = d["contact"]["bond_shear_N"] = 0.01
    for section in ("contact", "wall"):
        d[section]["rolling_friction"] = 0.3
    sim, ids, bonds = build_bed_simulation(load_bed(out), card_from_dict(d), threads=1)
    assert bonds > 100
    sim.local_damping = 0.7
    sim.run(steps=3000)
    sim.local_damping = 0.0
    sim.tool_material = ids["tool"]
    return sim


def _keyed_hist(sim, pairs=None) -> dict:
    """Each pair's non-zero history (6 numbers, as seen from the lower id) keyed by the ids, of
    the live list or of ``pairs`` = (pair_i, pair_j, hist)."""
    pair_i, pair_j, hist = pairs if pairs is not None else (sim.pair_i, sim.pair_j, sim.pair_hist)
    out = {}
    for p in range(pair_i.size):
        i, j = int(pair_i[p]), int(pair_j[p])
        h = hist[p].copy()
        a, b = int(sim.ids[i]), int(sim.ids[j])
        if a > b:
            a, b, h = b, a, -h
        if np.any(h != 0):
            out[(a, b)] = h
    return out


def _copy(sim) -> Simulation:
    return Simulation.from_state({k: (v.copy() if isinstance(v, np.ndarray) else v)
                                  for k, v in sim.state().items()})


def test_grains_at_rest_sleep_keep_their_springs_and_bonds_and_wake_with_the_same_forces(settled_pile):
    """Without a tool every grain at rest sleeps; a contact between two sleeping grains leaves the
    list with its friction springs and bond and comes back unchanged when they wake, so the forces
    evaluated after waking are those of the bed before it slept."""
    sim = _copy(settled_pile)
    sim.vel[:] = 0.0
    sim.omg[:] = 0.0
    sim.invalidate_forces()
    ref = _copy(sim)
    ref._prime_forces(ref._step_params(), np.zeros(1, dtype=np.int64))
    springs = _keyed_hist(ref)  # as the evaluation at dt = 0 leaves them (Coulomb cap applied)
    bonds = sim.bonds_intact
    assert len(springs) > 300 and bonds > 100
    sim.enable_sleeping(SleepPolicy(margin_m=0.01, speed_m_s=1e-3, bonded_may_sleep=True))
    assert sim.asleep.mean() > 0.9 and sim.dormant[0].size > sim.pair_i.size
    assert sim.bonds_intact == bonds
    asleep = {**_keyed_hist(sim, sim.dormant[:3]), **_keyed_hist(sim)}
    assert asleep.keys() == springs.keys()
    assert all(np.array_equal(asleep[k], springs[k]) for k in springs)   # bit for bit
    sim.enable_sleeping(None)
    assert not sim.asleep.any() and sim.dormant is None
    woke = _keyed_hist(sim)
    assert woke.keys() == springs.keys()
    # waking evaluates the contacts at dt = 0 once more, which moves a rolling spring's last bits
    scale = max(np.abs(h).max() for h in springs.values())
    assert all(np.allclose(woke[k], springs[k], rtol=1e-12, atol=1e-12 * scale) for k in springs)
    assert sim.bonds_intact == bonds
    order, ref_order = np.argsort(sim.ids), np.argsort(ref.ids)
    weight = sim.mass[order, None] * G
    np.testing.assert_allclose(sim.force[order] / weight, ref.force[ref_order] / weight, rtol=0, atol=1e-9)


def test_sleeping_grains_do_not_move_and_their_contacts_stay_as_they_were(settled_pile):
    sim = _copy(settled_pile)
    sim.enable_sleeping(SleepPolicy(margin_m=0.01, speed_m_s=1e-3, every_steps=2000,
                                    bonded_may_sleep=True))
    before = _keyed_hist(sim, sim.dormant[:3])
    ids_asleep = set(sim.ids[sim.asleep].tolist())
    x0 = {int(k): sim.pos[n].copy() for n, k in enumerate(sim.ids) if k in ids_asleep}
    sim.run(steps=500)    # no decision in between: the same grains sleep throughout
    sim._rebuild()        # as when a grain has moved half the skin
    sim.run(steps=500)
    still = {int(k) for k in sim.ids[sim.asleep]}
    assert still == ids_asleep
    for n, k in enumerate(sim.ids):
        if int(k) in still:
            assert np.array_equal(sim.pos[n], x0[int(k)])
    assert sim.rebuilds >= settled_pile.rebuilds + 2   # carried through a list rebuild, too
    after = _keyed_hist(sim, sim.dormant[:3])
    assert after.keys() == before.keys() and len(before) > 200
    assert all(np.array_equal(after[key], before[key]) for key in before)


def test_sphere_rests_on_sleeping_soil(settled_pile):
    """A grain set down gently on the sleeping bed comes to rest on it: the sleeping grains push
    back with the contact law and carry its whole weight, and they do not move."""
    sim = _copy(settled_pile)
    sim.enable_sleeping(SleepPolicy(margin_m=0.0, speed_m_s=0.05, every_steps=500, bonded_may_sleep=True))
    top = int(np.argmax(np.where(sim.asleep, sim.pos[:, 2] + sim.rad, -np.inf)))
    top_id = int(sim.ids[top])
    x, r = sim.pos[top].copy(), float(sim.rad[top])
    new_id = int(sim.add_particles([[x[0], x[1], x[2] + r + 0.0025 + 1e-5]], [0.0025], 0)[0])
    sim.local_damping = 0.7
    sim.run(duration=0.02)
    new = int(np.flatnonzero(sim.ids == new_id)[0])
    below = int(np.flatnonzero(sim.ids == top_id)[0])
    assert sim.asleep[below] and np.array_equal(sim.pos[below], x)
    touching = np.linalg.norm(sim.pos - sim.pos[new], axis=1) < sim.rad + 0.0025
    touching[new] = False
    assert touching.any() and sim.asleep[touching].all()   # it rests on sleeping grains only
    weight = sim.mass[new] * G
    assert sim.pos[new, 2] > x[2] and np.linalg.norm(sim.vel[new]) < 1e-3
    sim.enable_sleeping(None)   # its forces from all its contacts (it may have fallen asleep)
    assert np.linalg.norm(sim.force[new]) < 0.05 * weight   # their contacts carry its weight


def test_a_falling_ball_wakes_the_grains_it_hits_and_a_tool_wakes_its_margin(settled_pile):
    sim = _copy(settled_pile)
    sim.enable_sleeping(SleepPolicy(margin_m=0.0, every_steps=20, bonded_may_sleep=True))
    sim.record_every = 20
    asleep = int(sim.asleep.sum())
    x = sim.pos[np.argmax(np.where(sim.asleep, sim.pos[:, 2], -np.inf))]
    sim.add_particles([[x[0], x[1], x[2] + 0.02]], [0.003], 0, velocities=[[0.0, 0.0, -0.5]])
    assert not sim.asleep[-1]
    sim.run(duration=0.03)
    fewest = sim.timeseries()["particles_asleep"].min()
    assert fewest < asleep - 2, "the impact woke no grain"
    # a tool: every particle within the margin of its box is awake after the next decision
    sim2 = _copy(settled_pile)
    steel = 1
    tip = float(sim2.pos[:, 2].max()) + 0.008     # a rod held just above the pile
    tool = sim2.add_tool("rod", PrescribedMotion([0.0, 1.0], [[0.0, 0.0, tip]] * 2))
    sim2.add_tool_primitive(tool, geo.CYLINDER, geo.cylinder_row((0, 0, 0), (0, 0, 1), 0.05, 0.003),
                            steel)
    sim2.enable_sleeping(SleepPolicy(margin_m=0.012, bonded_may_sleep=True))
    # distance (m) from each centre to the rod's box [-3, 3] mm x [-3, 3] mm x [tip, tip + 5 cm]
    d = np.column_stack([np.maximum(np.abs(sim2.pos[:, 0]) - 0.003, 0.0),
                         np.maximum(np.abs(sim2.pos[:, 1]) - 0.003, 0.0),
                         np.maximum(tip - sim2.pos[:, 2], 0.0)])
    near = np.linalg.norm(d, axis=1) <= 0.012 + sim2.rad
    assert 3 <= near.sum() < near.size - 20
    alone = _copy(settled_pile)       # the same bed without the rod: the same grains at rest
    alone.invalidate_forces()         # (forces evaluated afresh, as after adding the rod)
    alone.enable_sleeping(SleepPolicy(margin_m=0.012, bonded_may_sleep=True))
    at_rest = alone.asleep[np.argsort(alone.ids)][np.argsort(np.argsort(sim2.ids))]
    assert at_rest.mean() > 0.8
    assert np.array_equal(sim2.asleep, at_rest & ~near)


def test_a_bonded_grain_stays_awake_unless_allowed(settled_pile):
    """Bonds break under motions far below the speed threshold: by default no grain with an
    intact bond sleeps, so sleeping does not keep bonds the whole bed would lose."""
    sim = _copy(settled_pile)
    sim.enable_sleeping(SleepPolicy(margin_m=0.0))
    bonded = np.zeros(sim.n_particles, dtype=bool)
    intact = sim.bond_state == 1
    bonded[sim.pair_i[intact]] = bonded[sim.pair_j[intact]] = True
    assert bonded.mean() > 0.9 and not sim.asleep[bonded].any()   # (nearly all are bonded here)
    allowed = _copy(settled_pile)
    allowed.enable_sleeping(SleepPolicy(margin_m=0.0, bonded_may_sleep=True))
    assert allowed.asleep.mean() > 0.8


@pytest.mark.parametrize("kw, word", [(dict(margin_m=-0.01), "margin_m"),
                                      (dict(margin_m=0.01, speed_m_s=0.0), "speed_m_s"),
                                      (dict(margin_m=0.01, force_ratio=float("nan")), "force_ratio"),
                                      (dict(margin_m=0.01, every_steps=0), "every_steps"),
                                      (dict(margin_m=0.01, bonded_may_sleep=1), "bonded_may_sleep")])
def test_bad_policy_names_the_parameter(kw, word):
    with pytest.raises(ValueError, match=word):
        SleepPolicy(**kw).validate()

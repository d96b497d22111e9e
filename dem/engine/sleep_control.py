"""Putting particles of a :class:`~dem.engine.simulation.Simulation` to sleep and waking them
(the rules are in :mod:`dem.engine.sleep`)."""
from __future__ import annotations

import numpy as np

from dem.engine.sleep import bonded_particles, near_boxes, sleep_decision, tool_boxes


def enable_sleeping(sim, policy) -> None:
    """Let ``sim``'s particles at rest away from the tools sleep under ``policy``
    (:class:`dem.engine.sleep.SleepPolicy`; None: all awake from now on). Decisions are taken
    every ``policy.every_steps`` steps of ``sim.run`` (at the first record after that many
    steps), the first one now."""
    if policy is not None:
        policy.validate()
    if not sim._ready:
        sim.prepare()
    if not sim._forces_valid:
        _evaluate_forces(sim)
    sim.sleep_policy = policy
    if getattr(sim, "asleep", None) is None:
        sim.asleep = np.zeros(sim.n_particles, dtype=bool)
    if policy is None:
        wake_all(sim)
    elif update_sleep(sim) and getattr(sim, "dormant", None) is None:
        sim._rebuild()     # the sleepers' pairs leave the list now


def _evaluate_forces(sim) -> None:
    """Every particle's forces at the current state (dt = 0, ``sim._prime_forces``), counting
    the bonds the evaluation breaks."""
    counters = np.zeros(1, dtype=np.int64)
    sim._prime_forces(sim._step_params(), counters)
    sim.bonds_broken += int(counters[0])


def refresh_forces(sim, which: np.ndarray) -> None:
    """Evaluate the forces of the particles ``which`` (bool mask) afresh at the current state
    (dt = 0, as ``sim._prime_forces``); every other particle keeps the forces of the last step.
    Bonds broken by the evaluation are counted."""
    keep_f = sim.force.copy()
    keep_t = sim.torque.copy()
    _evaluate_forces(sim)
    sim.force[~which] = keep_f[~which]
    sim.torque[~which] = keep_t[~which]


def update_sleep(sim) -> int:
    """Take a sleep decision now (:func:`dem.engine.sleep.sleep_decision`) and apply it; returns
    how many particles changed state. A particle that wakes rebuilds the lists (its dormant
    pairs come back) and has its forces evaluated afresh; particles that only fall asleep stop
    at once, and their pairs become dormant at the next list rebuild (until then the pairs of
    two sleepers are still computed: no relative motion, the same forces)."""
    policy = sim.sleep_policy
    sim.sleep_next_step = sim.step + policy.every_steps
    boxes = tool_boxes(sim.walls.ptypes, sim.walls.world, sim.walls.owner, sim.walls.active)
    near = near_boxes(sim.pos, sim.rad, boxes, policy.margin_m)
    held = np.zeros(sim.n_particles, dtype=bool)
    if sim.has_bonds and not policy.bonded_may_sleep:
        held = bonded_particles(sim.n_particles, sim.pair_i, sim.pair_j, sim.bond_state)
    new = sleep_decision(sim.vel, sim.omg, sim.rad, sim.force, sim.mass,
                         float(np.linalg.norm(sim.gravity)), sim.fixed, sim.asleep, near, held,
                         policy.speed_m_s, policy.force_ratio, sim.pair_start, sim.pair_j,
                         sim.pair_active)
    return _apply(sim, new)


def wake_all(sim) -> int:
    """Wake every sleeping particle (forces evaluated afresh); returns how many woke."""
    return _apply(sim, np.zeros(sim.n_particles, dtype=bool))


def _apply(sim, new: np.ndarray) -> int:
    changed = new != sim.asleep
    count = int(changed.sum())
    if count == 0:
        return 0
    woke_ids = sim.ids[sim.asleep & ~new]
    sim.vel[new] = 0.0
    sim.omg[new] = 0.0
    sim.asleep = new
    if woke_ids.size == 0:
        sim.inv_mass[new] = 0.0
        sim.inv_inertia[new] = 0.0
        return count
    sim._rebuild()
    refresh_forces(sim, np.isin(sim.ids, woke_ids))
    return count

"""Putting particles of a :class:`~dem.engine.simulation.Simulation` to sleep and waking them
(the rules are in :mod:`dem.engine.sleep`)."""
from __future__ import annotations

import numpy as np

from dem.engine.sleep import bonded_particles, near_boxes, sleep_decision, tool_boxes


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
    sim.refresh_forces(np.isin(sim.ids, woke_ids))
    return count

"""Putting particles of a :class:`~dem.engine.simulation.Simulation` to sleep and waking them
(the rules are in :mod:`dem.engine.sleep`)."""
from __future__ import annotations

import numpy as np

from dem.engine.sleep import near_boxes, sleep_decision, tool_boxes


def update_sleep(sim) -> int:
    """Take a sleep decision now (:func:`dem.engine.sleep.sleep_decision`) and apply it; returns
    how many particles changed state. Any change rebuilds the lists (the dormant pairs are split
    off there) and evaluates the woken particles' forces afresh."""
    policy = sim.sleep_policy
    sim.sleep_next_step = sim.step + policy.every_steps
    boxes = tool_boxes(sim.walls.ptypes, sim.walls.world, sim.walls.owner, sim.walls.active)
    near = near_boxes(sim.pos, sim.rad, boxes, policy.margin_m)
    new = sleep_decision(sim.vel, sim.omg, sim.rad, sim.force, sim.mass,
                         float(np.linalg.norm(sim.gravity)), sim.fixed, sim.asleep, near,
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
    sim._rebuild()
    if woke_ids.size:
        sim.refresh_forces(np.isin(sim.ids, woke_ids))
    return count

"""A sleeping far field: particles at rest away from the tools stop being integrated (SI units).

In a tool run most of the bed never moves. With a :class:`SleepPolicy` the simulation puts such
particles to sleep at regular decision steps, and wakes them when a tool comes near or a moving
neighbour touches them:

* a sleeping particle does not move (zero inverse mass and inertia, zero velocity, like a fixed
  sphere): its contacts with awake particles are computed as usual, both sides, so the awake
  soil feels it with the same law, friction springs and bonds;
* the contact of two sleeping (or fixed) particles is not computed: with no relative motion its
  force would not change. The pair is kept aside with its friction springs and bond state
  ("dormant", :func:`split_dormant`) and goes back into the list, unchanged, when one of the two
  wakes;
* the boundary of the awake soil is therefore the bed itself, frozen where it is at rest, not a
  rigid wall at a fixed place: it follows the tool and the moving soil.

Decision (:func:`sleep_decision`, every ``every_steps`` steps): a particle sleeps when it is not
fixed, its centre lies farther than ``margin_m`` (plus its radius) from the bounding box of every
tool, and it is at rest: translational speed and spin speed (``|omega| r``) below ``speed_m_s``,
net force below ``force_ratio`` times its weight (so a grain in flight or one still settling
stays awake), no touching neighbour moves faster than ``speed_m_s``, and no intact bond (unless
``bonded_may_sleep``): a weak bond breaks under motions far below any speed threshold (the seed
card's bonds break all through a freshly bonded bed within 0.1 s, ``studies/anchor_bonds``), and
a sleeping grain would keep bonds that the whole bed loses, so the soil the tool reaches later
would be stronger. A sleeping particle wakes
when it comes within the margin of a tool or a touching neighbour moves faster than
``speed_m_s``. When a particle wakes its forces are evaluated afresh with all its contacts
(dt = 0) before the next step.

It is an approximation: the far field is rigid while it sleeps, so its elastic give and its slow
creep are missing. Whether a margin reproduces the whole bed's forces is a question for a study
(``studies/sleeping_far_field``), not an assumption.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from dem.engine.primitive_placement import primitive_aabb


@dataclass(frozen=True)
class SleepPolicy:
    """When particles sleep (see the module docstring). ``margin_m`` (m): particles whose centre
    is within this distance (plus their radius) of a tool's bounding box stay awake;
    ``speed_m_s`` (m/s): the speed below which a particle counts as at rest; ``force_ratio``: the
    largest net force, in weights, of a particle that may sleep; ``every_steps``: steps between
    two decisions; ``bonded_may_sleep``: let particles with an intact bond sleep."""

    margin_m: float
    speed_m_s: float = 1e-4
    force_ratio: float = 0.5
    every_steps: int = 200
    bonded_may_sleep: bool = False

    def validate(self) -> None:
        if not (math.isfinite(self.margin_m) and self.margin_m >= 0):
            raise ValueError(f"sleep margin_m must be a finite number >= 0 m, got {self.margin_m!r}")
        if not (math.isfinite(self.speed_m_s) and self.speed_m_s > 0):
            raise ValueError(f"sleep speed_m_s must be a finite number > 0 m/s, got {self.speed_m_s!r}")
        if not (math.isfinite(self.force_ratio) and self.force_ratio > 0):
            raise ValueError(f"sleep force_ratio must be a finite number > 0, got {self.force_ratio!r}")
        if not isinstance(self.bonded_may_sleep, bool):
            raise ValueError(f"sleep bonded_may_sleep must be true or false, got {self.bonded_may_sleep!r}")
        if int(self.every_steps) != self.every_steps or self.every_steps < 1:
            raise ValueError(f"sleep every_steps must be an integer >= 1, got {self.every_steps!r}")


def tool_boxes(ptypes, world, owner, active) -> np.ndarray:
    """(k, 6) world-frame bounding boxes (xmin, ymin, zmin, xmax, ymax, zmax; m) of the active
    primitives that belong to a tool (``owner >= 0``)."""
    rows = [primitive_aabb(int(ptypes[k]), world[k]) for k in range(len(ptypes))
            if owner[k] >= 0 and active[k]]
    return np.array(rows, dtype=np.float64).reshape(-1, 6)


@njit(cache=True, parallel=True)
def near_boxes(pos, rad, boxes, margin):
    """1 where a particle's centre lies within ``margin + rad`` (m) of one of ``boxes``."""
    n = pos.shape[0]
    near = np.zeros(n, dtype=np.bool_)
    for i in prange(n):
        for b in range(boxes.shape[0]):
            s = 0.0
            for a in range(3):
                d = max(boxes[b, a] - pos[i, a], 0.0, pos[i, a] - boxes[b, 3 + a])
                s += d * d
            reach = margin + rad[i]
            if s <= reach * reach:
                near[i] = True
    return near


@njit(cache=True)
def bonded_particles(n, pair_i, pair_j, bond_state):
    """1 for each of the n particles with an intact bond in the list (``bond_state == 1``)."""
    bonded = np.zeros(n, dtype=np.bool_)
    for p in range(bond_state.shape[0]):
        if bond_state[p] == 1:
            bonded[pair_i[p]] = True
            bonded[pair_j[p]] = True
    return bonded


@njit(cache=True)
def sleep_decision(vel, omg, rad, force, mass, gravity_norm, fixed, asleep, near, awake_held,
                   speed, force_ratio, pair_start, pair_j, active):
    """The new sleeping mask (bool per particle) from the rules of the module docstring.

    ``force`` is the net force of the last step (N; for an awake particle it holds every contact);
    ``awake_held``: awake particles that may not fall asleep (intact bonds);
    ``pair_start``/``pair_j``/``active`` are the live half list and its touching flags."""
    n = vel.shape[0]
    speed2 = speed * speed
    fast = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        if not asleep[i] and not fixed[i]:
            v2 = vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2
            w2 = (omg[i, 0] ** 2 + omg[i, 1] ** 2 + omg[i, 2] ** 2) * rad[i] * rad[i]
            fast[i] = v2 > speed2 or w2 > speed2
    new = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        if fixed[i] or near[i]:
            continue
        if asleep[i]:
            new[i] = True
            continue
        if awake_held[i]:
            continue
        f2 = force[i, 0] ** 2 + force[i, 1] ** 2 + force[i, 2] ** 2
        limit = force_ratio * mass[i] * gravity_norm
        new[i] = (not fast[i]) and f2 <= limit * limit
    for i in range(n):
        for p in range(pair_start[i], pair_start[i + 1]):
            if active[p]:
                j = pair_j[p]
                if fast[i]:
                    new[j] = False
                if fast[j]:
                    new[i] = False
    return new


def split_dormant(start, pair_i, pair_j, hist, state, ref, immobile):
    """Cut the half list (CSR ``start``, rows ``pair_i``, partners ``pair_j``, with histories,
    bond states and references; empty bond arrays when there are no bonds) into the live list,
    pairs with at least one mobile particle (rows kept sorted), and the dormant pairs, both of
    whose particles are ``immobile``. Returns ``(live, dormant)``: ``live`` = (start, pair_i,
    pair_j, hist, state, ref), ``dormant`` = (pair_i, pair_j, hist, state, ref) or None."""
    dormant = immobile[pair_i] & immobile[pair_j]
    if not dormant.any():
        return (start, pair_i, pair_j, hist, state, ref), None
    keep = ~dormant
    n = start.size - 1
    new_start = np.zeros(n + 1, dtype=start.dtype)
    np.cumsum(np.bincount(pair_i[keep], minlength=n), out=new_start[1:])
    has_bonds = state.size > 0

    def part(sel):
        return (pair_i[sel], pair_j[sel], hist[sel], state[sel] if has_bonds else state[:0],
                ref[sel] if has_bonds else ref[:0])

    return (new_start, *part(keep)), part(dormant)

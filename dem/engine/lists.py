"""The neighbour lists of a :class:`~dem.engine.simulation.Simulation`: the spatial sort, the
pair and wall-candidate lists with their carried histories, particle removal.

A mixin of the simulation class (it works on the simulation's own arrays); the searches
themselves are in :mod:`dem.engine.neighbors` and :mod:`dem.engine.walls`.
"""
from __future__ import annotations

import numpy as np

from dem.engine.contact import BOND_INTACT
from dem.engine.kernels import PAIR_OUT_COLS
from dem.engine.materials import law_classes
from dem.engine.neighbors import (PairSearch, bin_particles, carry_pair_state, carry_wall_state,
                                  cell_axes, cell_strides, drop_fixed_pairs, gather_blocks,
                                  outside_domain, pair_blocks, transpose_cross_pairs)
from dem.engine.recycle import Recycled, zero_rows
from dem.engine.sleep import split_dormant
from dem.engine.walls import wall_candidates
from dem.util.errors import SimulationError


def drop_spent_bonds(sim) -> None:
    """Once no bond is intact, forget the bond arrays (``has_bonds`` off): a broken bond acts as
    no bond in the contact law (:func:`dem.engine.contact.contact_law`), so the forces are the
    same bits, and the pair kernel no longer reads a bond state per listed pair. Counters
    (``bonds_broken``, ``bonds_lost_by_separation``) keep their values; ``install_bonds`` starts
    new arrays."""
    dormant = getattr(sim, "dormant", None)
    if not sim.has_bonds or np.any(sim.bond_state == BOND_INTACT) or (
            dormant is not None and np.any(dormant[3] == BOND_INTACT)):
        return
    sim.bond_state = np.zeros(0, dtype=np.int8)
    sim.bond_ref = np.zeros(0)
    sim.has_bonds = False
    if dormant is not None:
        sim.dormant = (*dormant[:3], np.zeros(0, dtype=np.int8), np.zeros(0))


class NeighbourLists:
    """Pair and wall lists: rebuilt when a particle has moved half the skin, or on removal."""

    def _empty_lists(self) -> None:
        self.pair_i = np.zeros(0, dtype=np.int32)
        self.pair_j = np.zeros(0, dtype=np.int32)
        self.pair_hist = np.zeros((0, 6))
        self.bond_state = np.zeros(0, dtype=np.int8)
        self.bond_ref = np.zeros(0)
        self.cand_p = np.zeros(0, dtype=np.int64)
        self.cand_k = np.zeros(0, dtype=np.int64)
        self.cand_hist = np.zeros((0, 6))
        self.has_bonds = False

    def remove_particles(self, indices) -> None:
        """Delete the given particles now (counted in ``removed`` / ``removed_mass``)."""
        idx = np.unique(np.asarray(indices, dtype=np.int64))
        if idx.size == 0:
            return
        if idx[0] < 0 or idx[-1] >= self.n_particles:
            raise ValueError(f"indices must be in [0, {self.n_particles - 1}]")
        doomed = np.zeros(self.n_particles, dtype=bool)
        doomed[idx] = True
        if not self._ready:
            self.removed += int(idx.size)
            self.removed_mass += float(self.mass[doomed].sum())
            self._permute_particles(np.flatnonzero(~doomed))
            return
        self._rebuild(doomed)
        self._forces_valid = False

    def _kept_particles(self, doomed=None):
        """Indices of the particles still inside the domain and not ``doomed`` (None when all
        are kept); the others are counted as removed. A non-finite position stops the run."""
        first_bad, out = outside_domain(self.pos, self.domain_lo, self.domain_hi)
        if first_bad >= 0:
            raise SimulationError(self._nonfinite_message(int(first_bad)))
        out = out.view(np.bool_)
        if doomed is not None:
            out |= doomed
        if not np.any(out):
            return None
        self.removed += int(out.sum())
        self.removed_mass += float(self.mass[out].sum())
        return np.flatnonzero(~out)

    def _permute_particles(self, new_to_old: np.ndarray) -> None:
        """Reorder/drop the per-particle arrays (new index -> old index)."""
        names = ("pos", "vel", "omg", "force", "torque", "rad", "mass", "mat", "ids", "fixed")
        if getattr(self, "asleep", None) is not None:
            names += ("asleep",)
        for name in names:
            setattr(self, name, np.take(getattr(self, name), new_to_old, axis=0))
        self.inv_mass = 1.0 / self.mass
        self.inv_inertia = 1.0 / (0.4 * self.mass * self.rad**2)
        immobile = self.immobile()
        if immobile.any():
            self.inv_mass[immobile] = 0.0
            self.inv_inertia[immobile] = 0.0

    def immobile(self) -> np.ndarray:
        """Particles that do not move: fixed ones and, with a sleep policy, sleeping ones."""
        asleep = getattr(self, "asleep", None)
        return self.fixed if asleep is None else self.fixed | asleep

    def _old_pairs(self):
        """The pairs of the list being replaced with their state (history, bond state, bond
        reference): the live ones, then the dormant ones (:mod:`dem.engine.sleep`)."""
        live = (self.pair_i, self.pair_j, self.pair_hist, self.bond_state, self.bond_ref)
        dormant = getattr(self, "dormant", None)
        if dormant is None:
            return live
        return tuple(np.concatenate([a, b]) for a, b in zip(live, dormant))

    def _rebuild(self, doomed=None) -> None:
        """Remove escaped (and ``doomed``) particles, sort spatially, rebuild pair and wall lists
        with their histories.

        Called at a moment when the walls' world positions are those of ``self.time``."""
        kept = self._kept_particles(doomed)
        g = self.grid
        pos = self.pos if kept is None else self.pos[kept]
        # cells numbered along the particles' shortest extent first (neighbors.cell_axes): the
        # pair search sees the coordinates in that axis order
        axes = cell_axes(pos)
        dims = g.dims[axes]
        pos_axes = np.ascontiguousarray(pos[:, axes])
        cell_of, cell_start, order = bin_particles(pos_axes, self.domain_lo[axes],
                                                   g.cell_size[axes], dims)
        new_to_old = order if kept is None else kept[order]
        old_to_new = np.full(self.n_particles, -1, dtype=np.int64)
        old_to_new[new_to_old] = np.arange(new_to_old.size)
        self._permute_particles(new_to_old)
        n = self.n_particles
        cell_of = cell_of[order]
        start, pi, pj = self._pair_search()(pos_axes[order], self.rad, self.skin, cell_of,
                                            cell_start, dims, replaced=(self.pair_i, self.pair_j))
        if self.fixed.any():
            start, pi, pj = drop_fixed_pairs(start, pi, pj, self.fixed)
        hist = self._hist_buffers().take(pj.size, keep=self.pair_hist)
        zero_rows(hist)
        state = np.zeros(pj.size if self.has_bonds else 0, dtype=np.int8)
        ref = np.zeros(pj.size if self.has_bonds else 0)
        lost = carry_pair_state(old_to_new, *self._old_pairs(), start, pj, hist, state, ref)
        if getattr(self, "asleep", None) is not None:
            (start, pi, pj, hist, state, ref), self.dormant = split_dormant(
                start, pi, pj, hist, state, ref, self.immobile())
        if self.has_bonds:
            self.bonds_lost_by_separation += int(lost.sum())
            self.bond_state, self.bond_ref = state, ref
            drop_spent_bonds(self)
        self.pair_start, self.pair_i, self.pair_j, self.pair_hist = start, pi, pj, hist
        # wall candidates, sorted by particle then primitive
        self._update_tool_world(self.time)
        # the same cells (after the sort, cell c holds slots cell_start[c]...)
        slots = np.arange(n, dtype=np.int64)
        cp, ck = wall_candidates(self.pos, self.rad, self.skin, self.walls.ptypes, self.walls.world,
                                 self.walls.active, self.domain_lo, g.cell_size, g.dims,
                                 cell_strides(g.dims, axes), cell_start, slots)
        srt = np.argsort(cp * max(len(self.walls), 1) + ck, kind="stable")
        cp, ck = cp[srt], ck[srt]
        cand_start = np.searchsorted(cp, np.arange(n + 1)).astype(np.int64)
        chist = np.zeros((cp.size, 6))
        carry_wall_state(old_to_new, self.cand_p, self.cand_k, self.cand_hist, cand_start, ck, chist)
        self.cand_p, self.cand_k, self.cand_hist, self.cand_start = cp, ck, chist, cand_start
        self.tool_cands = np.flatnonzero(self.walls.owner[ck] >= 0).astype(np.int64)
        self.pos_ref = self.pos.copy()
        self.derive_list_arrays()
        self._tool_ref = [t.motion.pose(self.time) for t in self.tools]
        self.rebuilds += 1

    def _reused(self, attr: str, make):
        """The rebuild's reused buffers held in ``attr`` (:mod:`dem.engine.recycle`; made by ``make()``
        on first use, also after a checkpoint load: they are not saved)."""
        if getattr(self, attr, None) is None:
            setattr(self, attr, make())
        return getattr(self, attr)

    def _pair_search(self) -> PairSearch:
        """The pair search with its reused buffers."""
        return self._reused("_pair_search_buffers", PairSearch)

    def _hist_buffers(self) -> Recycled:
        """The two buffers of the pair histories: ``pair_hist`` is a view of one of them, valid
        until the next rebuild."""
        return self._reused("_pair_hist_buffers", lambda: Recycled((6,)))

    def derive_list_arrays(self) -> None:
        """The arrays that follow from the pair and wall lists (not saved in checkpoints): the
        pair blocks (from the positions of the last rebuild, ``pos_ref``, so a reloaded run
        gets the same blocks and the same sums), the cross-block reaction slots by j, the
        kernels' output rows, the pair activity flags (all on: the next force evaluation visits
        every pair), the gather's work blocks and the particles' law classes (``law_mat``,
        :func:`dem.engine.materials.law_classes`: what the kernels get as material ids)."""
        n = self.n_particles
        table = getattr(self, "_table", None)
        self.law_mat = self.mat if table is None else law_classes(table)[self.mat]
        self.pair_blocks = pair_blocks(self.pos_ref, self.rad, self.pair_start, self.pair_j)
        self.jstart, self.jslot = transpose_cross_pairs(n, self.pair_start, self.pair_j,
                                                        self.pair_blocks)
        self.pair_out = np.zeros((int(self.jstart[-1]), PAIR_OUT_COLS))
        self.pair_active = np.ones(self.pair_j.size, dtype=np.int8)
        self.cand_out = np.zeros((self.cand_k.size, 6))
        self.disp2 = np.zeros(n)
        self.gather_blocks = gather_blocks(self.jstart, self.cand_start)

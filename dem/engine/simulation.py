"""The solver facade: particles, materials, walls, tools, bonds, time stepping and records.

Typical use (SI units throughout)::

    sim = Simulation(domain_lo=(-0.1, -0.1, 0.0), domain_hi=(0.1, 0.1, 0.3))
    glass = sim.add_material(Material("glass", density=2500, youngs=5e6, poisson=0.3))
    steel = sim.add_material(Material("steel", rigid=True, youngs=2e11, poisson=0.3))
    sim.set_contact(glass, glass, ContactLaw("hertz", restitution=0.3, friction=0.5))
    sim.set_contact(glass, steel, ContactLaw("hertz", restitution=0.3, friction=0.5))
    sim.walls.add(geometry.PLANE, geometry.plane_row((0, 0, 0), (0, 0, 1)), steel)
    sim.add_particles(positions, radii, glass)
    sim.run(0.5)

The time step is derived from the stiffest contact and the smallest particle (see
:meth:`Simulation.stable_time_step`) unless given; a step above the stability limit is refused.
"""
from __future__ import annotations

import math

import numba
import numpy as np
import pandas as pd

from dem.engine.primitive_placement import primitive_aabb, transform_primitive
from dem.engine.checkpoint import read_checkpoint, write_checkpoint
from dem.engine.contact import BOND_INTACT
from dem.engine.kernels import STATUS_NONFINITE, STATUS_REBUILD, advance, prime_forces
from dem.engine.kinematics import PrescribedMotion
from dem.engine.lists import NeighbourLists
from dem.engine.materials import COL_DEFINED, COL_MODEL, MODEL_LINEAR, ContactLaw, Material, pair_table
from dem.engine.neighbors import CellGrid, PairSearch, bin_particles
from dem.engine.tools import Tool, tool_arrays, tool_displacements, tool_record
from dem.engine.sleep import SleepPolicy
from dem.engine.sleep_control import enable_sleeping, update_sleep
from dem.engine.time_step import DEFAULT_SAFETY, stable_time_step
from dem.engine.walls import PrimitiveTable
from dem.util.errors import SimulationError, require_finite_array, require_nonnegative, require_positive

#: initial overlaps above this fraction of the smaller radius are refused
INITIAL_OVERLAP_TOLERANCE = 0.05
#: below this many particles the kernels run on one thread (with the OpenMP layer, 2 threads
#: already ran a 385-particle hopper trial 1.28x faster than 1; measured 2026-12-12, 2 cores)
SMALL_SYSTEM = 256


class Simulation(NeighbourLists):
    """A DEM simulation of spheres. See the module docstring."""

    def __init__(self, domain_lo, domain_hi, gravity=(0.0, 0.0, -9.81), skin: float | None = None,
                 dt: float | None = None, local_damping: float = 0.0, record_every: int = 100,
                 seed: int = 0, threads: int | None = None):
        self.domain_lo = require_finite_array("domain_lo", domain_lo)
        self.domain_hi = require_finite_array("domain_hi", domain_hi)
        if self.domain_lo.shape != (3,) or self.domain_hi.shape != (3,) or np.any(
                self.domain_hi <= self.domain_lo):
            raise ValueError("domain_hi must exceed domain_lo on every axis (m)")
        self.gravity = require_finite_array("gravity", gravity)
        self.local_damping = float(local_damping)
        if not 0.0 <= self.local_damping < 1.0:
            raise ValueError(f"local_damping must be in [0, 1), got {local_damping}")
        self._skin_request = None if skin is None else require_positive("skin", skin, "m")
        self._dt_request = None if dt is None else require_positive("dt", dt, "s")
        self.record_every = int(record_every)
        if self.record_every < 1:
            raise ValueError(f"record_every must be an integer >= 1, got {record_every}")
        self.rng = np.random.default_rng(seed)
        self.threads = threads
        self.materials: list[Material] = []
        self.laws: dict[tuple[int, int], ContactLaw] = {}
        self.walls = PrimitiveTable()
        self.tools: list[Tool] = []
        n = 0
        self.pos = np.zeros((n, 3))
        self.vel = np.zeros((n, 3))
        self.omg = np.zeros((n, 3))
        self.force = np.zeros((n, 3))
        self.torque = np.zeros((n, 3))
        self.rad = np.zeros(n)
        self.mass = np.zeros(n)
        self.mat = np.zeros(n, dtype=np.int64)
        self.ids = np.zeros(n, dtype=np.int64)
        self.fixed = np.zeros(n, dtype=bool)
        self.next_id = 0
        self.time = 0.0
        self.step = 0
        self.removed = 0
        self.removed_mass = 0.0
        self.bonds_broken = 0
        self.bonds_lost_by_separation = 0
        self.rebuilds = 0
        self.records: list[dict] = []
        self.sleep_policy = None
        self._empty_lists()
        self._ready = False
        self._forces_valid = False

    # ------------------------------------------------------------------ set-up
    def add_material(self, material: Material) -> int:
        self.materials.append(material)
        self._ready = False
        return len(self.materials) - 1

    def set_contact(self, a: int, b: int, law: ContactLaw) -> None:
        for name, m in (("a", a), ("b", b)):
            if not 0 <= m < len(self.materials):
                raise ValueError(f"material id {name} must be in [0, {len(self.materials) - 1}], got {m}")
        self.laws[(a, b)] = law
        self._ready = False

    def add_particles(self, positions, radii, material: int, velocities=None, omegas=None,
                      check_overlap: bool = True, fixed=False) -> np.ndarray:
        """Add spheres (positions (n,3) m, radii (n,) m). Returns their ids.

        ``fixed`` (bool, or one per particle): fixed spheres never move (zero inverse mass and
        inertia, zero velocity); they touch the others with the particle-particle law of their
        material (bonds included), and no contact is computed between two fixed spheres."""
        x = require_finite_array("positions", positions, (3,))
        r = np.broadcast_to(require_finite_array("radii", radii), (x.shape[0],)).astype(np.float64)
        if np.any(r <= 0):
            raise ValueError("radii must be > 0 m")
        if not 0 <= material < len(self.materials) or self.materials[material].rigid:
            raise ValueError(f"material must be the id of a non-rigid material, got {material}")
        m = self.materials[material]
        v = np.zeros_like(x) if velocities is None else require_finite_array("velocities", velocities, (3,))
        w = np.zeros_like(x) if omegas is None else require_finite_array("omegas", omegas, (3,))
        if v.shape != x.shape or w.shape != x.shape:
            raise ValueError("velocities and omegas must match positions in shape")
        fx = np.broadcast_to(np.asarray(fixed, dtype=bool), (x.shape[0],)).copy()
        v = np.where(fx[:, None], 0.0, v)
        w = np.where(fx[:, None], 0.0, w)
        if np.any(x < self.domain_lo) or np.any(x > self.domain_hi):
            raise ValueError("positions must lie inside the domain box [domain_lo, domain_hi]")
        k = x.shape[0]
        ids = np.arange(self.next_id, self.next_id + k)
        self.next_id += k
        self.pos = np.concatenate([self.pos, x])
        self.vel = np.concatenate([self.vel, v])
        self.omg = np.concatenate([self.omg, w])
        self.force = np.concatenate([self.force, np.zeros((k, 3))])
        self.torque = np.concatenate([self.torque, np.zeros((k, 3))])
        self.rad = np.concatenate([self.rad, r])
        self.mass = np.concatenate([self.mass, m.density * 4.0 / 3.0 * math.pi * r**3])
        self.mat = np.concatenate([self.mat, np.full(k, material, dtype=np.int64)])
        self.ids = np.concatenate([self.ids, ids])
        self.fixed = np.concatenate([self.fixed, fx])
        if getattr(self, "asleep", None) is not None:
            self.asleep = np.concatenate([self.asleep, np.zeros(k, dtype=bool)])
        self._ready = False
        self._forces_valid = False
        if check_overlap and self.n_particles > 1:
            self._check_initial_overlaps()
        return ids

    def add_tool(self, name: str, motion: PrescribedMotion) -> Tool:
        tool = Tool(name, motion, len(self.tools))
        self.tools.append(tool)
        self._ready = False
        return tool

    def add_tool_primitive(self, tool: Tool, ptype: int, rows, material: int,
                           mesh: bool = False) -> np.ndarray:
        """Primitives in the tool's body frame (origin = reference point)."""
        if mesh:
            idx = self.walls.add(ptype, rows, material, tool.index, self.walls.new_group())
        else:
            idx = self.walls.add(ptype, rows, material, tool.index)
        tool.primitives.extend(idx.tolist())
        for k in idx:
            lo = np.array(primitive_aabb(int(self.walls.ptypes[k]), self.walls.body[k]))
            tool.bound_radius = max(tool.bound_radius, float(np.max(np.abs(lo))) * math.sqrt(3))
        self._ready = False
        return idx

    def set_walls_active(self, indices, active: bool) -> None:
        """Switch primitives on or off (e.g. remove a hopper's bottom plate at t = 0)."""
        self.walls.active[np.asarray(indices, dtype=np.int64)] = 1 if active else 0
        if self._ready:
            self._rebuild()

    @property
    def n_particles(self) -> int:
        return int(self.pos.shape[0])

    # ------------------------------------------------------------------ time step
    def stable_time_step(self) -> float:
        """Stability limit (s) of the explicit integration for the current particles and laws
        (:func:`dem.engine.time_step.stable_time_step`)."""
        if self.n_particles == 0:
            raise ValueError("add particles before asking for the time step")
        return stable_time_step(self.materials, self.table, self.mat, self.mass, self.rad)

    def set_time_step(self, dt: float | None = None, fraction: float | None = None) -> None:
        """Ask for a time step: ``dt`` in s, or ``fraction`` of the stability limit, or neither
        (the default, 0.5 x the limit). Checked against the limit when the run (re)starts."""
        if dt is not None and fraction is not None:
            raise ValueError("give dt (s) or fraction (of the stability limit), not both")
        if fraction is not None:
            fraction = require_positive("fraction", fraction)
            if fraction > 1.0:
                raise ValueError(f"fraction must be in (0, 1] of the stability limit, got {fraction}")
            self._dt_request = fraction * self.stable_time_step()
        else:
            self._dt_request = None if dt is None else require_positive("dt", dt, "s")
        self._ready = False

    def set_skin(self, skin: float | None = None) -> None:
        """Ask for a Verlet skin (m; None: the default 0.4 x the largest radius). Used when the
        run (re)starts."""
        self._skin_request = None if skin is None else require_positive("skin", skin, "m")
        self._ready = False

    def invalidate_forces(self) -> None:
        """Forget the forces of the current state (after velocities, spins or contact histories
        were changed from outside): the next run evaluates them afresh before its first step."""
        self._forces_valid = False

    def reset_clock(self) -> None:
        """Start a new trial from the current state: time, step, records and the removal and
        bond-breakage counters go back to zero (particles, histories and bonds are kept)."""
        self.time = 0.0
        self.step = 0
        self.records = []
        self.removed = 0
        self.removed_mass = 0.0
        self.bonds_broken = 0
        self.bonds_lost_by_separation = 0

    @property
    def table(self) -> np.ndarray:
        return pair_table(self.materials, self.laws)

    # ------------------------------------------------------------------ preparation
    def _check_initial_overlaps(self) -> None:
        grid = CellGrid(self.domain_lo, self.domain_hi, 2.0 * self.rad.max())
        cell_of, cell_start, order = bin_particles(self.pos, self.domain_lo, grid.cell_size, grid.dims)
        _, pi, pj = PairSearch()(self.pos[order], self.rad[order], 0.0, cell_of[order],
                                 cell_start, grid.dims)
        if pj.size == 0:
            return
        pi = order[pi]
        pj = order[pj]
        d = np.linalg.norm(self.pos[pi] - self.pos[pj], axis=1)
        rel = (self.rad[pi] + self.rad[pj] - d) / np.minimum(self.rad[pi], self.rad[pj])
        worst = int(np.argmax(rel))
        if rel[worst] > INITIAL_OVERLAP_TOLERANCE:
            raise ValueError(
                f"initial overlap between particles {self.ids[pi[worst]]} and {self.ids[pj[worst]]} "
                f"is {rel[worst]:.3g} of the smaller radius; allowed range [0, {INITIAL_OVERLAP_TOLERANCE}]")

    def _check_laws(self, table: np.ndarray) -> None:
        used = set(np.unique(self.mat).tolist())
        wall_mats = set(np.unique(self.walls.material).tolist())
        for a in used:
            for b in used | wall_mats:
                if table[a, b, COL_DEFINED] == 0:
                    raise ValueError(f"no contact law set for materials {self.materials[a].name!r} "
                                     f"and {self.materials[b].name!r} (use set_contact)")

    def prepare(self) -> None:
        """Freeze the set-up: tables, time step, skin, neighbour lists. Called by :meth:`run`."""
        if self.n_particles == 0:
            raise ValueError("the simulation has no particles")
        self._table = self.table
        self._check_laws(self._table)
        limit = self.stable_time_step()
        if self._dt_request is not None:
            if self._dt_request > limit:
                raise ValueError(f"dt must be <= the stability limit {limit:.4g} s, got {self._dt_request:.4g} s")
            self.dt = self._dt_request
        else:
            self.dt = DEFAULT_SAFETY * limit
        self.dt_limit = limit
        r_max = float(self.rad.max())
        self.skin = self._skin_request if self._skin_request is not None else 0.4 * r_max
        self.grid = CellGrid(self.domain_lo, self.domain_hi, 2.0 * r_max + self.skin)
        self._rebuild()
        self._forces_valid = False
        self._ready = True

    def _update_tool_world(self, t: float) -> None:
        for tool in self.tools:
            R, x = tool.motion.pose(t)
            for k in tool.primitives:
                transform_primitive(int(self.walls.ptypes[k]), self.walls.body[k], R, x,
                                    self.walls.world[k])

    # ------------------------------------------------------------------ bonds
    def install_bonds(self, gap_tolerance: float = 0.0, materials=None) -> int:
        """Bond every particle pair closer than ``gap_tolerance`` (m, surface gap; touching pairs
        always qualify). Strengths come from the pair's contact law (linear model only).
        Returns the number of bonds installed. Existing bonds are kept."""
        gap_tolerance = require_nonnegative("gap_tolerance", gap_tolerance, "m")
        if not self._ready:
            self.prepare()
        if getattr(self, "dormant", None) is not None:
            raise ValueError("install bonds before particles sleep (enable_sleeping)")
        if gap_tolerance > self.skin:
            raise ValueError(f"gap_tolerance must be in [0, skin = {self.skin:.3g}] m, got {gap_tolerance}")
        if not self.has_bonds:
            self.bond_state = np.zeros(self.pair_i.size, dtype=np.int8)
            self.bond_ref = np.zeros(self.pair_i.size)
            self.has_bonds = True
        pi, pj = self.pair_i, self.pair_j
        gap = np.linalg.norm(self.pos[pi] - self.pos[pj], axis=1) - self.rad[pi] - self.rad[pj]
        sel = (gap <= gap_tolerance) & (self.bond_state == 0)
        if materials is not None:
            allowed = np.isin(self.mat[pi], materials) & np.isin(self.mat[pj], materials)
            sel &= allowed
        models = self._table[self.mat[pi[sel]], self.mat[pj[sel]], COL_MODEL]
        if np.any(models != MODEL_LINEAR):
            raise ValueError("contact bonds need the linear contact model for the bonded materials")
        self.bond_state[sel] = BOND_INTACT
        self.bond_ref[sel] = np.minimum(-gap[sel], 0.0)
        return int(sel.sum())

    @property
    def bonds_intact(self) -> int:
        if not self.has_bonds:
            return 0
        dormant = getattr(self, "dormant", None)
        asleep = 0 if dormant is None else int(np.sum(dormant[3] == BOND_INTACT))
        return int(np.sum(self.bond_state == BOND_INTACT)) + asleep

    # ------------------------------------------------------------------ running
    def run(self, duration: float | None = None, steps: int | None = None, progress: bool = False,
            callback=None) -> None:
        """Advance by ``duration`` seconds or ``steps`` steps, recording every ``record_every`` steps.

        ``callback(sim)`` is called after each record; return True from it to stop early.
        """
        if not self._ready:
            self.prepare()
        numba.set_num_threads(self._thread_count())
        if (duration is None) == (steps is None):
            raise ValueError("give exactly one of duration (s) or steps")
        if steps is None:
            steps = int(round(require_nonnegative("duration", duration, "s") / self.dt))
        steps = int(steps)
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=steps, unit="step", desc="dem", mininterval=1.0)
        done = 0
        try:
            while done < steps:
                chunk = min(self.record_every - (self.step % self.record_every), steps - done)
                self._advance_chunk(chunk)
                done += chunk
                if getattr(self, "sleep_policy", None) is not None and \
                        self.step >= self.sleep_next_step:
                    update_sleep(self)
                if bar is not None:
                    bar.update(chunk)
                if self.step % self.record_every == 0:
                    self._record(chunk)
                    if callback is not None and callback(self):
                        break
        finally:
            if bar is not None:
                bar.close()

    def _kernel_args(self):
        # the kernels look laws up by law class (equal table rows: the same bits, one law row per
        # block for the seed's fine and coarse grains)
        state = (self.pos, self.vel, self.omg, self.force, self.torque, self.rad, self.mass,
                 self.inv_mass, self.inv_inertia, self.law_mat, self.pos_ref, self.disp2)
        pairs = (self.pair_start, self.pair_i, self.pair_j, self.jstart, self.jslot, self.pair_hist,
                 self.bond_state, self.bond_ref, self.pair_out, self.pair_active, self.pair_blocks)
        cands = (self.cand_start, self.cand_k, self.cand_hist, self.cand_out, self.tool_cands,
                 self.gather_blocks)
        prims = (self.walls.ptypes, self.walls.body, self.walls.world, self.walls.material,
                 self.walls.owner, self.walls.group, self.walls.active)
        return state, pairs, cands, prims

    def _thread_count(self) -> int:
        """Threads for the kernels: all of them, except for small systems where the cost of
        waking threads exceeds the work (results are identical for any count)."""
        if self.threads is not None:
            return max(1, min(int(self.threads), numba.config.NUMBA_NUM_THREADS))
        return 1 if self.n_particles < SMALL_SYSTEM else numba.config.NUMBA_NUM_THREADS

    def _advance_chunk(self, nsteps: int) -> None:
        R, x, v, w, disp = tool_arrays(self.tools, self._tool_ref, self.dt, self.time, nsteps)
        nt = len(self.tools)
        if not hasattr(self, "_tool_total") or self._tool_total.shape[0] != nt:
            self._tool_total = np.zeros((nt, 6))
            self._tool_last = np.zeros((nt, 6))
            self._tool_steps = 0
        counters = np.zeros(1, dtype=np.int64)
        params = self._step_params()
        if not self._forces_valid:
            self._prime_forces(params, counters)
        s = 0
        resume = False
        while s < nsteps:
            tools = (R[s:], x[s:], v[s:], w[s:], disp[s:], self._tool_last, self._tool_total)
            done, status, who = advance(nsteps - s, resume, self.dt, *self._kernel_args(), tools,
                                        self._table, params, counters)
            s += done
            self.step += done
            self.time += done * self.dt
            if status == STATUS_NONFINITE:
                raise SimulationError(self._nonfinite_message(who))
            if status == STATUS_REBUILD:
                # the step in progress has drifted: rebuild at the pose of that step's end
                self.time += self.dt
                self._rebuild()
                self.time -= self.dt
                disp = tool_displacements(self.tools, self._tool_ref, R, x)
                resume = True
        self._forces_valid = True
        self._tool_steps += nsteps
        self.bonds_broken += int(counters[0])

    def enable_sleeping(self, policy: SleepPolicy | None) -> None:
        """Let particles at rest away from the tools sleep (None: all awake from now on);
        :func:`dem.engine.sleep_control.enable_sleeping`."""
        enable_sleeping(self, policy)

    def _step_params(self) -> np.ndarray:
        """The kernels' scalar parameters: gravity (m/s2), local damping, (half skin)^2 (m2)."""
        return np.array([*self.gravity, self.local_damping, (0.5 * self.skin) ** 2])

    def _prime_forces(self, params, counters) -> None:
        """Forces at the current state without moving (histories not advanced: dt = 0)."""
        nt = len(self.tools)
        R = np.zeros((1, nt, 3, 3))
        x = np.zeros((1, nt, 3))
        for tool in self.tools:
            R[0, tool.index], x[0, tool.index] = tool.motion.pose(self.time)
        zeros = np.zeros((1, nt, 3))
        tools = (R, x, zeros, zeros, np.zeros(1), np.zeros((nt, 6)), np.zeros((nt, 6)))
        prime_forces(*self._kernel_args(), tools, self._table, params, counters)
        self._forces_valid = True

    def _nonfinite_message(self, i: int) -> str:
        parts = []
        for name in ("pos", "vel", "force", "omg", "torque"):
            if not np.all(np.isfinite(getattr(self, name)[i])):
                parts.append(name)
        return (f"non-finite state at step {self.step} (t = {self.time:.6g} s), particle id "
                f"{int(self.ids[i])} (index {i}): non-finite {', '.join(parts) or 'displacement'}; "
                f"likely cause: time step {self.dt:.3g} s too large for the contact stiffness or an "
                f"extreme overlap")

    # ------------------------------------------------------------------ records
    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy (J)."""
        trans = 0.5 * float(np.sum(self.mass * np.sum(self.vel**2, axis=1)))
        rot = 0.5 * float(np.sum(0.4 * self.mass * self.rad**2 * np.sum(self.omg**2, axis=1)))
        return trans + rot

    def potential_energy(self) -> float:
        """Gravitational potential energy (J) relative to the origin: -sum m g.x."""
        return -float(np.sum(self.mass * (self.pos @ self.gravity)))

    def _record(self, chunk: int) -> None:
        row = {"t_s": self.time, "step": self.step, "particles": self.n_particles,
               "removed": self.removed, "kinetic_J": self.kinetic_energy(),
               "potential_J": self.potential_energy(), "bonds_intact": self.bonds_intact,
               "bonds_broken": self.bonds_broken + self.bonds_lost_by_separation}
        if getattr(self, "sleep_policy", None) is not None:
            row["particles_asleep"] = int(self.asleep.sum())
        row.update(tool_record(self.tools, self.time, self._tool_last, self._tool_total, self._tool_steps))
        self._tool_total[:] = 0.0
        self._tool_steps = 0
        self.records.append(row)

    #: work arrays rebuilt from the state on load, not stored in a checkpoint
    _TRANSIENT = ("pair_out", "pair_active", "cand_out", "disp2", "jstart", "jslot", "jlist", "law_mat",
                  "pair_blocks", "gather_blocks", "_pair_hist_buffers", "_pair_search_buffers")

    def state(self) -> dict:
        """Everything needed to continue this run bitwise (a dict of fields; arrays not copied)."""
        return {k: v for k, v in self.__dict__.items() if k not in self._TRANSIENT}

    @classmethod
    def from_state(cls, state: dict) -> "Simulation":
        """The simulation whose :meth:`state` was ``state``, its work arrays rebuilt."""
        sim = cls.__new__(cls)
        sim.__dict__.update(state)
        if hasattr(sim, "pair_i"):
            sim.derive_list_arrays()
        return sim

    def save_checkpoint(self, path: str) -> None:
        """Write a checkpoint (atomic) from which :meth:`load_checkpoint` continues bitwise."""
        write_checkpoint(path, self.state())

    @classmethod
    def load_checkpoint(cls, path: str) -> "Simulation":
        """The simulation stored by :meth:`save_checkpoint` (ValueError naming a bad file)."""
        return cls.from_state(read_checkpoint(path))

    def timeseries(self) -> pd.DataFrame:
        """Records so far (one row every ``record_every`` steps), SI units in column names."""
        return pd.DataFrame(self.records)

"""Bed files: the settled beds ``dem fill`` writes and anchor runs start from (SI units).

A bed file (npz, written atomically, format ``dem-bed-2``) holds the bin's particles
(``pos_m``, ``radius_m``, ``class_index``, ``class_names``), the card's ``particle_set_key``, the
bin ``bin_m`` (L, W, H), the fill's ``spec_json`` and ``summary_json``, and the settled contact
state (:class:`ContactState`). Format ``dem-bed-1`` (positions only) still loads, without a
contact state. Also here: the bin's walls, surface height maps and the simulation of a bed.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass

import numpy as np

from dem.engine import geometry as geo
from dem.engine.neighbors import carry_pair_state, carry_wall_state
from dem.engine.simulation import Simulation
from dem.io.card import Card
from dem.trials.common import install_card_bonds, set_card_time_step
from dem.util.files import atomic_open

FILL_FORMAT = "dem-bed-2"
#: formats load_bed reads (dem-bed-1: positions only, no contact state)
READABLE_FORMATS = ("dem-bed-1", FILL_FORMAT)


def add_bin_walls(sim: Simulation, length: float, width: float, wall_material: int) -> None:
    """Floor z = 0 and four inward-facing side planes at x = +/-L/2, y = +/-W/2."""
    sim.walls.add(geo.PLANE, geo.plane_row((0, 0, 0), (0, 0, 1)), wall_material)
    for axis, half in ((0, 0.5 * length), (1, 0.5 * width)):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = -sign
            p = np.zeros(3)
            p[axis] = sign * half
            sim.walls.add(geo.PLANE, geo.plane_row(p, n), wall_material)


# ---------------------------------------------------------------------- bed files
@dataclass
class ContactState:
    """The contact state of a settled bed, by bed particle index (SI units).

    ``vel`` (n, 3) m/s and ``omg`` (n, 3) rad/s per particle; ``pair_ab`` (p, 2) the particle
    pairs (a < b) with a non-zero history ``pair_hist`` (p, 6) as seen from a (tangential spring
    displacement m, rolling spring); ``wall_pk`` (w, 2) (particle, bin wall index) with
    ``wall_hist`` (w, 6); ``n_walls`` the number of bin walls the wall indices refer to."""

    vel: np.ndarray
    omg: np.ndarray
    pair_ab: np.ndarray
    pair_hist: np.ndarray
    wall_pk: np.ndarray
    wall_hist: np.ndarray
    n_walls: int


@dataclass
class Bed:
    pos: np.ndarray
    rad: np.ndarray
    class_index: np.ndarray
    class_names: list
    key: str
    bin_m: tuple
    spec_json: str
    summary: dict
    contacts: ContactState | None = None

    @property
    def length(self):
        return self.bin_m[0]

    @property
    def width(self):
        return self.bin_m[1]

    @property
    def height(self):
        return self.bin_m[2]

    def digest(self) -> str:
        """SHA-256 of the bed's particles and contact state (what a run starting from it sees)."""
        h = hashlib.sha256(self.pos.tobytes() + self.rad.tobytes())
        if self.contacts is not None:
            c = self.contacts
            for a in (c.vel, c.omg, c.pair_ab, c.pair_hist, c.wall_pk, c.wall_hist):
                h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()


def contact_state_of(sim: Simulation) -> ContactState:
    """The contact state of ``sim`` (prepared, walls = the bin walls only), indexed by the
    particles' current order (the order the bed file stores them in)."""
    if len(sim.tools) or sim.fixed.any():
        raise ValueError("a bed's contact state is taken from a fill (no tools, no fixed spheres)")
    keep = np.any(sim.pair_hist != 0.0, axis=1)
    pair_ab = np.stack([sim.pair_i[keep], sim.pair_j[keep]], axis=1).astype(np.int64)
    wkeep = np.any(sim.cand_hist != 0.0, axis=1)
    wall_pk = np.stack([sim.cand_p[wkeep], sim.cand_k[wkeep]], axis=1).astype(np.int64)
    return ContactState(sim.vel.copy(), sim.omg.copy(), pair_ab, sim.pair_hist[keep].copy(),
                        wall_pk, sim.cand_hist[wkeep].copy(), len(sim.walls))


def restore_contact_state(sim: Simulation, state: ContactState, sim_to_bed: np.ndarray) -> int:
    """Give ``sim`` (prepared; its first ``state.n_walls`` walls are the bin walls) the bed's
    contact histories. ``sim_to_bed[i]`` is the bed index of sim particle i (after any sort).
    Contacts involving a particle not in ``sim`` (subset) are skipped. The springs are kept as
    displacements: under a card with other stiffnesses they carry other forces (capped by its
    friction at the first step). Returns the number of particle-pair histories restored."""
    n_bed = state.vel.shape[0]
    bed_to_sim = np.full(n_bed, -1, dtype=np.int64)
    bed_to_sim[sim_to_bed] = np.arange(sim_to_bed.size)
    no_bonds_i8, no_bonds_f = np.zeros(0, dtype=np.int8), np.zeros(0)  # histories only, no bonds
    carry_pair_state(bed_to_sim, state.pair_ab[:, 0].copy(), state.pair_ab[:, 1].copy(),
                     state.pair_hist, no_bonds_i8, no_bonds_f, sim.pair_start, sim.pair_j,
                     sim.pair_hist, no_bonds_i8, no_bonds_f)
    carry_wall_state(bed_to_sim, state.wall_pk[:, 0].copy(), state.wall_pk[:, 1].copy(),
                     state.wall_hist, sim.cand_start, sim.cand_k, sim.cand_hist)
    sim.invalidate_forces()
    return int(np.count_nonzero(np.any(sim.pair_hist != 0.0, axis=1)))


def save_bed(path, pos, rad, class_index, class_names, key, bin_m, spec_json, summary,
             contacts: ContactState | None = None) -> None:
    """Write a bed file atomically (format ``dem-bed-2``; without ``contacts`` the contact
    state arrays are empty and the bed loads with ``contacts = None``)."""
    c = contacts
    with atomic_open(path, "wb") as fh:
        np.savez(fh, format=FILL_FORMAT, pos_m=pos, radius_m=rad, class_index=class_index,
                 class_names=np.array(class_names), particle_set_key=key,
                 bin_m=np.asarray(bin_m, dtype=float), spec_json=spec_json,
                 summary_json=json.dumps(summary), has_contacts=c is not None,
                 vel_m_s=c.vel if c else np.zeros((0, 3)), omega_rad_s=c.omg if c else np.zeros((0, 3)),
                 contact_pairs=c.pair_ab if c else np.zeros((0, 2), dtype=np.int64),
                 contact_hist=c.pair_hist if c else np.zeros((0, 6)),
                 wall_contacts=c.wall_pk if c else np.zeros((0, 2), dtype=np.int64),
                 wall_hist=c.wall_hist if c else np.zeros((0, 6)),
                 n_bin_walls=c.n_walls if c else 0)


def _contacts_from(z) -> ContactState | None:
    if str(z["format"]) == "dem-bed-1" or not bool(z["has_contacts"]):
        return None
    return ContactState(z["vel_m_s"].copy(), z["omega_rad_s"].copy(), z["contact_pairs"].copy(),
                        z["contact_hist"].copy(), z["wall_contacts"].copy(), z["wall_hist"].copy(),
                        int(z["n_bin_walls"]))


def load_bed(path: str, card: Card | None = None) -> Bed:
    """Read a bed file; with ``card``, refuse it unless the card's particle set matches."""
    if not os.path.exists(path):
        raise ValueError(f"bed file {path!r} does not exist (make one with dem fill)")
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["format"]) not in READABLE_FORMATS:
                raise KeyError("format")
            bed = Bed(z["pos_m"].copy(), z["radius_m"].copy(), z["class_index"].copy(),
                      [str(s) for s in z["class_names"]], str(z["particle_set_key"]),
                      tuple(float(v) for v in z["bin_m"]), str(z["spec_json"]),
                      json.loads(str(z["summary_json"])), _contacts_from(z))
    except (KeyError, OSError, ValueError) as exc:
        raise ValueError(f"bed file {path!r} is not a {FILL_FORMAT} file ({exc})") from None
    if card is not None and bed.key != card.particle_set_key():
        raise ValueError(f"bed file {path!r} was filled with another particle set than the card "
                         f"{card.name!r} (sizes/densities differ); refill with this card")
    return bed


def surface_height(pos, rad, length, width, cell=None) -> float:
    """Mean surface height (m): mean over columns of the top (z + r) of the particles whose
    centres fall in each column (column side ``cell``, default 2 x the mean diameter)."""
    hm = height_map(pos, rad, length, width, cell)[0]
    return float(np.nanmean(hm))


def height_map(pos, rad, length, width, cell=None):
    """Surface height map (m): per cell, the highest particle top z + r; NaN where empty.
    Returns (map (nx, ny), x centres, y centres)."""
    cell = float(cell) if cell else 4.0 * float(np.mean(rad))
    nx = max(1, int(round(length / cell)))
    ny = max(1, int(round(width / cell)))
    ix = np.clip(((pos[:, 0] + 0.5 * length) / length * nx).astype(int), 0, nx - 1)
    iy = np.clip(((pos[:, 1] + 0.5 * width) / width * ny).astype(int), 0, ny - 1)
    hm = np.full((nx, ny), -np.inf)
    np.maximum.at(hm, (ix, iy), pos[:, 2] + rad)
    hm[~np.isfinite(hm)] = np.nan
    xc = -0.5 * length + (np.arange(nx) + 0.5) * length / nx
    yc = -0.5 * width + (np.arange(ny) + 0.5) * width / ny
    return hm, xc, yc


def build_bed_simulation(bed: Bed, card: Card, dt: float | None = None, dt_fraction: float = 0.25,
                         record_every: int = 100, seed: int = 0, threads: int | None = None,
                         z_top: float | None = None, margin: float = 0.01, subset=None, fixed=None):
    """A Simulation holding the bed in its bin with the card's (possibly new) contact
    properties; bonds are installed with the card's gap tolerance. Returns (sim, ids, bonds).

    ``subset`` (bool mask over the bed's particles, default all) chooses the particles to load;
    ``fixed`` (bool mask over the bed, default none) marks loaded ones as fixed spheres (see
    :mod:`dem.trials.active_zone`). The time step does not depend on either (it follows the card).

    A bed with a contact state (format ``dem-bed-2``) gives the loaded particles their settled
    velocities, spins and contact histories before the bonds are installed; ``sim.bed_histories``
    is the number of particle-pair histories restored (0 for a positions-only bed)."""
    n_bed = bed.rad.size
    subset = np.ones(n_bed, dtype=bool) if subset is None else np.asarray(subset, dtype=bool)
    fixed = np.zeros(n_bed, dtype=bool) if fixed is None else np.asarray(fixed, dtype=bool)
    if subset.shape != (n_bed,) or fixed.shape != (n_bed,):
        raise ValueError(f"subset and fixed must be boolean masks over the bed's {n_bed} particles")
    z_top = z_top if z_top is not None else bed.height + 0.12
    lo = (-0.5 * bed.length - margin, -0.5 * bed.width - margin, -margin)
    hi = (0.5 * bed.length + margin, 0.5 * bed.width + margin, z_top)
    sim = Simulation(lo, hi, dt=dt, record_every=record_every, seed=seed, threads=threads)
    ids = card.apply(sim)
    add_bin_walls(sim, bed.length, bed.width, ids["wall"])
    n_bin_walls = len(sim.walls)
    c = bed.contacts
    if c is not None and c.n_walls != n_bin_walls:
        raise ValueError(f"bed contact state refers to {c.n_walls} bin walls, the bin has {n_bin_walls}")
    first_id = sim.next_id
    added = []
    for ci, name in enumerate(bed.class_names):
        sel = (bed.class_index == ci) & subset
        if np.any(sel):
            sim.add_particles(bed.pos[sel], bed.rad[sel], ids[card.particle_class(name).name],
                              velocities=None if c is None else c.vel[sel],
                              omegas=None if c is None else c.omg[sel],
                              check_overlap=False, fixed=fixed[sel])
            added.append(np.flatnonzero(sel))
    if dt is None:
        set_card_time_step(sim, card, dt_fraction)
    sim.prepare()
    sim.bed_histories = 0
    if c is not None:
        bed_of_id = np.concatenate(added)
        sim.bed_histories = restore_contact_state(sim, c, bed_of_id[sim.ids - first_id])
    return sim, ids, install_card_bonds(sim, card)

"""Do the contact bonds of an anchor run survive the start, before the tool arrives?

    python studies/anchor_bonds/bond_survival.py --bed BED.npz [--threads 2] [--settle-s 0.01]
        [--times-ms 1,5,20] [--variants restored,positions_only,resettled,restored_still]

An anchor run loads a bed file and installs the card's contact bonds on the touching pairs. This
script counts the intact bonds at 1, 5 and 20 ms (``--times-ms``) with no tool, for these ways of
starting (``--variants``, default the first three):

* ``restored``: the bed's saved contact state (velocities, friction and rolling springs) is
  restored, then the bonds are installed (what ``dem anchor`` does with a ``dem-bed-2`` bed: the
  bonds are installed on the settled bed as it is, forces included);
* ``positions_only``: the contact state is dropped, so the contacts start without tangential
  springs and the bed slips to rebuild them (what ``dem anchor`` did before the bed format 2);
* ``resettled``: positions only, then 0.01 s (``--settle-s``) without bonds and with local
  damping 0.7 rebuilds the springs, then the bonds are installed;
* ``restored_still``: as ``restored``, but every velocity and spin is set to zero before the bonds
  are installed (does the bed's residual motion at the fill's rest criterion break bonds?).

For ``restored`` it also reports, per depth band below the mean surface, the installed bonds, the
share whose shear spring force ks |s| at installation already exceeds the card's bond shear
strength (those break in the first step), and the share intact at the last time.

Prints one JSON line per variant (counts, fractions, wall time).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..")))

from dem.trials.bed import build_bed_simulation, load_bed, surface_height  # noqa: E402
from dem.io.card import load_card  # noqa: E402
from dem.engine.contact import BOND_INTACT  # noqa: E402

DEPTH_BANDS_M = (0.0, 0.01, 0.02, 0.04, 0.07, 1.0)  # depth of the pair's midpoint below the surface


def _count_over_time(sim, times_s):
    out, t0 = {}, sim.time
    for t in times_s:
        sim.run(steps=int(round((t0 + t - sim.time) / sim.dt)))
        out[f"intact_at_{t * 1000:g}ms"] = int(sim.bonds_intact)
    return out


def _bonded_pairs(sim):
    """(ids of the bonded pairs as (n, 2) sorted, midpoint depth m, shear spring force N)."""
    bonded = np.flatnonzero(sim.bond_state == BOND_INTACT)
    i, j = sim.pair_i[bonded], sim.pair_j[bonded]
    key = np.sort(np.stack([sim.ids[i], sim.ids[j]], axis=1), axis=1)
    zmid = 0.5 * (sim.pos[i, 2] + sim.pos[j, 2])
    return key, zmid, np.linalg.norm(sim.pair_hist[bonded, 0:3], axis=1)


def _depth_table(before, after, surface_z, ks, shear_n):
    key0, z0, s0 = before
    key1 = after[0]
    alive = set(map(tuple, key1))
    survived = np.array([tuple(k) in alive for k in key0])
    depth = surface_z - z0
    rows = []
    for lo, hi in zip(DEPTH_BANDS_M[:-1], DEPTH_BANDS_M[1:]):
        sel = (depth >= lo) & (depth < hi)
        n = int(sel.sum())
        rows.append({"depth_m": [lo, min(hi, float(depth.max()))], "installed": n,
                     "over_shear_strength_at_install": float(np.mean(ks * s0[sel] > shear_n)) if n else None,
                     "intact_at_end": float(np.mean(survived[sel])) if n else None})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--bed", required=True)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--settle-s", type=float, default=0.01)
    ap.add_argument("--times-ms", default="1,5,20")
    ap.add_argument("--variants", default="restored,positions_only,resettled")
    a = ap.parse_args(argv)
    times_s = [float(t) / 1000.0 for t in a.times_ms.split(",")]
    variants = a.variants.split(",")
    unknown = set(variants) - {"restored", "positions_only", "resettled", "restored_still"}
    if unknown:
        sys.exit(f"error: --variants: unknown {sorted(unknown)}")
    card = load_card(None)
    law = card.contact_law()
    bed = load_bed(a.bed, card)
    if bed.contacts is None:
        sys.exit(f"error: {a.bed} holds positions only (format dem-bed-1); refill it with dem fill")
    surface_z = surface_height(bed.pos, bed.rad, bed.length, bed.width)
    for variant in variants:
        t = time.perf_counter()
        restored = variant.startswith("restored")
        start = bed if restored else dataclasses.replace(bed, contacts=None)
        sim, _, installed = build_bed_simulation(start, card, threads=a.threads)
        if variant == "restored_still":
            sim.vel[:] = 0.0
            sim.omg[:] = 0.0
            sim.invalidate_forces()
        if variant == "resettled":
            sim.bond_state[:] = 0          # no bonds while the friction forces rebuild
            sim.local_damping = 0.7
            sim.run(duration=a.settle_s)
            sim.local_damping = 0.0
            installed = sim.install_bonds(card.bond_gap_tolerance)
        before = _bonded_pairs(sim)
        row = {"variant": variant, "particles": sim.n_particles, "installed": int(installed),
               "histories_restored": int(sim.bed_histories),
               "over_shear_strength_at_install": float(np.mean(law.ks * before[2] > law.bond_shear_N)),
               **_count_over_time(sim, times_s)}
        row.update({k.replace("intact", "fraction"): v / max(installed, 1)
                    for k, v in list(row.items()) if k.startswith("intact_at")})
        if restored:
            row["by_depth"] = _depth_table(before, _bonded_pairs(sim), surface_z, law.ks, law.bond_shear_N)
        row["wall_s"] = time.perf_counter() - t
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()

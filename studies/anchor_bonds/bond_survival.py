"""Do the contact bonds of an anchor run survive the start, before the tool arrives?

    python studies/anchor_bonds/bond_survival.py --bed BED.npz [--threads 2] [--settle-s 0.01]

An anchor run loads a bed file (positions only) and installs the card's bonds on the touching
pairs. The fresh contacts have no tangential springs, so the bed first slips a little to rebuild
its friction forces; with kt = 1e4 N/m a bond's 2e-4 N shear strength is exceeded after 20 nm of
tangential slip. This script counts the intact bonds at 1, 5 and 20 ms with no tool, for

* ``as_now``: bonds installed at once on the loaded bed (what ``dem anchor`` does);
* ``resettled``: the loaded bed first re-settles for ``--settle-s`` s without bonds (local
  damping 0.7), then the bonds are installed (the contacts keep their rebuilt springs).

Prints one JSON line per variant (counts, fractions, wall time).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..")))

from dem.bin_fill import build_bed_simulation, load_bed  # noqa: E402
from dem.card import load_card  # noqa: E402

TIMES_S = (0.001, 0.005, 0.020)


def _count_over_time(sim):
    out, t0 = {}, sim.time
    for t in TIMES_S:
        sim.run(steps=int(round((t0 + t - sim.time) / sim.dt)))
        out[f"intact_at_{t * 1000:g}ms"] = int(sim.bonds_intact)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--bed", required=True)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--settle-s", type=float, default=0.01)
    a = ap.parse_args(argv)
    card = load_card(None)
    bed = load_bed(a.bed, card)
    for variant in ("as_now", "resettled"):
        t = time.perf_counter()
        sim, _, installed = build_bed_simulation(bed, card, threads=a.threads)
        if variant == "resettled":
            sim.bond_state[:] = 0          # no bonds while the friction forces rebuild
            sim.local_damping = 0.7
            sim.run(duration=a.settle_s)
            sim.local_damping = 0.0
            installed = sim.install_bonds(card.bond_gap_tolerance)
        row = {"variant": variant, "particles": sim.n_particles, "installed": int(installed),
               **_count_over_time(sim)}
        row.update({k.replace("intact", "fraction"): v / max(installed, 1)
                    for k, v in list(row.items()) if k.startswith("intact_at")})
        row["wall_s"] = time.perf_counter() - t
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()

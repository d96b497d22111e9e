"""Pair and wall forces at fixed positions, this engine against LIGGGHTS 3.8 (the cases of
tests/test_liggghts_cohesion.py), with the former attraction k pi R* delta for reference.

    python studies/liggghts_cohesion/static_forces.py
"""
from __future__ import annotations

import math
import os
import sys
import tempfile
from pathlib import Path

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
sys.path[:0] = [ROOT, os.path.join(ROOT, "tests")]

import test_liggghts_cohesion as t  # noqa: E402


def main() -> int:
    print("| case | contact | overlap (m) | cohesion, LIGGGHTS (N) | cohesion, engine (N) | rel. diff | "
          "former k pi R* delta (N) | total, LIGGGHTS (N) | total, engine (N) |")
    print("|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for name in sorted(t.CASES):
            r1, r2, d, r3, h = t.CASES[name]
            work = Path(tmp) / name
            work.mkdir()
            lig = {c: t._liggghts_forces(work, r1, r2, d, r3, h, cohesion=c) for c in (False, True)}
            ours = {c: t._engine_forces(r1, r2, d, r3, h, cohesion=c) for c in (False, True)}
            for label, row, axis, delta, r_eff in (
                    ("pair (x on sphere 1)", 0, 0, r1 + r2 - d, r1 * r2 / (r1 + r2)),
                    ("wall (z)", 2, 2, r3 - h, r3)):
                cl = abs(lig[True][row, axis] - lig[False][row, axis])
                co = abs(ours[True][row, axis] - ours[False][row, axis])
                print(f"| {name} | {label} | {delta:.3g} | {cl:.10e} | {co:.10e} | {co / cl - 1:.1e} | "
                      f"{t.K * math.pi * r_eff * delta:.4e} | {lig[True][row, axis]:.10e} | "
                      f"{ours[True][row, axis]:.10e} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

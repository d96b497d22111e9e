"""A tiny poured bed against LIGGGHTS 3.8 (issue 24; studies/liggghts_anchor/).

The same 300 grains (the issue-24 material: Hertz E 5 MPa, nu 0.3, e 0.4, friction 0.5 / walls 0.4,
epsd2 rolling 0.4, SJKR 3e4 J/m3 with grains and walls) start from the same jittered lattice in a
3 x 3 cm bin in both engines, are poured, trimmed at 1.5 cm and settled; the packing fraction of
the trimmed bed and the grains it keeps must agree. Fails (not skips) when CI is set and liggghts
is missing (tests/_liggghts.py).
"""
from __future__ import annotations

import importlib.util
import os

import pytest

from tests._liggghts import liggghts_binary

HERE = os.path.dirname(os.path.abspath(__file__))
STUDY = os.path.join(HERE, "..", "studies", "liggghts_anchor", "anchor_compare.py")


def _study(monkeypatch):
    spec = importlib.util.spec_from_file_location("anchor_compare", STUDY)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    for name, value in {"HX": 0.015, "HY": 0.015, "Z_TRIM": 0.015, "Z_TOP": 0.08}.items():
        monkeypatch.setattr(mod, name, value)
    return mod


def test_tiny_poured_bed_matches_liggghts(monkeypatch):
    exe = liggghts_binary()
    monkeypatch.setenv("LIGGGHTS", exe)
    mod = _study(monkeypatch)
    o = mod.opts_default()
    lig = mod.bed_metrics(*mod.liggghts_bed(0, o, n=300, pour_s=0.25, settle_s=0.05))
    dem = mod.bed_metrics(*mod.engine_bed(0, o, n=300, pour_s=0.25, settle_s=0.05))
    # Tolerance from the measured scatter of this case (studies/liggghts_anchor/README.md, seeds
    # 0-4): per-seed engine-LIGGGHTS differences of phi_bed -7.5 % to +1.3 % (seed 0: -0.9 %), of
    # the grains kept -9 % to +0 %; means over 5 seeds -2.7 % (phi) and -4 % (grains). A single seed
    # can therefore only be held to about 8 % / 10 %: this guards gross convention errors (a factor
    # on cohesion or rolling, a wall law), not a few per cent.
    assert abs(dem["n"] - lig["n"]) <= 0.10 * lig["n"], (dem, lig)
    assert dem["phi_bed"] == pytest.approx(lig["phi_bed"], rel=0.08), (dem, lig)

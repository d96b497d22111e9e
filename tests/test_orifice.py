"""Orifice discharge (Beverloo check): floor geometry, and a small test-scale discharge.

The test scale uses a small container (a few hundred big particles, one thread); the full
Beverloo study is ``studies/beverloo/run_study.py`` (on demand).
"""
from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from dem.trials.orifice import (Grains, OrificeConfig, floor_with_round_hole, floor_with_square_hole,
                                run_orifice, settle_column)


def _area_tris(t):
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum()


def test_square_hole_floor_tiles_the_box():
    half, a = 0.05, 0.01
    polys = floor_with_square_hole(half, a)
    area = 0.0
    for p in polys:
        x, y = p[:, 0], p[:, 1]
        area += 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    assert area == pytest.approx((2 * half) ** 2 - (2 * a) ** 2, rel=1e-12)


def test_round_hole_floor_tiles_the_box():
    half, r, n = 0.05, 0.012, 64
    tris = floor_with_round_hole(half, r, n)
    polygon_area = 0.5 * n * r * r * math.sin(2 * math.pi / n)
    assert _area_tris(tris) == pytest.approx((2 * half) ** 2 - polygon_area, rel=1e-12)
    assert np.all(np.abs(tris[:, :, :2]) <= half + 1e-15)


# test scale: r 4.5-5.5 mm in a 12 x 12 cm box, fill 8 and 11 cm (~ 1200-1600 particles), one
# settled column shared by all runs (measured 2026-12-18: D 4.5 cm 0.2131 kg/s; D 6 cm 0.5369 /
# 0.5662 kg/s at fill 8 / 11 cm)
BOX = 0.06


@pytest.fixture(scope="module")
def column():
    return settle_column(BOX, 0.11, Grains(r_min_m=0.0045, r_max_m=0.0055), threads=1)


def _small(column, D, H, shape="square"):
    return run_orifice(OrificeConfig(D, shape, H, box_half_m=BOX, threads=1, max_s=1.5), column=column)


@pytest.fixture(scope="module")
def small_runs(column):
    return {(D, H): _small(column, D, H) for D, H in ((0.045, 0.08), (0.06, 0.08), (0.06, 0.11))}


#: Beverloo (Beverloo, Leniger & van de Velde 1961; Nedderman 1992; ../shared/reference/
#: regolith_and_laws.md): W = C rho_b sqrt(g) (D - k d)^(5/2), k = 1.4-1.6. The ratio of two
#: openings does not depend on C (nor on the square's 4/pi area factor): with d = 1.0 cm,
#: W(6 cm) / W(4.5 cm) = ((6 - k) / (4.5 - k))^(5/2) = 2.68 (k 1.4) to 2.84 (k 1.6). Widened by
#: +-10 %: twice the run-to-run spread of one rate (the same D at fill 8 and 11 cm, which Beverloo
#: says flow alike, differed by 5.3 % and 5.0 % on column seeds 0 and 1). Measured 2.52 / 2.63
#: (seeds 0 / 1, 2026-12-18; the study's 14 cm box gave 0.5742 / 0.2114 = 2.72). This box is
#: smaller than Beverloo asks (side 2 D at 6 cm, < 2.5 D; fill 1.3 D): the low side is expected.
BEVERLOO_K = (1.4, 1.6)
RATIO_BAND = (((0.06 - BEVERLOO_K[0] * 0.01) / (0.045 - BEVERLOO_K[0] * 0.01)) ** 2.5 / 1.1,
              ((0.06 - BEVERLOO_K[1] * 0.01) / (0.045 - BEVERLOO_K[1] * 0.01)) ** 2.5 * 1.1)
#: poured spheres pack between random loose (0.555, Onoda & Liniger 1990) and random close (0.64,
#: Scott & Kilgour 1969); in a box of side L = 12 d the layer d/2 thick along the 4 walls is about
#: half empty (wall effect), a factor 1 - d/L = 0.917: phi 0.509-0.587, rho_b 509-587 kg/m3 for
#: 1000 kg/m3 grains (the slab 2 d clear of floor and surface). Measured 536.6-544.2 (6 runs).
BULK_BAND = (1000.0 * 0.555 * (1 - 1 / 12), 1000.0 * 0.64 * (1 - 1 / 12))


def test_rate_grows_with_orifice(small_runs):
    """Beverloo's ratio of the 6 and 4.5 cm rates (RATIO_BAND, 2.44-3.12; was > 1.5) and the
    bulk density of poured spheres (BULK_BAND, 509-587 kg/m3; was 300-700)."""
    a, b = small_runs[(0.045, 0.08)], small_runs[(0.06, 0.08)]
    assert a["mass_flow_rate_kg_s"] > 0
    ratio = b["mass_flow_rate_kg_s"] / a["mass_flow_rate_kg_s"]
    assert RATIO_BAND[0] < ratio < RATIO_BAND[1], (ratio, RATIO_BAND)
    for r in small_runs.values():
        assert BULK_BAND[0] < r["bulk_density_kg_m3"] < BULK_BAND[1], r["bulk_density_kg_m3"]


def test_rate_does_not_depend_on_fill_height(small_runs):
    a, b = small_runs[(0.06, 0.08)], small_runs[(0.06, 0.11)]
    ra, rb = a["mass_flow_rate_kg_s"], b["mass_flow_rate_kg_s"]
    assert abs(ra - rb) / (0.5 * (ra + rb)) < 0.15
    assert b["total_mass_kg"] > 1.2 * a["total_mass_kg"]


@pytest.mark.slow  # ~10 s more; the round floor mesh is checked geometrically above
def test_round_orifice_flows(column):
    r = _small(column, 0.06, 0.08, "round")
    assert r["flowed"] and r["mass_flow_rate_kg_s"] > 0


@pytest.mark.parametrize("args,name", [(["--diameter", "-0.01"], "diameter"),
                                       (["--diameter", "0.03", "--shape", "hex"], "shape"),
                                       (["--diameter", "0.03", "--fill-height", "0.001"], "fill-height")])
def test_cli_bad_input(tmp_path, args, name):
    p = subprocess.run([sys.executable, "-m", "dem.cli", "orifice", *args, "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and name in lines[0]


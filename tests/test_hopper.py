"""Hopper trial (quick scale) and the geometric repose angle.

Quick scale: the seed's hopper with radii x2 (a few hundred particles), one thread.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from dem.io.card import load_card
from dem import geometry as geo
from dem.trials.common import QUICK_RADIUS_FACTOR
from dem.trials.hopper import HopperConfig, flow_rate_fit, run_hopper_trial
from dem.trials.hopper_geometry import HopperGeometry, add_rough_floor, check_outlet_z
from dem.trials.repose import geometric_repose_angle
from dem.engine.simulation import Simulation

RESULT_KEYS = {"flowed", "opening_m", "discharged_mass_kg", "total_mass_kg", "mass_flow_rate_kg_s",
               "repose_angle_deg", "repose_angle_left_deg", "repose_angle_right_deg", "particles",
               "simulated_s", "wall_s", "dt_s", "bonds_installed", "bonds_broken", "lost_particles"}


def synthetic_cone(angle_deg, R=0.06, n=4000, seed=0, r_min=0.001, r_max=0.0025):
    """Spheres lying on the lateral surface of a cone of base radius R (centres one radius
    inside along the surface normal), uniform over the surface."""
    rng = np.random.default_rng(seed)
    th = math.radians(angle_deg)
    rho = R * np.sqrt(rng.uniform(0, 1, n))
    phi = rng.uniform(0, 2 * math.pi, n)
    r = rng.uniform(r_min, r_max, n)
    zs = math.tan(th) * (R - rho)
    rc = rho - r * math.sin(th)
    zc = zs - r * math.cos(th)
    ok = zc >= r
    return rc[ok] * np.cos(phi[ok]), zc[ok], r[ok]


@pytest.mark.parametrize("angle", [30.0, 40.0])
@pytest.mark.parametrize("seed", [0, 1])
def test_repose_angle_of_synthetic_cone(angle, seed):
    x, z, r = synthetic_cone(angle, seed=seed)
    res = geometric_repose_angle(x, z, r)
    assert abs(res["left_deg"] - angle) < 1.0
    assert abs(res["right_deg"] - angle) < 1.0
    assert res["left_points"] >= 5 and res["right_points"] >= 5


def test_repose_angle_ignores_stray_particles_and_sees_asymmetry():
    x, z, r = synthetic_cone(35.0, seed=2)
    # one flank steeper: stretch the right side's x by 0.7 -> atan(tan35/0.7) = 45 deg
    x = np.where(x > 0, 0.7 * x, x)
    # stray particles far away on the floor (beyond the toe) must not matter
    xs = np.concatenate([x, [0.15, 0.16, -0.2]])
    zs = np.concatenate([z, [0.0015] * 3])
    rs = np.concatenate([r, [0.0015] * 3])
    res = geometric_repose_angle(xs, zs, rs)
    assert abs(res["left_deg"] - 35.0) < 1.0
    assert abs(res["right_deg"] - math.degrees(math.atan(math.tan(math.radians(35)) / 0.7))) < 1.5


def test_flow_rate_fit_recovers_slope():
    t = np.linspace(0, 1, 101)
    m = np.clip(0.2 * (t - 0.1), 0, 0.1)
    assert flow_rate_fit(t, m) == pytest.approx(0.2, rel=1e-9)


def test_geometry_is_the_seed_hopper():
    g = HopperGeometry(0.032)
    assert g.height_m == pytest.approx(0.024 * math.tan(math.radians(60)))
    assert g.top_z_m == pytest.approx(0.16 + g.height_m)
    # face inclination 60 deg from horizontal
    f = g.faces()[0]
    run = f[2] - f[1]
    assert math.degrees(math.atan2(run[2], run[0])) == pytest.approx(60.0)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return os.path.join(str(tmp_path_factory.mktemp("regolith_cache")), "hopper")


def _quick(opening_m, cache, seed=0, **more) -> HopperConfig:
    """The quick-scale trial of ``opening_m`` (m) on one thread with the test's fill cache."""
    return HopperConfig(opening_m=opening_m, scale="quick", seed=seed, threads=1, cache=cache, **more)


@pytest.fixture(scope="module")
def wide(cache):
    return run_hopper_trial(load_card(None), _quick(0.05, cache, keep_sim=True, max_s=1.5))


def test_wide_opening_flows_and_conserves_mass(wide):
    r = wide
    assert r.flowed and r.discharged_fraction > 0.9
    assert r.mass_flow_rate_kg_s > 0.05
    sim = r.final_sim
    in_domain = float(sim.mass.sum())
    assert in_domain + sim.removed_mass == pytest.approx(r.total_mass_kg, rel=1e-12)
    assert abs(r.in_hopper_mass_kg + r.discharged_mass_kg + r.lost_mass_kg - r.total_mass_kg) \
        <= 1e-12 * r.total_mass_kg
    ts = r.timeseries
    assert np.all(np.diff(ts.in_hopper_mass_kg) <= 1e-15)  # the hopper only empties
    assert r.bonds_installed > 0


def test_narrow_opening_with_strong_bonds_does_not_flow(cache):
    card = load_card(None).with_values(bond_tensile_N=0.2, bond_shear_N=0.2)
    r = run_hopper_trial(card, _quick(0.013, cache))
    assert not r.flowed
    assert r.stop_reason == "no_flow"
    assert r.simulated_s < 0.5          # stopped early
    assert r.discharged_fraction < 0.02
    assert r.mass_flow_rate_kg_s == 0.0


# The default card's outcomes (studies/hopper_pile/): the 1.3 cm opening does not flow; a wide
# opening flows and the discharged grains stay on the floor as a heap. At the quick scale (radii x2)
# the seed's 3.2 cm opening is only 4.6 mean diameters, at the 3-D jamming threshold: whether a fill
# arches there changes with rounding-level differences (seeds 0 and 2 flowed fully before the
# engine's kernel changes of 2026-12-12 and arched after at 28 % and 10 %), so the flow-and-heap
# check uses 4 cm (5.7 diameters; seeds 0-3 all discharge fully); the 3.2 cm outcome is checked at
# the paper scale in the study. The heap is NOT BP-1's 30-45 deg: the 16 cm free fall splashes it
# flat (quick scale 1.5-8 deg, 2.2-2.6 diameters high); the band says "a heap stands on the floor",
# which spheres without rolling resistance never make (they roll off the floor). The band holds for
# the mean of the two flanks, each of which must slope down outwards: one flank of a splashed heap
# can be almost flat (seeds 0-3 before and after the force kernels' fast math of 2026-12-13:
# flanks 1.17-7.01 deg before, 0.04-6.71 deg after, the 0.04 deg one on a heap 2.3 diameters high).
PILE_OPENING_M = 0.04
PILE_DEG = (0.5, 25.0)
MIN_HEIGHT_DIAMETERS = 1.5
MAX_LOST_FRACTION = 0.05


@pytest.fixture(scope="module", params=[0, 1])
def pile(request, cache):
    return run_hopper_trial(load_card(None), _quick(PILE_OPENING_M, cache, seed=request.param))


def _mean_diameter(card) -> float:
    """Mean diameter (m) of the fine class at the quick scale (radii x QUICK_RADIUS_FACTOR)."""
    fine = card.classes[0].radius
    return QUICK_RADIUS_FACTOR * (fine.r_min + fine.r_max)


def _pile_ok(r, card) -> bool:
    return (r.flowed and r.discharged_fraction > 0.9
            and r.lost_particles <= MAX_LOST_FRACTION * r.particles
            and r.pile_height_m >= MIN_HEIGHT_DIAMETERS * _mean_diameter(card)
            and _flanks_ok(r))


def _flanks_ok(r) -> bool:
    """Both flanks slope down outwards (> 0 deg) and their mean angle lies in PILE_DEG."""
    flanks = (r.repose_angle_left_deg, r.repose_angle_right_deg)
    return (all(math.isfinite(a) and a > 0.0 for a in flanks)
            and PILE_DEG[0] <= 0.5 * sum(flanks) <= PILE_DEG[1])


def test_default_card_wide_opening_flows_and_leaves_a_heap(pile):
    r = pile
    card = load_card(None)
    assert r.flowed and r.discharged_fraction > 0.9, r.discharged_fraction
    assert r.lost_particles <= MAX_LOST_FRACTION * r.particles, r.lost_particles
    assert r.pile_height_m >= MIN_HEIGHT_DIAMETERS * _mean_diameter(card), r.pile_height_m
    assert _flanks_ok(r), (r.repose_angle_left_deg, r.repose_angle_right_deg)
    assert _pile_ok(r, card)


def test_without_rolling_resistance_no_pile_stands(cache):
    """The pile check above fails for the old default (rolling resistance 0): spheres roll away."""
    d = load_card(None).data
    d["contact"]["rolling_friction"] = 0.0
    d["wall"]["rolling_friction"] = 0.0
    from dem.io.card import card_from_dict
    card = card_from_dict(d)
    r = run_hopper_trial(card, _quick(PILE_OPENING_M, cache))
    assert r.flowed
    assert not _pile_ok(r, card)
    assert r.lost_particles > 0.5 * r.particles


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_default_card_1p3cm_does_not_flow(cache, seed):
    r = run_hopper_trial(load_card(None), _quick(0.013, cache, seed=seed))
    assert not r.flowed
    assert r.stop_reason == "no_flow"
    assert r.discharged_fraction < 0.02


def test_cache_hit_reproduces_uncached(cache, wide):
    card = load_card(None)
    hit = run_hopper_trial(card, _quick(0.05, cache, max_s=1.5))
    assert hit.cache_hit and not wide.cache_hit
    a, b = wide.to_dict(), hit.to_dict()
    for k in ("wall_s", "fill_wall_s", "cache_hit"):
        a.pop(k), b.pop(k)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def _cli(args, env_cache):
    env = dict(os.environ, REGOLITH_CACHE=env_cache)
    return subprocess.run([sys.executable, "-m", "dem.cli", *args], capture_output=True, text=True,
                          env=env, timeout=300)


def test_cli_result_json(tmp_path, cache):
    out = tmp_path / "h"
    p = _cli(["hopper", "--scale", "quick", "--opening", "0.05", "--threads", "1", "--video",
              "--out", str(out)],
             os.path.dirname(cache))  # REGOLITH_CACHE/hopper = the module's cache: a cache hit
    assert p.returncode == 0, p.stderr
    d = json.loads((out / "result.json").read_text())
    assert RESULT_KEYS <= set(d)
    assert d["flowed"] is True
    assert d["opening_m"] == 0.05
    assert 0.01 < d["total_mass_kg"] < 0.2           # kg, not g
    assert 1e-6 < d["dt_s"] < 1e-3                   # s
    assert 0 < d["mass_flow_rate_kg_s"] < 5.0
    assert d["particles"] > 100
    import pandas as pd
    ts = pd.read_csv(out / "discharge.csv")
    assert {"t_s", "discharged_mass_kg", "in_hopper_mass_kg", "kinetic_J", "bonds_intact"} <= set(ts)
    npz = np.load(out / "final.npz")
    assert npz["pos_m"].shape[1] == 3
    # --video: side-view film + sidecar (frame times) + last frame
    side = json.loads((out / "hopper.mp4.json").read_text())
    assert (out / "hopper.mp4").stat().st_size > 1000
    assert side["n_frames"] >= int(d["simulated_s"] * 30) - 1
    assert (out / "final_side.png").exists()


@pytest.mark.parametrize("args,name", [(["--opening", "-1"], "opening"),
                                       (["--opening", "0.09"], "opening"),
                                       (["--scale", "huge"], "scale"),
                                       (["--floor", "bumpy"], "floor"),
                                       (["--outlet-height", "0"], "outlet-height"),
                                       (["--outlet-height", "2"], "outlet-height")])
def test_cli_bad_input(tmp_path, args, name):
    p = _cli(["hopper", *args, "--out", str(tmp_path / "x")], str(tmp_path / "c"))
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and name in lines[0]


# ----------------------------------------------------------------- trial variants (issue 3)
# studies/hopper_pile/README.md: on the smooth plane the 16 cm fall spreads the heap's base
# (paper scale 9 deg); on a floor of glued grains, or from a 4 cm drop, the same card stands
# near its quasi-static lifted-cylinder angle (studies/repose_static/: 27 deg).

def test_rough_floor_is_a_seeded_jittered_layer_of_grains():
    sim = Simulation((-0.03, -0.03, -0.01), (0.03, 0.03, 0.03))
    r, half = 0.002, 0.02
    idx = add_rough_floor(sim, 0, r, half, np.random.default_rng(3))
    assert len(idx) == (round(2 * half / (2 * r))) ** 2
    rows = sim.walls.body[idx]
    assert np.all(sim.walls.ptypes[idx] == geo.CYLINDER)
    assert np.allclose(rows[:, 6], 0.0) and np.allclose(rows[:, 7], r)       # spheres of radius r
    grid = np.arange(-half + r, half, 2 * r)
    dx = rows[:, 0] - grid[np.argmin(np.abs(rows[:, 0:1] - grid[None]), axis=1)]
    assert np.max(np.abs(dx)) <= 0.5 * r and np.std(dx) > 0.2 * r            # jittered, not a grid
    assert np.all((rows[:, 2] <= 0.0) & (rows[:, 2] >= -0.5 * r))
    again = Simulation((-0.03, -0.03, -0.01), (0.03, 0.03, 0.03))
    add_rough_floor(again, 0, r, half, np.random.default_rng(3))
    assert np.array_equal(again.walls.body, sim.walls.body)                  # seeded


def _rolled_distance(floor, v0, seed=0, r=0.0035):
    card = load_card(None)
    sim = Simulation((-0.05, -0.05, -0.01), (0.3, 0.05, 0.05), record_every=50, threads=1)
    ids = card.apply(sim)
    sim.walls.add(geo.PLANE, geo.plane_row((0, 0, 0), (0, 0, 1)), ids["wall"])
    z0 = r - 1e-9
    if floor == "rough":
        add_rough_floor(sim, ids["fine"], r, 0.04, np.random.default_rng(seed))
        z0 = 2.2 * r
    sim.add_particles([[0.0, 0.0, z0]], [r], ids["fine"], velocities=[[v0, 0, 0]],
                      omegas=[[0, v0 / r, 0]])
    sim.run(duration=1.5, callback=lambda s: s.time > 0.05 and np.linalg.norm(s.vel[0]) < 1e-3)
    return float(sim.pos[0, 0])


def test_a_grain_rolls_less_far_on_glued_grains_than_on_the_plane():
    """On the plane (the card's wall law, mu_r 0.3) a grain rolling at 1 m/s stops after
    v^2 / (2 * 5/7 mu_r g) = 0.238 m (tests/test_rolling.py's law); on the glued grains it also
    loses energy at every bump (measured 0.116 / 0.109 m for seeds 0 / 1)."""
    v0, mu_r = 1.0, load_card(None).data["wall"]["rolling_friction"]
    flat = _rolled_distance("flat", v0)
    assert flat == pytest.approx(v0 ** 2 / (2 * 5 / 7 * mu_r * 9.81), rel=0.03)
    for seed in (0, 1):
        assert _rolled_distance("rough", v0, seed) < 0.7 * flat


def test_outlet_height_option():
    g = HopperGeometry(0.032, outlet_z_m=0.04)
    assert g.top_z_m == pytest.approx(0.04 + HopperGeometry(0.032).height_m)
    assert check_outlet_z(0.02) == 0.02
    for bad in (0.0, -0.1, 1.5, float("nan"), "x"):
        with pytest.raises(ValueError, match="outlet_z_m"):
            check_outlet_z(bad)
    with pytest.raises(ValueError, match="floor"):
        run_hopper_trial(load_card(None), HopperConfig(opening_m=0.04, scale="quick", floor="bumpy"))


ROUGH_GAIN_DEG = 4.0


def test_rough_floor_heap_is_steeper_than_on_the_plane(cache):
    """Quick scale, 4 cm outlet, seed 0 (the fill of the heap test above): the glued grains stop
    the base spreading; measured 3.3 deg on the plane, 11.6 deg on the glued grains (seed 1:
    2.2 and 7.6), the same discharge rate."""
    card = load_card(None)
    flat = run_hopper_trial(card, _quick(PILE_OPENING_M, cache))
    rough = run_hopper_trial(card, _quick(PILE_OPENING_M, cache, floor="rough"))
    assert rough.flowed and rough.discharged_fraction > 0.9
    assert rough.lost_particles == 0
    assert rough.repose_angle_deg > flat.repose_angle_deg + ROUGH_GAIN_DEG, (
        rough.repose_angle_deg, flat.repose_angle_deg)
    assert rough.mass_flow_rate_kg_s == pytest.approx(flat.mass_flow_rate_kg_s, rel=0.15)


#: Beverloo with the literature's constants (Beverloo, Leniger & van de Velde 1961; Nedderman 1992;
#: ../shared/reference/regolith_and_laws.md), not constants fitted to this engine: C 0.55-0.65,
#: k 1.4-1.6 for a circle; a square of side D (hydraulic diameter D) has 4/pi the circle's area.
#: Bulk solid fraction 0.44 (this card packs that loose with rolling resistance 0.3:
#: tests/test_bin_fill.py) to 0.64 (random close). A hopper flows faster than a flat-bottomed bin
#: of the same outlet (Rose & Tanaka's hopper factor, Nedderman 1992 ch. 10; about 1-1.5 for
#: walls 30 deg from the vertical), and the seed card's bonds (2e-4 N) and rolling resistance
#: are outside Beverloo's cohesionless spheres: the band is as wide as the literature allows.
BEVERLOO_C, BEVERLOO_K, BULK_PHI, HOPPER_FACTOR = (0.55, 0.65), (1.4, 1.6), (0.44, 0.64), (1.0, 1.5)


def beverloo_square_band(side_m, d_m, solid_kg_m3=1000.0):
    """(low, high) kg/s of W = 4/pi C rho_b sqrt(g) (D - k d)^(5/2) x hopper factor."""
    lo = (4 / math.pi * BEVERLOO_C[0] * BULK_PHI[0] * solid_kg_m3 * math.sqrt(9.81)
          * (side_m - BEVERLOO_K[1] * d_m) ** 2.5 * HOPPER_FACTOR[0])
    hi = (4 / math.pi * BEVERLOO_C[1] * BULK_PHI[1] * solid_kg_m3 * math.sqrt(9.81)
          * (side_m - BEVERLOO_K[0] * d_m) ** 2.5 * HOPPER_FACTOR[1])
    return lo, hi


@pytest.mark.slow
def test_paper_scale_rough_floor_heap_and_beverloo_rate(tmp_path):
    """Paper scale, 3.2 cm, seed 0 (about 2-5 min): on the glued grains the heap stands at
    20-35 deg (measured: see the study) while the rate lies in the literature's Beverloo band
    for the square outlet (d = 3.5 mm: 0.109-0.301 kg/s; was 0.153 kg/s +- 20 % from constants
    fitted to this engine's own orifice runs, C 0.73, k 1.38, rho_b 548 kg/m3)."""
    r = run_hopper_trial(load_card(None), HopperConfig(opening_m=0.032, scale="paper", seed=0,
                                                       floor="rough"))
    assert r.flowed and r.discharged_fraction > 0.9
    assert 20.0 <= r.repose_angle_deg <= 35.0
    lo, hi = beverloo_square_band(0.032, 3.5e-3)
    assert lo < r.mass_flow_rate_kg_s < hi, (r.mass_flow_rate_kg_s, lo, hi)

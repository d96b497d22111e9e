"""The geometric repose-angle reference (dem.trials.repose) against analytical shapes."""
import math

import numpy as np
import pytest

from dem.trials.repose import (binned_repose_angle, geometric_repose_angle, robust_line,
                        silhouette_profile)
from test_hopper import synthetic_cone


def test_silhouette_of_one_sphere_is_its_upper_semicircle():
    xs, env = silhouette_profile([0.01], [0.02], [0.003], step=1e-5)
    inside = np.isfinite(env)
    assert xs[inside].min() >= 0.01 - 0.003 - 1e-12 and xs[inside].max() <= 0.01 + 0.003 + 1e-12
    expected = 0.02 + np.sqrt(np.maximum(0.003 ** 2 - (xs[inside] - 0.01) ** 2, 0.0))
    np.testing.assert_allclose(env[inside], expected, atol=1e-15)
    assert np.nanmax(env) == pytest.approx(0.023, abs=1e-9)


def test_silhouette_takes_the_higher_of_two_overlapping_discs():
    xs, env = silhouette_profile([0.0, 0.002], [0.0, 0.001], [0.002, 0.002], step=1e-4)
    k = np.argmin(np.abs(xs - 0.002))
    assert env[k] == pytest.approx(0.003, abs=1e-12)  # top of the second disc
    k = np.argmin(np.abs(xs + 0.0015))
    assert env[k] == pytest.approx(math.sqrt(0.002 ** 2 - (xs[k]) ** 2), abs=1e-12)


def test_robust_line_ignores_a_third_of_outliers():
    rng = np.random.default_rng(3)
    u = np.linspace(0, 1, 300)
    v = 0.4 * u + 0.1 + rng.normal(0, 0.002, u.size)
    out = rng.choice(u.size, 100, replace=False)
    v[out] = rng.uniform(-1, 1, out.size)
    _, d, n = robust_line(u, v)
    assert math.degrees(math.atan2(d[1], d[0])) == pytest.approx(math.degrees(math.atan(0.4)), abs=0.2)
    assert 180 <= n <= 230


@pytest.mark.parametrize("angle", [20.0, 30.0, 40.0])
def test_cone_angle_recovered_from_the_silhouette(angle):
    x, z, r = synthetic_cone(angle, seed=4)
    res = geometric_repose_angle(x, z, r, 0.2, 0.7)
    assert res["left_deg"] == pytest.approx(angle, abs=0.5)
    assert res["right_deg"] == pytest.approx(angle, abs=0.5)
    assert res["left_points"] > 50 and res["right_points"] > 50


def _low_cone_with_skirt(angle, seed):
    """A 2 cm cone of 3-5 mm spheres (5 diameters high) on a monolayer skirt of touching spheres
    that reaches 60 % beyond the toe: the skirt's tops (4-5 mm) sit at the 20 % window edge."""
    height = 0.02
    base = height / math.tan(math.radians(angle))
    x, z, r = synthetic_cone(angle, R=base, n=int(3000 * base / 0.06), seed=seed, r_min=0.0015,
                             r_max=0.0025)
    rng = np.random.default_rng(seed + 10)
    xs = np.concatenate([np.arange(-1.6 * base, -base + 0.002, 0.0045),
                         np.arange(base - 0.002, 1.6 * base, 0.0045)])
    rs = rng.uniform(0.0020, 0.0025, xs.size)
    return np.concatenate([x, xs]), np.concatenate([z, rs]), np.concatenate([r, rs])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_monolayer_skirt_at_the_window_edge_does_not_flatten_the_angle(seed):
    x, z, r = _low_cone_with_skirt(30.0, seed)
    res = geometric_repose_angle(x, z, r, 0.2, 0.7)
    assert res["left_deg"] == pytest.approx(30.0, abs=0.5)
    assert res["right_deg"] == pytest.approx(30.0, abs=0.5)


def test_the_former_binned_reference_fails_on_the_skirt():
    """Documents why the reference changed: one point per diameter with least squares lets the
    skirt into the fit (at least one flank off by > 5 deg on these piles)."""
    worst = []
    for seed in range(3):
        x, z, r = _low_cone_with_skirt(30.0, seed)
        res = binned_repose_angle(x, z, r, 0.2, 0.7)
        worst.append(max(abs(res["left_deg"] - 30.0), abs(res["right_deg"] - 30.0)))
    assert max(worst) > 5.0


def test_particles_beyond_the_toe_are_not_reached():
    x, z, r = synthetic_cone(35.0, seed=2)
    base = float(np.max(np.abs(x)))
    xs = np.concatenate([x, [base + 0.03, base + 0.031, -base - 0.05]])
    zs = np.concatenate([z, [0.004, 0.004, 0.006]])  # stacked stray grains above 20 % h
    rs = np.concatenate([r, [0.002, 0.002, 0.004]])
    a = geometric_repose_angle(x, z, r, 0.2, 0.7)
    b = geometric_repose_angle(xs, zs, rs, 0.2, 0.7)  # (the sample grid shifts a little)
    assert b["left_deg"] == pytest.approx(a["left_deg"], abs=0.02)
    assert b["right_deg"] == pytest.approx(a["right_deg"], abs=0.02)
    assert b["height_m"] == pytest.approx(a["height_m"], abs=1e-6)


def test_bad_window_is_refused():
    with pytest.raises(ValueError, match="lo_frac"):
        geometric_repose_angle([0.0], [0.0], [0.001], 0.7, 0.2)

"""Tests for dem.engine.kinematics.PrescribedMotion."""
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dem.engine.kinematics import PrescribedMotion, matrix_to_rotvec, rotvec_to_matrix


def rot(rv):
    return Rotation.from_rotvec(rv).as_matrix()


def test_rotvec_helpers_match_scipy():
    rng = np.random.default_rng(0)
    rv = rng.normal(size=(50, 3))
    rv[0] = 0.0
    rv[1] = [1e-10, 0, 0]
    np.testing.assert_allclose(rotvec_to_matrix(rv), rot(rv), atol=1e-14)
    small = rv[np.linalg.norm(rv, axis=1) < np.pi]
    np.testing.assert_allclose(matrix_to_rotvec(rot(small)), small, atol=1e-12)


def test_constant_velocity_segment_exact():
    m = PrescribedMotion([1.0, 3.0], [[0, 0, 0], [2, 4, -6]])
    R, x = m.pose(1.5)
    np.testing.assert_allclose(x, [0.5, 1.0, -1.5], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(R, np.eye(3))
    v, om = m.velocity(2.0)
    np.testing.assert_allclose(v, [1, 2, -3], atol=1e-15)
    np.testing.assert_array_equal(om, 0.0)


def test_rotation_mid_segment_half_angle():
    m = PrescribedMotion([0, 2], np.zeros((2, 3)), [[0, 0, 0], [0, 0, np.pi / 2]])
    R, _ = m.pose(1.0)
    np.testing.assert_allclose(R, rot([0, 0, np.pi / 4]), atol=1e-14)
    _, om = m.velocity(0.3)
    np.testing.assert_allclose(om, [0, 0, np.pi / 4], atol=1e-14)
    # general (non-coaxial) waypoints: half of the relative rotation, same axis
    r0, r1 = np.array([0.3, 0, 0]), np.array([0, 0.5, 0.2])
    m = PrescribedMotion([0, 1], np.zeros((2, 3)), [r0, r1])
    rel = matrix_to_rotvec(rot(r1) @ rot(r0).T)
    Rm, _ = m.pose(0.5)
    half = matrix_to_rotvec(Rm @ rot(r0).T)
    np.testing.assert_allclose(half, rel / 2, atol=1e-12)
    np.testing.assert_allclose(m.pose(1.0)[0], rot(r1), atol=1e-12)


def test_omega_integrates_to_relative_rotation():
    rng = np.random.default_rng(1)
    rv = rng.normal(scale=0.8, size=(5, 3))
    ts = np.array([0.0, 0.4, 1.0, 1.1, 2.5])
    m = PrescribedMotion(ts, rng.normal(size=(5, 3)), rv)
    for k in range(4):
        _, om = m.velocity(ts[k])  # right-continuous: segment starting at t_k
        dt = ts[k + 1] - ts[k]
        # exp(omega dt) R_k = R_{k+1}
        np.testing.assert_allclose(rot(om * dt) @ rot(rv[k]), rot(rv[k + 1]),
                                   atol=1e-12)
        # midpoint-rule integration of the pose ODE dR/dt = [omega]x R
        n = 200
        R = rot(rv[k])
        for _ in range(n):
            R = rot(om * dt / n) @ R
        np.testing.assert_allclose(R, m.pose(ts[k + 1])[0], atol=1e-10)


def test_multi_turn_about_fixed_axis():
    m = PrescribedMotion([0, 4], np.zeros((2, 3)), [[0, 0, 0], [0, 0, 4 * np.pi]])
    np.testing.assert_allclose(m.velocity(1.0)[1], [0, 0, np.pi], atol=1e-14)
    np.testing.assert_allclose(m.pose(0.5)[0], rot([0, 0, np.pi / 2]), atol=1e-14)
    np.testing.assert_allclose(m.pose(3.0)[0], rot([0, 0, np.pi]), atol=1e-12)


def test_velocity_is_finite_difference_of_pose():
    rng = np.random.default_rng(2)
    ts = np.array([0.0, 0.5, 1.3, 2.0])
    m = PrescribedMotion(ts, rng.normal(size=(4, 3)), rng.normal(size=(4, 3)))
    h = 1e-6
    for t in [0.1, 0.45, 0.7, 1.9]:
        R0, x0 = m.pose(t - h)
        R1, x1 = m.pose(t + h)
        v, om = m.velocity(t)
        np.testing.assert_allclose((x1 - x0) / (2 * h), v, atol=1e-7)
        W = (R1 - R0) / (2 * h) @ m.pose(t)[0].T  # = [omega]x
        np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], om, atol=1e-6)
        np.testing.assert_allclose(W + W.T, 0, atol=1e-6)


def test_insert_drag_retract_profile():
    z0, depth, drag = 0.10, 0.05, 0.20
    times = [0.0, 0.5, 2.5, 3.0]
    pos = [[0, 0, z0], [0, 0, z0 - depth], [drag, 0, z0 - depth], [drag, 0, z0]]
    m = PrescribedMotion(times, pos)
    for t, p in zip(times, pos):
        np.testing.assert_allclose(m.pose(t)[1], p, atol=1e-15)
    np.testing.assert_allclose(m.pose(0.25)[1], [0, 0, z0 - depth / 2], atol=1e-15)
    np.testing.assert_allclose(m.pose(1.5)[1], [drag / 2, 0, z0 - depth], atol=1e-15)
    np.testing.assert_allclose(m.velocity(0.2)[0], [0, 0, -0.1], atol=1e-15)
    np.testing.assert_allclose(m.velocity(0.5)[0], [0.1, 0, 0], atol=1e-15)  # right-cont.
    np.testing.assert_allclose(m.velocity(2.5)[0], [0, 0, 0.1], atol=1e-15)
    # held before / after, zero velocity there and at the last waypoint
    np.testing.assert_allclose(m.pose(-1.0)[1], pos[0])
    np.testing.assert_allclose(m.pose(10.0)[1], pos[-1])
    for t in (-1.0, 3.0, 10.0):
        v, om = m.velocity(t)
        assert not v.any() and not om.any()


def test_poses_vectorised_matches_scalar():
    rng = np.random.default_rng(3)
    m = PrescribedMotion([0, 1, 2], rng.normal(size=(3, 3)), rng.normal(size=(3, 3)))
    ts = np.linspace(-0.5, 2.5, 31)
    R, x, v, om = m.poses(ts)
    assert R.shape == (31, 3, 3) and x.shape == v.shape == om.shape == (31, 3)
    for i, t in enumerate(ts):
        Rs, xs = m.pose(t)
        vs, oms = m.velocity(t)
        np.testing.assert_allclose(R[i], Rs, atol=1e-15)
        np.testing.assert_allclose(x[i], xs, atol=1e-15)
        np.testing.assert_allclose(v[i], vs)
        np.testing.assert_allclose(om[i], oms)
    # rotations stay orthonormal
    np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-13)


def test_dict_round_trip_and_static():
    m = PrescribedMotion([0, 1], [[0, 0, 0], [1, 0, 0]], [[0, 0, 0], [0, 0.1, 0]])
    d = json.loads(json.dumps(m.to_dict()))
    assert set(d) == {"times_s", "positions_m", "rotations_rad"}
    m2 = PrescribedMotion.from_dict(d)
    for t in (0.3, 0.9):
        np.testing.assert_array_equal(m2.pose(t)[0], m.pose(t)[0])
        np.testing.assert_array_equal(m2.pose(t)[1], m.pose(t)[1])
    m3 = PrescribedMotion.from_dict({"times_s": [0, 1], "positions_m": [[0] * 3] * 2})
    np.testing.assert_array_equal(m3.rotations, 0.0)
    s = PrescribedMotion.static([1, 2, 3], [0, 0, np.pi])
    R, x = s.pose(5.0)
    np.testing.assert_allclose(x, [1, 2, 3])
    np.testing.assert_allclose(R, rot([0, 0, np.pi]), atol=1e-15)
    assert not s.velocity(0.0)[0].any()


@pytest.mark.parametrize("kwargs,match", [
    (dict(times=[0, 1, 1], positions=np.zeros((3, 3))), "times_s must be strictly"),
    (dict(times=[0, 2, 1], positions=np.zeros((3, 3))), "times_s must be strictly"),
    (dict(times=[], positions=np.zeros((0, 3))), "times_s"),
    (dict(times=[[0, 1]], positions=np.zeros((2, 3))), "times_s must have shape"),
    (dict(times=[0, 1], positions=np.zeros((3, 3))), "positions_m must have 2 rows"),
    (dict(times=[0, 1], positions=np.zeros((2, 2))), "positions_m must have shape"),
    (dict(times=[0, np.inf], positions=np.zeros((2, 3))), "times_s must be finite"),
    (dict(times=[0, 1], positions=np.zeros((2, 3)), rotations=[[0, 0, 0], [0, np.nan, 0]]),
     "rotations_rad must be finite"),
    (dict(times=[0, 1], positions=np.zeros((2, 3)), rotations=np.zeros((1, 3))),
     "rotations_rad must have 2 rows"),
])
def test_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PrescribedMotion(**kwargs)


def test_from_dict_validation():
    with pytest.raises(ValueError, match="positions_m is required"):
        PrescribedMotion.from_dict({"times_s": [0]})
    with pytest.raises(ValueError, match="unknown motion field"):
        PrescribedMotion.from_dict({"times_s": [0], "positions_m": [[0, 0, 0]],
                                    "positions": [[0, 0, 0]]})
    with pytest.raises(ValueError, match="times_s must be numeric"):
        PrescribedMotion.from_dict({"times_s": ["a"], "positions_m": [[0, 0, 0]]})

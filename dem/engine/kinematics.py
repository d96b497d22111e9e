"""Prescribed rigid-body motion from piecewise-linear waypoints (SI units).

A body pose maps body-frame points to the world: ``x_world = R @ x_body + x``.
Waypoint k gives the time ``times[k]`` (s), position ``positions[k]`` (m,
world) and rotation ``rotations[k]`` as a rotation vector (rad, axis * angle,
world frame, from the body frame): ``R_k = exp([rotations[k]]_x)``.

Between consecutive waypoints the position moves at constant velocity and
the orientation at constant angular velocity ``omega`` (world frame):
``R(t) = exp((t - t_k) [omega]_x) R_k``.  The segment's rotation increment is
``dphi = omega * (t_{k+1} - t_k)``:

* if the two waypoint rotation vectors are parallel (same fixed axis, or one
  of them zero), ``dphi = rot_{k+1} - rot_k`` exactly, so a segment may spin
  by more than pi (e.g. 0 -> 4*pi about z is two full turns);
* otherwise ``dphi = log(R_{k+1} R_k^T)``, the shortest rotation (angle <= pi).
  Split larger general rotations into more waypoints.

Before the first and after the last waypoint the pose is held and the
velocities are zero.  Velocities are right-continuous: at a waypoint time the
segment that starts there is used (zero at the last waypoint).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def rotvec_to_matrix(rv):
    """Rotation matrices (..., 3, 3) from rotation vectors (..., 3) in rad."""
    rv = np.asarray(rv, dtype=np.float64)
    th = np.linalg.norm(rv, axis=-1)
    small = th < 1e-8
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th ** 2 / 6.0, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th ** 2 / 24.0, (1.0 - np.cos(ths)) / ths ** 2)
    x, y, z = rv[..., 0], rv[..., 1], rv[..., 2]
    K = np.zeros(rv.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2] = -z, y
    K[..., 1, 0], K[..., 1, 2] = z, -x
    K[..., 2, 0], K[..., 2, 1] = -y, x
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + a[..., None, None] * K + b[..., None, None] * (K @ K)


def matrix_to_rotvec(R):
    """Rotation vectors (..., 3) in rad from rotation matrices (..., 3, 3)."""
    return Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_rotvec()


def _field(name, value, shape_tail, K=None):
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric")
    if a.ndim != 1 + len(shape_tail) or a.shape[1:] != shape_tail:
        want = "(K,)" if not shape_tail else f"(K, {', '.join(map(str, shape_tail))})"
        raise ValueError(f"{name} must have shape {want}, got {a.shape}")
    if K is not None and a.shape[0] != K:
        raise ValueError(f"{name} must have {K} rows (one per time), got {a.shape[0]}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return a.copy()


class PrescribedMotion:
    """Piecewise-linear prescribed rigid-body motion.

    Parameters
    ----------
    times : (K,) strictly increasing waypoint times, s (K >= 1).
    positions : (K, 3) body-origin positions, m (world frame).
    rotations : (K, 3) rotation vectors, rad (world frame); default zeros.
    """

    def __init__(self, times, positions, rotations=None):
        t = _field("times_s", times, ())
        if t.shape[0] < 1:
            raise ValueError("times_s must contain at least 1 waypoint, got 0")
        if np.any(np.diff(t) <= 0.0):
            i = int(np.nonzero(np.diff(t) <= 0.0)[0][0])
            raise ValueError(f"times_s must be strictly increasing, got "
                             f"t[{i}]={t[i]} >= t[{i + 1}]={t[i + 1]}")
        K = t.shape[0]
        x = _field("positions_m", positions, (3,), K)
        if rotations is None:
            r = np.zeros((K, 3))
        else:
            r = _field("rotations_rad", rotations, (3,), K)
        self.times = t
        self.positions = x
        self.rotations = r
        self._R = rotvec_to_matrix(r)  # (K,3,3)
        dt = np.diff(t)
        self._v = np.diff(x, axis=0) / dt[:, None]  # (K-1,3)
        dphi = np.zeros((K - 1, 3))
        for k in range(K - 1):
            a, b = r[k], r[k + 1]
            na, nb = np.linalg.norm(a), np.linalg.norm(b)
            if np.linalg.norm(np.cross(a, b)) <= 1e-12 * max(na * nb, 1e-300) \
                    or na == 0.0 or nb == 0.0:
                dphi[k] = b - a
            else:
                dphi[k] = matrix_to_rotvec(self._R[k + 1] @ self._R[k].T)
        self._dphi = dphi
        self._omega = dphi / dt[:, None]

    # ------------------------------------------------------------------
    @property
    def n_waypoints(self):
        return self.times.shape[0]

    @property
    def t_start(self):
        return float(self.times[0])

    @property
    def t_end(self):
        return float(self.times[-1])

    def _segments(self, ts):
        """Segment index per time (-1 before start, K-1 at/after end)."""
        return np.searchsorted(self.times, ts, side="right") - 1

    def poses(self, ts):
        """Vectorised pose and velocity for times ``ts`` (n,) in s.

        Returns ``R (n,3,3), x (n,3) m, v (n,3) m/s, omega (n,3) rad/s``.
        """
        ts = np.atleast_1d(np.asarray(ts, dtype=np.float64))
        if ts.ndim != 1:
            raise ValueError(f"ts must be 1-D, got shape {ts.shape}")
        if not np.all(np.isfinite(ts)):
            raise ValueError("ts must be finite")
        K = self.n_waypoints
        n = ts.shape[0]
        seg = self._segments(ts)
        inside = (seg >= 0) & (seg < K - 1)
        R = np.empty((n, 3, 3))
        x = np.empty((n, 3))
        v = np.zeros((n, 3))
        om = np.zeros((n, 3))
        before = seg < 0
        after = seg >= K - 1
        R[before] = self._R[0]
        x[before] = self.positions[0]
        R[after] = self._R[-1]
        x[after] = self.positions[-1]
        if np.any(inside):
            k = seg[inside]
            tau = ts[inside] - self.times[k]
            x[inside] = self.positions[k] + tau[:, None] * self._v[k]
            R[inside] = rotvec_to_matrix(tau[:, None] * self._omega[k]) @ self._R[k]
            v[inside] = self._v[k]
            om[inside] = self._omega[k]
        return R, x, v, om

    def pose(self, t):
        """Pose at time t (s): ``(R (3,3), x (3,) m)``."""
        R, x, _, _ = self.poses([t])
        return R[0], x[0]

    def velocity(self, t):
        """Velocities at time t (s): ``(v (3,) m/s, omega (3,) rad/s world)``."""
        _, _, v, om = self.poses([t])
        return v[0], om[0]

    # ------------------------------------------------------------------
    def to_dict(self):
        """JSON-ready dict with unit-suffixed keys."""
        return {"times_s": self.times.tolist(),
                "positions_m": self.positions.tolist(),
                "rotations_rad": self.rotations.tolist()}

    @classmethod
    def from_dict(cls, d):
        """Build from ``{'times_s', 'positions_m', 'rotations_rad'?}``."""
        if not isinstance(d, dict):
            raise ValueError(f"motion must be a dict, got {type(d).__name__}")
        allowed = {"times_s", "positions_m", "rotations_rad"}
        extra = set(d) - allowed
        if extra:
            raise ValueError(f"unknown motion field(s) {sorted(extra)}; allowed "
                             f"{sorted(allowed)}")
        for key in ("times_s", "positions_m"):
            if key not in d:
                raise ValueError(f"motion field {key} is required")
        return cls(d["times_s"], d["positions_m"], d.get("rotations_rad"))

    @classmethod
    def static(cls, position=(0.0, 0.0, 0.0), rotation=(0.0, 0.0, 0.0)):
        """A body that never moves."""
        return cls([0.0], [position], [rotation])

    def __repr__(self):
        return (f"PrescribedMotion(K={self.n_waypoints}, "
                f"t=[{self.t_start:g}, {self.t_end:g}] s)")

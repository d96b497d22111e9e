"""Rigid tools: primitives moved by a prescribed motion, their poses per step and their records.

Loads are the force on the tool (N) and the torque about its reference point (N m), in the world
frame.
"""
from __future__ import annotations

import numpy as np

from dem.engine.kinematics import PrescribedMotion


class Tool:
    """A rigid tool: primitives in its body frame, moved by a :class:`PrescribedMotion`.

    The body frame's origin is the tool's reference point; loads are reported as the force on
    the tool (N) and the torque about the reference point (N m), world frame.
    """

    def __init__(self, name: str, motion: PrescribedMotion, index: int):
        self.name = name
        self.motion = motion
        self.index = index
        self.primitives: list[int] = []
        self.bound_radius = 0.0


def tool_displacements(tools, tool_ref, R, x) -> np.ndarray:
    """Largest displacement (m) of any tool point per step, relative to the poses ``tool_ref``
    of the last rebuild; ``R`` (steps, tools, 3, 3) and ``x`` (steps, tools, 3) are the poses."""
    out = np.zeros(R.shape[0])
    for tool in tools:
        R0, x0 = tool_ref[tool.index]
        rel = np.einsum("nij,kj->nik", R[:, tool.index], R0)
        cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
        d = np.linalg.norm(x[:, tool.index] - x0, axis=1) + np.arccos(cos) * tool.bound_radius
        out = np.maximum(out, d)
    return out


def tool_arrays(tools, tool_ref, dt: float, t0: float, nsteps: int):
    """Tool poses (R, x) at the ends of the next ``nsteps`` steps of ``dt`` (s) from ``t0``,
    velocities (v m/s, w rad/s) at their mid-points, and :func:`tool_displacements`."""
    nt = len(tools)
    R = np.zeros((nsteps, nt, 3, 3))
    x = np.zeros((nsteps, nt, 3))
    v = np.zeros((nsteps, nt, 3))
    w = np.zeros((nsteps, nt, 3))
    ts = t0 + dt * np.arange(1, nsteps + 1)
    for tool in tools:
        Rt, xt, _, _ = tool.motion.poses(ts)
        _, _, vt, wt = tool.motion.poses(ts - 0.5 * dt)
        R[:, tool.index], x[:, tool.index] = Rt, xt
        v[:, tool.index], w[:, tool.index] = vt, wt
    return R, x, v, w, tool_displacements(tools, tool_ref, R, x)


def tool_record(tools, t: float, last, total, steps: int) -> dict:
    """The time-series columns of the tools at time ``t`` (s): reference position (m), the
    last step's force (N) and torque (N m), and their means over the ``steps`` steps since the
    previous record (``total`` holds their sums)."""
    row = {}
    for tool in tools:
        _, x = tool.motion.pose(t)
        mean = total[tool.index] / max(steps, 1)
        for a, ax in enumerate("xyz"):
            row[f"{tool.name}_x{ax}_m"] = x[a]
            row[f"{tool.name}_F{ax}_N"] = last[tool.index][a]
            row[f"{tool.name}_T{ax}_Nm"] = last[tool.index][3 + a]
            row[f"{tool.name}_F{ax}_mean_N"] = mean[a]
            row[f"{tool.name}_T{ax}_mean_Nm"] = mean[3 + a]
    return row

"""Measured anchor runs: read, validate and check them against the test spec.

A measured run is a CSV with the columns ``t_s, x_m, z_m, holding_N, perpendicular_N`` (time from
the start of the motion, tool reference point in the test's frame, forces of the soil on the tool
with ``dem anchor``'s signs); extra columns are ignored. Every problem that would make a fit
meaningless raises :class:`GapInputError` with one line naming the file and the problem: a missing
column, a NaN, unsorted or repeated times, forces with the wrong sign convention, a tool path that
is not the test spec's motion, a run that stops before the retraction ends.
"""
from __future__ import annotations

import math
import os

import numpy as np
import pandas as pd

from calib.errors import MeasurementError
from calib.gap.features import phase_of

COLUMNS = ("t_s", "x_m", "z_m", "holding_N", "perpendicular_N")


class GapInputError(MeasurementError):
    """Bad input to the gap diagnosis (one-line message; the CLI exits with code 2)."""


def phase_bounds(cfg) -> tuple:
    """Phase end times (s) of an :class:`dem.trials.anchor.AnchorConfig`: insertion, drag,
    retraction, hold; they do not depend on the bed's surface height."""
    stroke = cfg.clearance_m + cfg.depth_m
    t1 = stroke / cfg.insert_speed_m_s
    t2 = t1 + cfg.drag_m / cfg.drag_speed_m_s
    t3 = t2 + stroke / cfg.retract_speed_m_s
    return (t1, t2, t3, t3 + max(cfg.hold_s, 1e-6))


def planned_path(cfg, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x, z - z_start) of the reference point (m) at times ``t`` (s) for ``cfg``."""
    t1, t2, t3, _ = phase_bounds(cfg)
    stroke = cfg.clearance_m + cfg.depth_m
    x0 = cfg.start_x_m
    x = np.interp(t, [0, t1, t2, t3], [x0, x0, x0 + cfg.drag_m, x0 + cfg.drag_m])
    dz = np.interp(t, [0, t1, t2, t3], [0.0, -stroke, -stroke, 0.0])
    return x, dz


def read_run(path: str) -> pd.DataFrame:
    """One measured CSV, validated for columns, numbers and time stamps."""
    name = os.path.basename(path)
    if not os.path.isfile(path):
        raise GapInputError(f"--measured {path!r} does not exist or is not a file")
    try:
        frame = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise GapInputError(f"--measured {name}: not a readable CSV ({str(exc).splitlines()[0]})") from None
    missing = [c for c in COLUMNS if c not in frame.columns]
    if missing:
        raise GapInputError(f"--measured {name}: missing column(s) {', '.join(missing)} (has "
                            f"{', '.join(map(str, frame.columns[:8]))}; needs {', '.join(COLUMNS)})")
    frame = frame[list(COLUMNS)].copy()
    for c in COLUMNS:
        frame[c] = pd.to_numeric(frame[c], errors="coerce")
        bad = np.flatnonzero(~np.isfinite(frame[c].to_numpy(float)))
        if bad.size:
            raise GapInputError(f"--measured {name}: column {c} has {bad.size} NaN or non-numeric "
                                f"value(s), first at data row {bad[0] + 1}")
    if len(frame) < 20:
        raise GapInputError(f"--measured {name}: {len(frame)} rows; at least 20 are needed")
    dt = np.diff(frame.t_s.to_numpy(float))
    if (dt == 0).any():
        k = int(np.flatnonzero(dt == 0)[0])
        raise GapInputError(f"--measured {name}: duplicated time stamp t_s = {frame.t_s.iloc[k]:g} s "
                            f"(data rows {k + 1} and {k + 2})")
    if (dt < 0).any():
        k = int(np.flatnonzero(dt < 0)[0])
        raise GapInputError(f"--measured {name}: time stamps are not sorted (t_s falls from "
                            f"{frame.t_s.iloc[k]:g} to {frame.t_s.iloc[k + 1]:g} s at data row {k + 2})")
    return frame


def check_run(frame: pd.DataFrame, cfg, name: str) -> list[str]:
    """Check a run against the motion ``cfg``; GapInputError for a path that is not the test's
    or forces of the wrong sign; returns warnings (strings) for milder problems."""
    warnings = []
    t = frame.t_s.to_numpy(float)
    bounds = phase_bounds(cfg)
    if t[0] > 0.05 * bounds[0] or t[-1] < bounds[2] * 0.97:
        raise GapInputError(f"--measured {name}: covers t = {t[0]:.3g}-{t[-1]:.3g} s, the test's motion "
                            f"runs 0-{bounds[2]:.3g} s (insertion, drag, retraction); t_s must start "
                            f"at the start of the motion")
    x_plan, dz_plan = planned_path(cfg, t)
    x_err = np.abs(frame.x_m.to_numpy(float) - x_plan)
    dz = frame.z_m.to_numpy(float) - float(frame.z_m.iloc[0])
    z_err = np.abs(dz - dz_plan)
    tol = max(0.005, 0.05 * cfg.drag_m)
    for err, axis in ((x_err, "x_m"), (z_err, "z_m")):
        if err.max() > tol:
            k = int(np.argmax(err))
            raise GapInputError(f"--measured {name}: the tool path does not match the test spec's "
                                f"motion ({axis} is {err[k] * 1000:.1f} mm off at t = {t[k]:.3f} s; "
                                f"tolerance {tol * 1000:.1f} mm)")
    ph = phase_of(t, bounds)
    hold = frame.holding_N.to_numpy(float)
    perp = frame.perpendicular_N.to_numpy(float)
    drag_mean = float(hold[ph == "drag"].mean())
    ins = perp[ph == "insertion"]
    if drag_mean < 0 and abs(drag_mean) > 0.2 * float(np.abs(hold).max()):
        raise GapInputError(f"--measured {name}: the mean holding force while dragging is "
                            f"{drag_mean:.3g} N; holding_N must be > 0 when the soil resists the "
                            f"drag (dem anchor's sign convention): flip its sign")
    if ins.size and ins.max() < 0.5 * abs(ins.min()):
        raise GapInputError(f"--measured {name}: the perpendicular force while inserting is mostly "
                            f"negative (min {ins.min():.3g} N, max {ins.max():.3g} N); perpendicular_N "
                            f"must be > 0 when the soil pushes the tool up: flip its sign")
    rate = 1.0 / float(np.median(np.diff(t)))
    if rate < 50:
        warnings.append(f"{name}: sampled at {rate:.0f} Hz; peaks are compared after a 10 ms mean "
                        f"and are blunted below ~100 Hz")
    return warnings


def load_measured(paths: list[str], cfg) -> tuple[list[pd.DataFrame], list[str]]:
    """Read and check every measured repeat of one test; (frames, warnings)."""
    if not paths:
        raise GapInputError("--measured needs at least one CSV file")
    frames, warnings = [], []
    for p in paths:
        frame = read_run(p)
        warnings += check_run(frame, cfg, os.path.basename(p))
        frames.append(frame)
    return frames, warnings


def read_surface(path: str, test) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A measured height map after the pass: ``.npy`` (nx, ny) of surface heights above the
    floor (m) on a regular grid over the whole bin (cell centres), or ``.csv`` with columns
    ``x_m, y_m, z_m`` (points in the test's frame, binned onto a 5 mm grid). (map, x, y)."""
    L, W = test.bin["length"], test.bin["width"]
    if not os.path.isfile(path):
        raise GapInputError(f"--surface {path!r} does not exist")
    if path.endswith(".npy"):
        try:
            hm = np.load(path, allow_pickle=False)
        except ValueError as exc:
            raise GapInputError(f"--surface {path!r}: not a numpy array ({exc})") from None
        if hm.ndim != 2 or min(hm.shape) < 2:
            raise GapInputError(f"--surface {path!r}: must be a 2-D height map (nx, ny), got shape {hm.shape}")
        nx, ny = hm.shape
    elif path.endswith(".csv"):
        pts = pd.read_csv(path)
        if not {"x_m", "y_m", "z_m"} <= set(pts.columns):
            raise GapInputError(f"--surface {path!r}: needs columns x_m, y_m, z_m")
        nx, ny = max(2, int(round(L / 0.005))), max(2, int(round(W / 0.005)))
        ix = np.clip(((pts.x_m + 0.5 * L) / L * nx).astype(int), 0, nx - 1)
        iy = np.clip(((pts.y_m + 0.5 * W) / W * ny).astype(int), 0, ny - 1)
        s = np.zeros((nx, ny))
        c = np.zeros((nx, ny))
        np.add.at(s, (ix, iy), pts.z_m.to_numpy(float))
        np.add.at(c, (ix, iy), 1)
        with np.errstate(invalid="ignore"):
            hm = s / c
    else:
        raise GapInputError(f"--surface {path!r}: must end in .npy or .csv")
    if not np.isfinite(hm).any() or math.isclose(float(np.nanmax(hm)), 0.0) and float(np.nanmin(hm)) == 0:
        raise GapInputError(f"--surface {path!r}: holds no finite height")
    x = -0.5 * L + (np.arange(nx) + 0.5) * L / nx
    y = -0.5 * W + (np.arange(ny) + 0.5) * W / ny
    return hm, x, y

"""Files: atomic writes, ParaView snapshots (legacy VTK), ``.npz`` snapshots, checkpoints.

Every file is first written next to its destination under a temporary name, flushed to disk and
then renamed over the destination (``os.replace`` is atomic on POSIX), so an interrupted run never
leaves a half-written file and never destroys the previous complete one.

Checkpoints hold the whole simulation (particles, contact and wall histories, bonds, tools,
records, random generator state) as a versioned pickle: load only checkpoints you wrote.
"""
from __future__ import annotations

import os
import pickle
import tempfile
from contextlib import contextmanager

import numpy as np

CHECKPOINT_FORMAT = "dem-checkpoint-3"  #: bump when the saved state changes (2: rolling_model, 3: fixed)


@contextmanager
def atomic_open(path: str, mode: str = "wb"):
    """Open a temporary file beside ``path``; on success it replaces ``path`` atomically."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, mode) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)  # mkstemp makes 0600 files: give the usual 0666 & ~umask
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_text(path: str, text: str) -> None:
    with atomic_open(path, "w") as fh:
        fh.write(text)


def write_csv(path: str, frame) -> None:
    """Write a pandas DataFrame as CSV atomically."""
    with atomic_open(path, "w") as fh:
        frame.to_csv(fh, index=False)


def write_vtk(path: str, sim) -> None:
    """Particles as a legacy binary VTK polydata file (ParaView: open, apply Glyph by radius)."""
    n = sim.n_particles

    def be(a, dtype):
        return np.ascontiguousarray(a, dtype=dtype).byteswap().tobytes() if np.little_endian else \
            np.ascontiguousarray(a, dtype=dtype).tobytes()

    with atomic_open(path, "wb") as fh:
        fh.write(b"# vtk DataFile Version 3.0\n")
        fh.write(f"dem particles t={sim.time:.9g} s\n".encode())
        fh.write(b"BINARY\nDATASET POLYDATA\n")
        fh.write(f"POINTS {n} double\n".encode())
        fh.write(be(sim.pos, ">f8") + b"\n")
        fh.write(f"VERTICES {n} {2 * n}\n".encode())
        conn = np.column_stack([np.ones(n, dtype=np.int32), np.arange(n, dtype=np.int32)])
        fh.write(be(conn, ">i4") + b"\n")
        fh.write(f"POINT_DATA {n}\n".encode())
        for name, arr in (("radius_m", sim.rad), ("id", sim.ids.astype(np.float64)),
                          ("material", sim.mat.astype(np.float64))):
            fh.write(f"SCALARS {name} double 1\nLOOKUP_TABLE default\n".encode())
            fh.write(be(arr, ">f8") + b"\n")
        for name, arr in (("velocity_m_s", sim.vel), ("omega_rad_s", sim.omg)):
            fh.write(f"VECTORS {name} double\n".encode())
            fh.write(be(arr, ">f8") + b"\n")


def write_snapshot_npz(path: str, sim) -> None:
    """Particle snapshot (ids, positions m, velocities m/s, spins rad/s, radii m, material)."""
    with atomic_open(path, "wb") as fh:
        np.savez(fh, t_s=sim.time, ids=sim.ids, pos_m=sim.pos, vel_m_s=sim.vel,
                 omega_rad_s=sim.omg, radius_m=sim.rad, mass_kg=sim.mass, material=sim.mat)


_TRANSIENT = ("pair_out", "pair_active", "cand_out", "disp2", "jstart", "jslot", "jlist",
              "pair_blocks", "gather_blocks", "_pair_hist_buffers",
              "_pair_search_buffers")


def save_checkpoint(path: str, sim) -> None:
    """Save everything needed to continue the run bitwise-identically."""
    state = {k: v for k, v in sim.__dict__.items() if k not in _TRANSIENT}
    with atomic_open(path, "wb") as fh:
        pickle.dump({"format": CHECKPOINT_FORMAT, "state": state}, fh,
                    protocol=pickle.HIGHEST_PROTOCOL)


def load_checkpoint(path: str):
    """Load a checkpoint written by :func:`save_checkpoint` and return the Simulation."""
    from .simulation import Simulation
    if not os.path.exists(path):
        raise ValueError(f"checkpoint file {path!r} does not exist")
    with open(path, "rb") as fh:
        try:
            blob = pickle.load(fh)
        except Exception as exc:  # corrupt or foreign file
            raise ValueError(f"{path!r} is not a dem checkpoint ({exc.__class__.__name__})") from None
    if not isinstance(blob, dict) or not str(blob.get("format", "")).startswith("dem-checkpoint"):
        raise ValueError(f"{path!r} is not a {CHECKPOINT_FORMAT} file")
    if blob["format"] != CHECKPOINT_FORMAT:
        raise ValueError(f"{path!r} was written by another engine version ({blob['format']}, this "
                         f"one reads {CHECKPOINT_FORMAT}): delete it and run again")
    sim = Simulation.__new__(Simulation)
    sim.__dict__.update(blob["state"])
    if hasattr(sim, "pair_i"):
        sim.derive_list_arrays()
    return sim

"""Particle snapshots: ParaView (legacy binary VTK) and ``.npz`` (SI units in the array names)."""
from __future__ import annotations

import numpy as np

from dem.util.files import atomic_open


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

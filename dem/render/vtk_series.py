"""A ParaView time series of a run: particles and walls (tools included) as VTK XML files, and a
``.pvd`` collection that ParaView opens as one animation (LIGGGHTS' ``dump custom/vtk`` with
``dump mesh/vtk``).

Every ``every_s`` simulated seconds :class:`VtkSeries` writes ``particles_NNNNN.vtu`` (one vertex
per particle; point data ``radius_m``, ``velocity_m_s``, ``omega_rad_s``, ``force_N``,
``material``, ``id``, ``bonds``: intact bonds per particle) and ``walls_NNNNN.vtu`` (the walls'
surfaces as triangles, infinite planes as squares spanning the domain; cell data ``primitive``,
``tool``: the owning tool's index or -1), then rewrites ``series.pvd``. Arrays are raw binary,
base64-encoded inline (VTK's ``format="binary"``, UInt64 header). Every file is written
atomically, so an interrupted run leaves a readable series of the frames written so far.

Frames are taken at the run's records (every ``record_every`` steps), at the record nearest to
each multiple of ``every_s`` after the first frame: with ``every_s`` a multiple of the record
interval, consecutive frames are ``every_s`` apart within a step or so; a shorter ``every_s``
gives a frame at every record.
"""
from __future__ import annotations

import base64
import os

import numpy as np

from dem.engine import geometry as geo
from dem.render.walls import box_triangles, cylinder_triangles
from dem.util.files import write_text

__all__ = ["VtkSeries", "chain", "particle_arrays", "series_for", "wall_mesh", "write_vtu"]


def chain(*callbacks):
    """One ``Simulation.run`` callback calling each of ``callbacks`` (None ones skipped) in turn;
    it stops the run when any of them asks to."""
    live = [c for c in callbacks if c is not None]
    if len(live) <= 1:
        return live[0] if live else None

    def call(sim) -> bool:
        stop = False
        for c in live:
            stop = bool(c(sim)) or stop
        return stop
    return call

_VTK_VERTEX, _VTK_TRIANGLE = 1, 5
_TYPES = {np.dtype(np.float64): "Float64", np.dtype(np.int64): "Int64", np.dtype(np.uint8): "UInt8"}


def _data_array(name: str, values: np.ndarray) -> str:
    a = np.ascontiguousarray(values)
    comps = 1 if a.ndim == 1 else a.shape[1]
    raw = a.astype(a.dtype.newbyteorder("<"), copy=False).tobytes()
    blob = base64.b64encode(np.uint64(len(raw)).tobytes() + raw).decode("ascii")
    return (f'<DataArray type="{_TYPES[a.dtype]}" Name="{name}" NumberOfComponents="{comps}" '
            f'format="binary">{blob}</DataArray>')


def write_vtu(path: str, points: np.ndarray, cells: np.ndarray, cell_type: int,
              point_data: dict | None = None, cell_data: dict | None = None) -> None:
    """An unstructured grid of ``points`` (n, 3) m and ``cells`` (m, k) point indices, all of
    VTK type ``cell_type``, with point and cell arrays (float64, int64 or uint8)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    cells = np.asarray(cells, dtype=np.int64).reshape(len(cells), -1) if len(cells) else \
        np.zeros((0, 1), dtype=np.int64)
    k = cells.shape[1]
    parts = ['<?xml version="1.0"?>',
             '<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" header_type="UInt64">',
             "<UnstructuredGrid>",
             f'<Piece NumberOfPoints="{len(points)}" NumberOfCells="{len(cells)}">',
             "<Points>", _data_array("Points", points), "</Points>", "<Cells>",
             _data_array("connectivity", cells.ravel()),
             _data_array("offsets", k * np.arange(1, len(cells) + 1, dtype=np.int64)),
             _data_array("types", np.full(len(cells), cell_type, dtype=np.uint8)), "</Cells>"]
    for tag, data in (("PointData", point_data), ("CellData", cell_data)):
        parts.append(f"<{tag}>")
        for name, values in (data or {}).items():
            parts.append(_data_array(name, np.asarray(values)))
        parts.append(f"</{tag}>")
    parts += ["</Piece>", "</UnstructuredGrid>", "</VTKFile>", ""]
    write_text(path, "\n".join(parts))


def particle_arrays(sim) -> dict:
    """The point data of the particles file (SI units in the names)."""
    bonds = np.zeros(sim.n_particles, dtype=np.int64)
    if getattr(sim, "has_bonds", False) and sim.bond_state.size:
        intact = sim.bond_state == 1
        np.add.at(bonds, sim.pair_i[intact], 1)
        np.add.at(bonds, sim.pair_j[intact], 1)
    force = getattr(sim, "force", None)
    return {"radius_m": sim.rad, "velocity_m_s": sim.vel, "omega_rad_s": sim.omg,
            "force_N": np.zeros_like(sim.pos) if force is None or force.shape != sim.pos.shape else force,
            "material": sim.mat.astype(np.int64), "id": sim.ids.astype(np.int64), "bonds": bonds}


def _plane_square(row, lo, hi) -> np.ndarray:
    """Two triangles (2, 3, 3) m: a square in the plane ``row`` centred on the domain centre's
    projection, as wide as the domain's diagonal."""
    p, n = row[0:3], row[3:6] / np.linalg.norm(row[3:6])
    centre = 0.5 * (lo + hi)
    c = centre - np.dot(centre - p, n) * n
    e1 = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    h = 0.5 * float(np.linalg.norm(hi - lo))
    q = [c + h * (sa * e1 + sb * e2) for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    return np.array([[q[0], q[1], q[2]], [q[0], q[2], q[3]]])


def wall_mesh(sim):
    """``(triangles (m, 3, 3) m, primitive index (m,), tool index (m,), -1 = static)`` of the
    simulation's active walls at its current time."""
    walls = sim.walls
    tris, prim, tool = [], [], []
    lo, hi = np.asarray(sim.domain_lo, float), np.asarray(sim.domain_hi, float)
    for k in range(len(walls)):
        if walls.active[k] == 0:
            continue
        t, row = int(walls.ptypes[k]), walls.world[k]
        if t == geo.TRIANGLE:
            tk = row[0:9].reshape(1, 3, 3)
        elif t == geo.BOX:
            tk = box_triangles(row)
        elif t == geo.CYLINDER:
            tk = cylinder_triangles(row)
        elif t == geo.PLANE:
            tk = _plane_square(row, lo, hi)
        else:
            continue
        tris.append(tk)
        prim.append(np.full(len(tk), k, dtype=np.int64))
        tool.append(np.full(len(tk), int(walls.owner[k]), dtype=np.int64))
    if not tris:
        return np.zeros((0, 3, 3)), np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(tris), np.concatenate(prim), np.concatenate(tool)


def series_for(folder: str, every_s: float | None) -> "VtkSeries | None":
    """The series a trial writes into ``folder`` every ``every_s`` simulated s; None (nothing
    written, nothing created) when ``every_s`` is None."""
    return None if every_s is None else VtkSeries(folder, every_s)


class VtkSeries:
    """A callback for ``Simulation.run``: writes a frame into ``folder`` every ``every_s`` s
    (simulated). The first call continues the series it finds in ``folder`` with its frames
    before that call's time (a run resumed from a checkpoint goes on numbering; a fresh run
    starting at t = 0 starts a new series); :meth:`keep_frames` chooses explicitly."""

    def __init__(self, folder: str, every_s: float):
        if not (every_s > 0.0 and np.isfinite(every_s)):
            raise ValueError(f"vtk_every_s must be > 0 s, got {every_s!r}")
        self.folder = folder
        self.every_s = float(every_s)
        self.times: list[float] = []
        self._next_due = None
        self._started = False
        os.makedirs(folder, exist_ok=True)

    def keep_frames(self, until_s: float, inclusive: bool = True) -> None:
        """Continue the series in ``folder`` with its frames at times up to ``until_s`` (s;
        before it when not ``inclusive``); later frames (of an interrupted run) are deleted.
        ``until_s = -inf`` starts a new series."""
        path = os.path.join(self.folder, "series.pvd")
        times = []
        if os.path.exists(path):
            import xml.etree.ElementTree as ET

            try:
                sets = ET.parse(path).getroot().find("Collection").findall("DataSet")
                times = sorted({float(d.get("timestep")) for d in sets})
            except (ET.ParseError, AttributeError, TypeError, ValueError):
                times = []
        if until_s == -np.inf:
            times = []
        eps = 1e-9 * (self.every_s + (abs(until_s) if np.isfinite(until_s) else 0.0))
        self.times = [x for x in times if (x <= until_s + eps if inclusive else x < until_s - eps)]
        self._next_due = self.times[-1] + self.every_s if self.times else None
        self._started = True
        self._prune()
        if os.path.exists(path):
            self._write_collection()

    def _prune(self) -> None:
        """Delete the frame files numbered past the kept frames."""
        n = len(self.times)
        for name in os.listdir(self.folder):
            stem, ext = os.path.splitext(name)
            kind, _, num = stem.partition("_")
            if ext == ".vtu" and kind in ("particles", "walls") and num.isdigit() and int(num) >= n:
                os.unlink(os.path.join(self.folder, name))

    def __call__(self, sim) -> bool:
        t = float(sim.time)
        if not self._started:
            self.keep_frames(t, inclusive=False)
        # the record nearest to each due time: half a record interval early is on time
        tol = max(0.5 * float(getattr(sim, "dt", 0.0)) * int(getattr(sim, "record_every", 0)),
                  1e-9 * self.every_s)
        if self._next_due is None or t >= self._next_due - tol:
            if self._next_due is None:
                self._next_due = t
            while self._next_due <= t + tol:
                self._next_due += self.every_s
            self.write(sim)
        return False

    def finish(self, sim) -> None:
        """The final state as the last frame: a new one, or the last one rewritten when it is
        at this time already (e.g. the state after a last change such as a rim cut)."""
        if self.times and abs(self.times[-1] - float(sim.time)) <= 1e-9 * self.every_s:
            self.times.pop()
        self.write(sim)

    def write(self, sim) -> None:
        """One frame now: the particles, the walls, and the updated collection."""
        i = len(self.times)
        n = sim.n_particles
        write_vtu(os.path.join(self.folder, f"particles_{i:05d}.vtu"), sim.pos,
                  np.arange(n, dtype=np.int64).reshape(n, 1), _VTK_VERTEX, point_data=particle_arrays(sim))
        tris, prim, tool = wall_mesh(sim)
        write_vtu(os.path.join(self.folder, f"walls_{i:05d}.vtu"), tris.reshape(-1, 3),
                  np.arange(3 * len(tris), dtype=np.int64).reshape(-1, 3), _VTK_TRIANGLE,
                  cell_data={"primitive": prim, "tool": tool})
        self.times.append(float(sim.time))
        self._write_collection()

    def _write_collection(self) -> None:
        rows = []
        for i, t in enumerate(self.times):
            for part, name in ((0, "particles"), (1, "walls")):
                rows.append(f'<DataSet timestep="{float(t)!r}" group="" part="{part}" '
                            f'file="{name}_{i:05d}.vtu"/>')
        write_text(os.path.join(self.folder, "series.pvd"),
                   '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
                   "<Collection>\n" + "\n".join(rows) + "\n</Collection>\n</VTKFile>\n")

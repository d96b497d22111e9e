"""File formats: material cards (:mod:`dem.io.card`), tool specs (:mod:`dem.io.tool_spec`),
particle snapshots (:mod:`dem.io.snapshots`), checkpoints (:mod:`dem.io.checkpoint`); the atomic
writers of :mod:`dem.util.files` are re-exported here, where users imported them before."""
from dem.io.checkpoint import load_checkpoint, save_checkpoint
from dem.io.snapshots import write_snapshot_npz, write_vtk
from dem.util.files import atomic_open, write_csv, write_text

__all__ = ["load_checkpoint", "save_checkpoint", "write_snapshot_npz", "write_vtk",
           "atomic_open", "write_csv", "write_text"]

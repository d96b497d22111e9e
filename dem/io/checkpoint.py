"""Checkpoints as functions (the same as ``Simulation.save_checkpoint`` / ``load_checkpoint``)."""
from __future__ import annotations

from dem.engine.simulation import Simulation


def save_checkpoint(path: str, sim: Simulation) -> None:
    """Write a checkpoint of ``sim`` (atomic) from which :func:`load_checkpoint` continues bitwise."""
    sim.save_checkpoint(path)


def load_checkpoint(path: str) -> Simulation:
    """The simulation stored at ``path`` by :func:`save_checkpoint`, ready to ``run`` on."""
    return Simulation.load_checkpoint(path)

"""Checkpoint files: a simulation's state as a versioned pickle, written atomically.

The simulation says what its state is (:meth:`dem.engine.simulation.Simulation.state`); this
module only stores and checks it. Load only checkpoints you wrote (pickle runs code).
"""
from __future__ import annotations

import os
import pickle

from dem.util.files import atomic_open

CHECKPOINT_FORMAT = "dem-checkpoint-5"  #: bump when the saved state changes (2: rolling_model, 3: fixed, 4: layered modules, 5: caps column)


def write_checkpoint(path: str, state: dict) -> None:
    """Store ``state`` (a dict of the simulation's fields) at ``path`` atomically."""
    with atomic_open(path, "wb") as fh:
        pickle.dump({"format": CHECKPOINT_FORMAT, "state": state}, fh,
                    protocol=pickle.HIGHEST_PROTOCOL)


def read_checkpoint(path: str) -> dict:
    """The state stored by :func:`write_checkpoint`; ValueError naming the file if it is not one."""
    if not os.path.exists(path):
        raise ValueError(f"checkpoint file {path!r} does not exist")
    with open(path, "rb") as fh:
        try:
            blob = pickle.load(fh)
        except (ModuleNotFoundError, AttributeError):   # classes of an older module layout
            raise ValueError(f"{path!r} was written by an older version of the engine (another "
                             f"module layout): delete it and run again") from None
        except Exception as exc:  # corrupt or foreign file
            raise ValueError(f"{path!r} is not a dem checkpoint ({exc.__class__.__name__})") from None
    if not isinstance(blob, dict) or not str(blob.get("format", "")).startswith("dem-checkpoint"):
        raise ValueError(f"{path!r} is not a {CHECKPOINT_FORMAT} file")
    if blob["format"] != CHECKPOINT_FORMAT:
        raise ValueError(f"{path!r} was written by another engine version ({blob['format']}, this "
                         f"one reads {CHECKPOINT_FORMAT}): delete it and run again")
    return blob["state"]

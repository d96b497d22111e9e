"""Atomic file writes: nothing half-written, never a finished file lost.

Every file is first written next to its destination under a temporary name, flushed to disk and
then renamed over the destination (``os.replace`` is atomic on POSIX), so an interrupted run never
leaves a half-written file and never destroys the previous complete one.
"""
from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager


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


def write_bytes(path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)


def write_json(path: str, obj, indent: int = 2) -> None:
    """Write ``obj`` as JSON (UTF-8, trailing newline) atomically."""
    write_text(path, json.dumps(obj, indent=indent) + "\n")

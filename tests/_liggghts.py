"""Running LIGGGHTS 3.8 (Debian's ``liggghts``) from the tests that compare with it.

Where ``CI`` is set (``.ci/run`` sets it and installs the package) a missing binary FAILS the
test; elsewhere the test is skipped. Inputs are the templates in ``tests/liggghts/``, filled with
``-var NAME value``.
"""
from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pytest

TEMPLATES = os.path.join(os.path.dirname(__file__), "liggghts")


def liggghts_binary() -> str:
    exe = os.environ.get("LIGGGHTS", "liggghts")
    path = shutil.which(exe)
    if path is None:
        msg = f"LIGGGHTS ({exe!r}) not found; apt-get install liggghts"
        if os.environ.get("CI"):
            pytest.fail(msg + " (CI is set: this comparison must run)")
        pytest.skip(msg)
    return path


def run_liggghts(template: str, workdir, timeout_s: float = 300.0, **variables) -> str:
    """Run ``tests/liggghts/<template>`` in ``workdir`` with ``-var`` values; returns stdout."""
    cmd = [liggghts_binary(), "-in", os.path.join(TEMPLATES, template), "-log", "log.liggghts"]
    for name, value in variables.items():
        cmd += ["-var", name, value if isinstance(value, str) else repr(float(value))]
    proc = subprocess.run(cmd, cwd=str(workdir), capture_output=True, text=True,
                          timeout=timeout_s, env={**os.environ, "OMP_NUM_THREADS": "1"})
    if proc.returncode != 0 or "ERROR" in proc.stdout:
        raise RuntimeError(f"liggghts failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-2000:]}")
    return proc.stdout


def read_dump(path) -> tuple[list[str], np.ndarray]:
    """The last snapshot of a LAMMPS custom dump: (column names, rows as float64)."""
    with open(path) as fh:
        lines = fh.read().splitlines()
    start = max(k for k, line in enumerate(lines) if line.startswith("ITEM: ATOMS"))
    cols = lines[start].split()[2:]
    rows = [[float(v) for v in line.split()] for line in lines[start + 1:] if line.strip()]
    return cols, np.array(rows, dtype=np.float64).reshape(-1, len(cols))

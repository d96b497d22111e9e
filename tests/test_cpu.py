"""dem.util.cpu: the thread count from the machine's load."""
import subprocess
import sys
import time

import os

import numba
import pytest

from dem.util import cpu


def test_idle_threads_is_within_one_and_the_limit():
    n = cpu.idle_threads()
    assert 1 <= n <= numba.config.NUMBA_NUM_THREADS
    assert cpu.idle_threads(limit=1) == 1


def test_a_busy_neighbour_takes_a_core():
    others = cpu.runnable_others()
    if others is None:
        pytest.skip("no /proc/loadavg on this platform")
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        time.sleep(0.3)
        assert cpu.runnable_others() >= 2
        assert cpu.idle_threads(limit=64) <= max(1, len(os.sched_getaffinity(0)) - 2)
    finally:
        for p in busy:
            p.kill()
            p.wait()

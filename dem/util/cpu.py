"""How many engine threads a run can use without oversubscribing the machine.

Why: the OpenMP threading layer makes each parallel region end in a barrier whose threads spin
while they wait. When other processes hold the cores, a descheduled thread stalls the others at
every barrier: on the 2-core development machine, a 384-particle hopper trial with 2 threads ran
0.03 simulated s in 0.21 s idle but in 2-4 s beside three busy processes (1.1 s on one thread),
and once took 60 s (2026-12-12). The engine's results are bitwise the same for any thread count,
so choosing the count from the machine's load changes the speed only, never the result.
"""
from __future__ import annotations

import os
import time

import numba

__all__ = ["runnable_others", "idle_threads"]


def runnable_others(samples: int = 5, interval_s: float = 0.01) -> int | None:
    """Runnable tasks on the machine besides the calling thread: the median of ``samples`` reads
    of /proc/loadavg (field 4, 'running/total'), ``interval_s`` apart; None where unavailable."""
    counts = []
    for k in range(samples):
        try:
            with open("/proc/loadavg") as f:
                running = int(f.read().split()[3].split("/")[0])
        except (OSError, ValueError, IndexError):
            return None
        counts.append(running - 1)  # the reading thread itself is running
        if k + 1 < samples:
            time.sleep(interval_s)
    counts.sort()
    return max(counts[len(counts) // 2], 0)


def idle_threads(limit: int | None = None) -> int:
    """Engine threads to use now: the cores not taken by other runnable tasks, at least 1 and at
    most ``limit`` (default ``numba.config.NUMBA_NUM_THREADS``)."""
    limit = int(limit) if limit else int(numba.config.NUMBA_NUM_THREADS)
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count() or 1
    others = runnable_others()
    if others is None:
        return max(1, limit)
    return max(1, min(limit, cores - others))

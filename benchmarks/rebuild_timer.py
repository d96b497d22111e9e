"""Time a simulation's neighbour-list rebuilds apart from its steps (for the benchmark scripts).

    spent = time_rebuilds(sim)      # from now on every sim._rebuild is timed
    sim.run(steps=N)
    spent.seconds, spent.count      # time in rebuilds (s), how many
    spent.stop()                    # the simulation's own rebuild again
"""
from __future__ import annotations

import time


class RebuildTimer:
    """Wraps ``sim._rebuild``; ``seconds`` (s) and ``count`` accumulate over the calls."""

    def __init__(self, sim):
        self.sim = sim
        self.seconds = 0.0
        self.count = 0
        self._rebuild = sim._rebuild
        sim._rebuild = self._timed

    def _timed(self, *args, **kw):
        t = time.perf_counter()
        self._rebuild(*args, **kw)
        self.seconds += time.perf_counter() - t
        self.count += 1

    def stop(self) -> None:
        self.sim._rebuild = self._rebuild


def time_rebuilds(sim) -> RebuildTimer:
    return RebuildTimer(sim)

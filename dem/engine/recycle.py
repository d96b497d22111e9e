"""Reused memory for the arrays that every neighbour-list rebuild makes anew.

A fresh large numpy array costs a page fault per 4 KiB page the first time it is written, and
the memory allocator hands big blocks back to the system when they are freed, so every rebuild
paid these faults again. On the settled 100k bed (2 threads, 2026-12-13) writing the 21.7 MB of
carried contact histories into a new array took 29 ms; into memory written before, 3.6 ms, out
of a whole rebuild of about 60 ms. :class:`Recycled` keeps two buffers per array and hands out
the one the current array does not use, so the new list is built while the old one is read.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

#: a grown buffer gets this many times the rows asked for (plus MIN_ROWS), so that a list that
#: grows slowly does not reallocate at every rebuild
GROWTH = 1.05
MIN_ROWS = 1024


@njit(cache=True, parallel=True)
def zero_rows(a):
    """a[...] = 0 for a 2-D float64 array, rows shared among the threads."""
    for r in prange(a.shape[0]):
        for k in range(a.shape[1]):
            a[r, k] = 0.0


class Recycled:
    """Two alternating buffers of ``(rows, *trailing)`` elements of ``dtype``.

    :meth:`take` returns a view of ``rows`` rows of the buffer that does not hold ``keep``
    (the array being replaced, still read while its successor is filled). A view stays valid
    until the second call of :meth:`take` after it."""

    def __init__(self, trailing=(), dtype=np.float64):
        self.trailing = tuple(trailing)
        self.dtype = np.dtype(dtype)
        self._bases = [None, None]

    def take(self, rows: int, keep=None) -> np.ndarray:
        rows = int(rows)
        slot = 0
        first = self._bases[0]
        if first is not None and keep is not None and np.may_share_memory(first, keep):
            slot = 1
        base = self._bases[slot]
        if base is None or base.shape[0] < rows:
            base = np.empty((int(GROWTH * rows) + MIN_ROWS, *self.trailing), dtype=self.dtype)
            self._bases[slot] = base
        return base[:rows]

    def buffers(self) -> list:
        """The buffers allocated so far (for memory accounting)."""
        return [b for b in self._bases if b is not None]

"""The digest the bit-exact guards pin: sha256 of dtypes, shapes and bytes, 16 hex digits."""
from __future__ import annotations

import hashlib

import numpy as np


def array_digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]

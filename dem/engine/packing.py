"""Initial particle placement without overlaps (seeded, deterministic).

``lattice_positions`` fills a box with a simple cubic lattice whose spacing is the largest
diameter times ``(1 + gap)``, jitters each site by a fraction of the free space (so no two
spheres overlap whatever their radii below the largest), shuffles the sites with the seeded
generator and returns the first ``n``. It raises if the box cannot hold ``n`` spheres.
"""
from __future__ import annotations

import numpy as np


def lattice_positions(n: int, box_lo, box_hi, r_max: float, rng: np.random.Generator,
                      gap: float = 0.05, jitter: float = 0.5, bottom_first: bool = True
                      ) -> np.ndarray:
    """``n`` sphere centres (m) in the box [box_lo, box_hi] for radii <= ``r_max`` (m).

    ``bottom_first``: take the lowest lattice layers first (a dense block); otherwise spread the
    particles at random over the whole box (like LIGGGHTS ``insert/pack``)."""
    lo = np.asarray(box_lo, dtype=float) + r_max
    hi = np.asarray(box_hi, dtype=float) - r_max
    spacing = 2.0 * r_max * (1.0 + gap)
    counts = np.floor((hi - lo) / spacing).astype(int) + 1
    if np.any(hi < lo) or int(np.prod(counts)) < n:
        capacity = int(np.prod(np.maximum(counts, 0))) if np.all(hi >= lo) else 0
        raise ValueError(f"the insertion box holds at most {capacity} spheres of radius "
                         f"{r_max:g} m, asked for n = {n}")
    axes = [lo[a] + spacing * np.arange(counts[a]) for a in range(3)]
    gz, gy, gx = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    sites = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])  # z-major: bottom layers first
    if bottom_first:
        # keep the lowest sites first (fill from the bottom) but shuffle within each layer
        layer = np.round((sites[:, 2] - lo[2]) / spacing).astype(int)
        sites = sites[np.lexsort((rng.random(len(sites)), layer))]
    else:
        sites = sites[rng.permutation(len(sites))]
    sites = sites[:n].copy()
    free = 0.5 * (spacing - 2.0 * r_max) * jitter
    sites += rng.uniform(-free, free, size=sites.shape)
    return sites

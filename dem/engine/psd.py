"""Particle-size distributions (radii in metres), sampled with a seeded ``numpy.random.Generator``.

Three forms are offered:

* ``UniformRadius(r_min, r_max)``: radius uniform in [r_min, r_max] (number-weighted).
* ``LogNormalRadius(median, sigma, r_min, r_max)``: ln r normal with median ``median`` (m) and
  standard deviation ``sigma`` (dimensionless, of ln r), truncated to [r_min, r_max] by rejection.
* ``TabulatedMassFraction(radii, cumulative_mass_fraction)``: a sieve curve; the cumulative
  *mass* fraction passing each radius. Sampling converts mass to number weight (mass ~ r^3) within
  each bin, treating radius as log-uniform inside the bin, so the sampled mass distribution follows
  the table.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dem.util.errors import require_nonnegative, require_positive


@dataclass(frozen=True)
class UniformRadius:
    r_min: float
    r_max: float

    def __post_init__(self):
        require_positive("r_min", self.r_min, "m")
        require_positive("r_max", self.r_max, "m")
        if self.r_max < self.r_min:
            raise ValueError(f"r_max must be >= r_min ({self.r_min} m), got {self.r_max}")

    @property
    def largest(self) -> float:
        return float(self.r_max)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(self.r_min, self.r_max, size=int(n))


@dataclass(frozen=True)
class LogNormalRadius:
    median: float
    sigma: float
    r_min: float
    r_max: float

    def __post_init__(self):
        require_positive("median", self.median, "m")
        require_nonnegative("sigma", self.sigma)
        require_positive("r_min", self.r_min, "m")
        require_positive("r_max", self.r_max, "m")
        if not (self.r_min <= self.median <= self.r_max):
            raise ValueError(f"median must be in [r_min, r_max] = [{self.r_min}, {self.r_max}] m, got {self.median}")

    @property
    def largest(self) -> float:
        return float(self.r_max)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        out = np.empty(int(n))
        filled = 0
        while filled < n:
            draw = np.exp(rng.normal(np.log(self.median), self.sigma, size=max(16, 2 * (n - filled))))
            draw = draw[(draw >= self.r_min) & (draw <= self.r_max)]
            take = min(len(draw), n - filled)
            out[filled:filled + take] = draw[:take]
            filled += take
        return out


@dataclass(frozen=True)
class TabulatedMassFraction:
    radii: tuple
    cumulative_mass_fraction: tuple

    def __post_init__(self):
        r = np.asarray(self.radii, dtype=float)
        c = np.asarray(self.cumulative_mass_fraction, dtype=float)
        if r.ndim != 1 or r.shape != c.shape or len(r) < 2:
            raise ValueError("radii and cumulative_mass_fraction must be 1-D of equal length >= 2")
        if not np.all(np.isfinite(r)) or np.any(r <= 0) or np.any(np.diff(r) <= 0):
            raise ValueError("radii must be finite, > 0 m and strictly increasing")
        if np.any(np.diff(c) < 0) or abs(c[0]) > 1e-12 or abs(c[-1] - 1.0) > 1e-9:
            raise ValueError("cumulative_mass_fraction must rise monotonically from 0 to 1")

    @property
    def largest(self) -> float:
        return float(self.radii[-1])

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        r = np.asarray(self.radii, dtype=float)
        c = np.asarray(self.cumulative_mass_fraction, dtype=float)
        mass_in_bin = np.diff(c)
        lo, hi = r[:-1], r[1:]
        # log-uniform radius inside a bin: mean r^3 = (hi^3 - lo^3) / (3 ln(hi/lo))
        mean_r3 = (hi**3 - lo**3) / (3.0 * np.log(hi / lo))
        number_weight = mass_in_bin / mean_r3
        number_weight /= number_weight.sum()
        bins = rng.choice(len(lo), size=int(n), p=number_weight)
        u = rng.uniform(size=int(n))
        return lo[bins] * (hi[bins] / lo[bins]) ** u

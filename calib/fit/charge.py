"""The weighed charge: a mean discharge rate target, and a check that it fits the film.

With the mass the user weighed into the hopper (``calib fit --charge-mass-kg M``, kg) and the
film's discharge duration ``T`` (s, first change to last change of the picture), the film's
*mean discharge rate* is ``M / T`` (kg/s).  Unlike the duration, that rate does not depend on
how much was charged, so it compares with a simulated trial whose charge differs from the
user's (every scale of the seed's rig does): the trial's mean rate is its charge over its own
discharge duration, defined as the film's (:func:`calib.fit.trial.sim_discharge_duration`).

A charge that contradicts the film is refused: ``M / T`` must lie within
:data:`PLAUSIBLE_FACTOR` of what Beverloo's law lets the outlet pass,
``W = C rho_b sqrt(g) (D - k d)^2.5`` (D the outlet's side, d the mean grain diameter of the
card), over ``C`` 0.5-0.7, ``k`` 1-2 and a bulk density 0.55-0.64 of the grain density
(Beverloo et al. 1961; Nedderman 1992, ch. 10; the engine's own orifice study
`studies/beverloo/` measured inside that band).  The factor allows for the seed's converging
hopper (Rose and Tanaka's factor, about 1.4 for its 60 deg faces) and for a mean rate below the
steady one (the start and the tail of the discharge).
"""
from __future__ import annotations

import math

import numpy as np

from calib.errors import MeasurementError

__all__ = ["beverloo_range_kg_s", "check_charge", "PLAUSIBLE_FACTOR"]

PLAUSIBLE_FACTOR = 3.0  #: the film's mean rate may be this many times above or below Beverloo's band
_G = 9.81


def _mean_diameter_and_density(card) -> tuple[float, float]:
    """Mean grain diameter (m) and grain density (kg/m3) of the card's classes (equal shares)."""
    rng = np.random.default_rng(0)
    radii = np.concatenate([np.asarray(c.radius.sample(2000, rng), float) for c in card.classes])
    return 2.0 * float(radii.mean()), float(np.mean([c.density for c in card.classes]))


def beverloo_range_kg_s(card, opening_m: float) -> tuple[float, float]:
    """(low, high) steady rate (kg/s) through a square outlet of side ``opening_m`` (m)."""
    d, rho = _mean_diameter_and_density(card)
    lo_gap, hi_gap = max(opening_m - 2.0 * d, 0.0), max(opening_m - 1.0 * d, 0.0)
    low = 0.5 * 0.55 * rho * math.sqrt(_G) * lo_gap ** 2.5
    high = 0.7 * 0.64 * rho * math.sqrt(_G) * hi_gap ** 2.5
    return low, high


def check_charge(charge_kg: float, discharge_s: float | None, card, opening_m: float) -> float:
    """The film's mean rate ``charge_kg / discharge_s`` (kg/s), or :class:`MeasurementError`
    naming ``--charge-mass-kg`` when it is not a mass, when the film gives no duration, or when
    the rate contradicts what the outlet can pass."""
    if not (isinstance(charge_kg, (int, float)) and math.isfinite(charge_kg) and charge_kg > 0):
        raise MeasurementError(f"--charge-mass-kg must be > 0 kg, got {charge_kg!r}")
    if discharge_s is None:
        raise MeasurementError("--charge-mass-kg needs the discharge duration: a video with a real clock, or "
                               "--target discharge_s=SECONDS")
    rate = charge_kg / discharge_s
    low, high = beverloo_range_kg_s(card, opening_m)
    if not low / PLAUSIBLE_FACTOR <= rate <= high * PLAUSIBLE_FACTOR:
        raise MeasurementError(
            f"--charge-mass-kg {charge_kg:g} kg over the film's {discharge_s:.3g} s discharge is {rate:.3g} kg/s, "
            f"outside {low / PLAUSIBLE_FACTOR:.3g}-{high * PLAUSIBLE_FACTOR:.3g} kg/s (Beverloo's "
            f"{low:.3g}-{high:.3g} kg/s for a {opening_m * 100:g} cm outlet, x 1/{PLAUSIBLE_FACTOR:g}-"
            f"{PLAUSIBLE_FACTOR:g}): check the mass (kg) and the opening")
    return rate

"""``reforming_cohesion``: SJKR cohesion that acts again whenever grains touch, after bonds break.

Magnitude: the cohesion energy density k (J/m3) added to the card's
``contact.cohesion_energy_density_J_per_m3`` (LIGGGHTS' ``cohesion sjkr``: F = k A, A the area of
the two spheres' intersection circle). Design magnitudes depend on the card: with linear springs
kn the attraction 2 pi R* k delta competes with the spring kn delta, so the designs are 10 % and
25 % of kn / (2 pi R*) at the median grain (a pair collapses near 100 %); with Hertz contacts
1e4 and 3e4 J/m3 (the range of the LIGGGHTS cohesive hopper study).
"""
import math

from calib.gap.effects.base import Effect, edit_card


def _ceiling(card) -> float:
    """kn / (2 pi R*) (J/m3) for a pair of the median radius of the card's first class (linear);
    1e5 J/m3 for Hertz cards."""
    c = card["contact"]
    if c["model"] != "linear":
        return 1e5
    r = card["classes"][0]["radius"]
    radius = r.get("median_m") or 0.5 * (r.get("r_min_m", 1e-3) + r.get("r_max_m", 1e-3))
    return c["kn_N_per_m"] / (2 * math.pi * 0.5 * radius)


def _apply(setup, m):
    c = setup.card["contact"]
    return setup.replace(card=edit_card(setup.card, "contact", cohesion_energy_density_J_per_m3=
                                        c["cohesion_energy_density_J_per_m3"] + m))


def _design(card):
    if card["contact"]["model"] != "linear":
        return (1e4, 3e4)
    top = _ceiling(card)
    return (float(f"{0.10 * top:.2g}"), float(f"{0.25 * top:.2g}"))


EFFECT = Effect("reforming_cohesion", "J/m3", __doc__.split("\n\n")[0].split(": ", 1)[1],
                0.0, _apply, _design, lambda card: (0.0, 1.2 * _design(card)[1]))

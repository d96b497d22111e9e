"""``packing_density``: bed compaction before the test (a tamped or vibrated bin is denser).

Magnitude: the fraction by which the particle-particle friction is lowered while the bed
settles (0 = the card's friction; 0.8 = a fifth of it), the friction restored for the test: less
friction while settling packs the grains denser, as tapping a real bin does. The bed's solid
fraction reached is reported with the run (``solid_fraction``).
"""
from calib.gap.effects.base import Effect


def _apply(setup, m):
    mu = setup.card["contact"]["friction"]
    return setup.replace(fill_contact={**setup.fill_contact, "friction": mu * (1.0 - m)})


EFFECT = Effect("packing_density", "-", __doc__.split("\n\n")[0].split(": ", 1)[1],
                0.0, _apply, lambda card: (0.5, 0.9), lambda card: (0.0, 0.95),
                changes_hopper=False, needs_fill=True)

"""``rolling_resistance``: grain shape. Angular grains resist rolling; spheres do not.

Magnitude: the rolling friction coefficient mu_r (dimensionless) added to the card's
particle-particle and particle-wall values (the card's ``contact.rolling_friction`` and
``wall.rolling_friction``; the engine's constant-torque model, moment <= mu_r R* Fn).
"""
from calib.gap.effects.base import Effect, edit_card


def _apply(setup, m):
    c = setup.card
    card = edit_card(c, "contact", rolling_friction=c["contact"]["rolling_friction"] + m)
    card = edit_card(card, "wall", rolling_friction=c["wall"]["rolling_friction"] + m)
    return setup.replace(card=card)


EFFECT = Effect("rolling_resistance", "-", __doc__.split("\n\n")[0].split(": ", 1)[1],
                0.0, _apply, lambda card: (0.2, 0.5), lambda card: (0.0, 0.6))

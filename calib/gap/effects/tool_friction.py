"""``tool_friction``: friction between the grains and the tool (surface finish, coating).

Magnitude: the friction coefficient added to the card's ``tool.friction`` (dimensionless).
"""
from calib.gap.effects.base import Effect, edit_card


def _apply(setup, m):
    return setup.replace(card=edit_card(setup.card, "tool", friction=setup.card["tool"]["friction"] + m))


EFFECT = Effect("tool_friction", "-", __doc__.split("\n\n")[0].split(": ", 1)[1],
                0.0, _apply, lambda card: (0.2, 0.5), lambda card: (0.0, 0.6), changes_hopper=False)

"""``stiffness``: contact stiffness (a soft DEM card, chosen for a long time step, deforms more).

Magnitude: the factor on the card's normal and shear stiffness (linear: kn, ks; Hertz: every
class's Young's modulus); 1 = the card's. The time step follows (dt ~ 1/sqrt(factor)).
"""
import copy

from calib.gap.effects.base import Effect


def _apply(setup, m):
    card = copy.deepcopy(setup.card)
    c = card["contact"]
    if c["model"] == "linear":
        c["kn_N_per_m"] *= m
        c["ks_N_per_m"] *= m
    else:
        for cls in card["classes"]:
            cls["youngs_Pa"] *= m
    return setup.replace(card=card)


EFFECT = Effect("stiffness", "x", __doc__.split("\n\n")[0].split(": ", 1)[1],
                1.0, _apply, lambda card: (0.4, 2.5), lambda card: (0.3, 3.0), scale="log")

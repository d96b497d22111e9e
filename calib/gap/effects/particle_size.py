"""``particle_size``: resolution (coarse-graining): grains larger or smaller than the card's.

Magnitude: the factor on every radius of every class (1 = the card's); the bed is filled again
to the same depth: layers given by thickness keep it, layers given by count get count/factor^3
particles, so the particle count changes by about 1/factor^3 either way.
"""
import copy

from calib.gap.effects.base import Effect


def _scale_radius(radius: dict, f: float) -> dict:
    out = copy.deepcopy(radius)
    for k in ("r_min_m", "r_max_m", "median_m"):
        if k in out:
            out[k] = out[k] * f
    if "radii_m" in out:
        out["radii_m"] = [r * f for r in out["radii_m"]]
    return out


def _apply(setup, m):
    card = copy.deepcopy(setup.card)
    for c in card["classes"]:
        c["radius"] = _scale_radius(c["radius"], m)
    test = copy.deepcopy(setup.test)
    for layer in test.get("layers") or []:
        if "count" in layer:
            layer["count"] = max(1, int(round(layer["count"] / m ** 3)))
    return setup.replace(card=card, test=test)


EFFECT = Effect("particle_size", "x", __doc__.split("\n\n")[0].split(": ", 1)[1],
                1.0, _apply, lambda card: (0.8, 1.3), lambda card: (0.75, 1.4),
                scale="log", needs_fill=True)

"""``tip_shape``: rounded instead of flat rod tips (the seed's PFC rods have flat caps).

Magnitude: 0 = the test spec's tips, 1 = every flat-capped cylinder of the tool gets round
(hemispherical) caps within the same length. Discrete: only 0 and 1 exist. Does not apply to a
tool without a flat-capped cylinder.
"""
import copy

from calib.gap.effects.base import Effect


def _apply(setup, m):
    if m < 0.5:
        return setup
    test = copy.deepcopy(setup.test)
    for p in test["tool"]["primitives"]:
        if p["type"] == "cylinder" and p.get("caps", "flat") == "flat":
            p["caps"] = "round"
    return setup.replace(test=test)


def _applicable(setup):
    prims = setup.test["tool"]["primitives"]
    if any(p["type"] == "cylinder" and p.get("caps", "flat") == "flat" for p in prims):
        return None
    return "the tool has no flat-capped cylinder"


EFFECT = Effect("tip_shape", "round (1) or flat (0)", __doc__.split("\n\n")[0].split(": ", 1)[1],
                0.0, _apply, lambda card: (1.0,), lambda card: (0.0, 1.0), discrete=True,
                changes_hopper=False, applicable=_applicable)

"""``local_damping``: PFC-style local damping, on by default in PFC3D (0.7) and easy to forget.

Magnitude: the local damping coefficient alpha in [0, 1) applied to every particle during the
anchor run (each force component opposed by alpha |F| against the velocity's sign; 0 = none).
A PFC user's force history carries it; ours does not unless it is asked for.
"""
from calib.gap.effects.base import Effect


def _apply(setup, m):
    return setup.replace(anchor={**setup.anchor, "local_damping": m})


EFFECT = Effect("local_damping", "-", __doc__.split("\n\n")[0].split(": ", 1)[1],
                0.0, _apply, lambda card: (0.3, 0.7), lambda card: (0.0, 0.8), changes_hopper=False)

"""The effect library of the gap diagnosis: one module per effect, each a model extension with
one magnitude (:class:`calib.gap.effects.base.Effect`). Names are stable across runs."""
from calib.gap.effects import (local_damping, packing_density, particle_size, reforming_cohesion,
                               rolling_resistance, stiffness, tip_shape, tool_friction)

LIBRARY = {m.EFFECT.name: m.EFFECT for m in (
    rolling_resistance, reforming_cohesion, packing_density, particle_size, stiffness,
    tool_friction, tip_shape, local_damping)}


def select(names: str | None) -> list:
    """The effects named in a comma-separated list (all when None); ValueError for an unknown name."""
    if not names:
        return list(LIBRARY.values())
    out = []
    for n in (s.strip() for s in names.split(",")):
        if n not in LIBRARY:
            raise ValueError(f"--effects: unknown effect {n!r} (known: {', '.join(LIBRARY)})")
        out.append(LIBRARY[n])
    return out

"""SJKR cohesion against LIGGGHTS 3.8 itself: the same spheres at the same fixed positions, the
force on each from a pair contact and from a plane wall (Hertz, with and without ``cohesion
sjkr``), read from LIGGGHTS' dump at ``run 0`` and from the engine's force pass without a step.
Needs the ``liggghts`` binary (skipped without it, failing where CI is set: tests/_liggghts.py).
"""
from __future__ import annotations

import numpy as np
import pytest

from dem import geometry as geo
from dem.engine.materials import ContactLaw, Material
from dem.engine.simulation import Simulation

from _liggghts import read_dump, run_liggghts

E, NU, RHO, K = 5e6, 0.3, 2500.0, 3e4
Z_PAIR = 0.02   # the pair's height (m), as in in.static_contact
X_WALL = -0.01  # the wall sphere's x (m)


def _liggghts_forces(tmp_path, r1, r2, d, r3, h, cohesion: bool) -> np.ndarray:
    out = "forces.dump"
    run_liggghts("in.static_contact", tmp_path, R1=r1, R2=r2, D=d, R3=r3, H=h, E=E, NU=NU, K=K,
                 COH="cohesion sjkr" if cohesion else "", OUT=out)
    cols, rows = read_dump(tmp_path / out)
    return rows[:, [cols.index(c) for c in ("fx", "fy", "fz")]]


def _engine_forces(r1, r2, d, r3, h, cohesion: bool) -> np.ndarray:
    sim = Simulation((-0.02, -0.02, 0.0), (0.02, 0.02, 0.04), gravity=(0.0, 0.0, 0.0),
                     record_every=1, threads=1)
    s = sim.add_material(Material("s", density=RHO, youngs=E, poisson=NU))
    # LIGGGHTS' wall is of atom type 1: the same elastic material (not rigid)
    w = sim.add_material(Material("w", rigid=True, youngs=E, poisson=NU))
    law = ContactLaw("hertz", restitution=0.5, friction=0.5,
                     cohesion_energy_density=K if cohesion else 0.0)
    sim.set_contact(s, s, law)
    sim.set_contact(s, w, law)
    sim.walls.add(geo.PLANE, geo.plane_row((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)), w)
    target = np.array([[0.0, 0.0, Z_PAIR], [d, 0.0, Z_PAIR], [X_WALL, 0.0, h]])
    # created apart (the engine refuses large initial overlaps), then moved into place
    sim.add_particles(target + [[-0.004, 0, 0], [0.004, 0, 0], [0, 0, 0.004]], [r1, r2, r3], s)
    sim.prepare()
    sim.pos[:] = target[sim.ids]  # rows may be permuted; ids count from 0 in creation order
    sim._rebuild()
    sim._prime_forces(np.array([0.0, 0.0, 0.0, 0.0, (0.5 * sim.skin) ** 2]),
                      np.zeros(1, np.int64))
    order = np.argsort(sim.ids)  # rows in creation order, as LIGGGHTS' ids
    np.testing.assert_array_equal(sim.pos[order], target)
    return sim.force[order].copy()


#: (r1, r2, centre distance, wall sphere radius, its centre height), m: small and large overlaps,
#: equal and unequal radii (the quick hopper's radii are 1.2-2.4 mm)
CASES = {
    "equal-small": (0.0018, 0.0018, 0.0036 - 2e-6, 0.0018, 0.0018 - 2e-6),
    "unequal-small": (0.0012, 0.0024, 0.0036 - 5e-6, 0.0024, 0.0024 - 5e-6),
    "unequal-large": (0.0012, 0.0024, 0.0036 - 4e-4, 0.0012, 0.0012 - 4e-4),
    "equal-large": (0.002, 0.002, 0.004 - 6e-4, 0.002, 0.002 - 8e-4),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_pair_and_wall_forces_match_liggghts(tmp_path, case):
    geom = CASES[case]
    lig = {c: _liggghts_forces(tmp_path, *geom, cohesion=c) for c in (False, True)}
    ours = {c: _engine_forces(*geom, cohesion=c) for c in (False, True)}
    for c in (False, True):
        scale = np.abs(lig[c]).max()
        np.testing.assert_allclose(ours[c], lig[c], rtol=1e-6, atol=1e-9 * scale)
    # the cohesion alone (with minus without): pair on both spheres, wall on the third
    coh_lig = lig[True] - lig[False]
    coh_ours = ours[True] - ours[False]
    for row, axis in ((0, 0), (1, 0), (2, 2)):
        assert abs(coh_lig[row, axis]) > 0.0
        assert coh_ours[row, axis] == pytest.approx(coh_lig[row, axis], rel=1e-6)
    # attraction: sphere 1 is pulled towards +x (towards 2), the wall sphere down
    assert coh_lig[0, 0] > 0 and coh_lig[2, 2] < 0

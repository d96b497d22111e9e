"""Two bookkeeping shortcuts of the kernels leave every result bit unchanged:

* law classes (:func:`dem.engine.materials.law_classes`): materials whose laws are equal are looked
  up as one, so the pair kernel writes a chunk's law row once; materials whose laws differ must
  stay apart;
* spent bonds (:func:`dem.engine.lists.drop_spent_bonds`): once every bond has broken, the bond
  arrays are dropped at the next list rebuild.

Each run is compared with the same run with the shortcut switched off.
"""
from __future__ import annotations

import numpy as np
import pytest

import dem.engine.lists as lists
from dem.engine.materials import ContactLaw, Material, law_classes
from dem.engine.packing import lattice_positions
from dem.engine.simulation import Simulation
from dem.trials.bed import add_bin_walls


def _bed(friction_b: float, bonds: bool = False, steps: int = 1500) -> Simulation:
    """A 300-grain box of three grain materials: 'a' and 'b' (b's friction given) and 'c'
    (friction 0.2), 1 mm and 1.5 mm grains; bonds (linear law) when asked, weak enough to break."""
    sim = Simulation((-0.01, -0.01, 0.0), (0.01, 0.01, 0.04), dt=None, record_every=100, seed=3,
                     threads=1)
    mats = [sim.add_material(Material(n, density=d)) for n, d in (("a", 1000.0), ("b", 2600.0),
                                                                  ("c", 1000.0))]
    wall = sim.add_material(Material("wall", rigid=True))
    frictions = (0.5, friction_b, 0.2)
    strength = 1e-5 if bonds else 0.0
    for x, fx in zip(mats, frictions):
        for y, fy in zip(mats, frictions):
            if y >= x:
                sim.set_contact(x, y, ContactLaw("linear", kn=1e3, ks=1e3, restitution=0.3,
                                                 friction=min(fx, fy), bond_tensile_N=strength,
                                                 bond_shear_N=strength))
        sim.set_contact(x, wall, ContactLaw("linear", kn=1e3, ks=1e3, restitution=0.3, friction=0.4))
    add_bin_walls(sim, 0.02, 0.02, wall)
    x = lattice_positions(300, (-0.01, -0.01, 0.0), (0.01, 0.01, 0.04), 0.0015, sim.rng)
    rad = np.where(np.arange(300) % 2 == 0, 0.001, 0.0015)
    sim.add_particles(x[0::3], rad[0::3], mats[0])
    sim.add_particles(x[1::3], rad[1::3], mats[1])
    sim.add_particles(x[2::3], rad[2::3], mats[2])
    sim.run(steps=steps // 2)
    if bonds:
        assert sim.install_bonds(gap_tolerance=1e-4) > 0
    sim.run(steps=steps - steps // 2)
    return sim


def test_law_classes_merge_equal_laws_only():
    sim = _bed(0.5, steps=2)
    cls = law_classes(sim.table)
    assert cls[0] == 0 and cls[1] == 0          # a and b: the same laws
    assert cls[2] == 2                           # c: another friction
    assert cls[3] == 3                           # the wall
    assert list(law_classes(_bed(0.3, steps=2).table)[:3]) == [0, 1, 2]


@pytest.mark.parametrize("friction_b", [0.5, 0.3])
def test_law_classes_leave_the_bits(monkeypatch, friction_b):
    on = _bed(friction_b)
    monkeypatch.setattr(lists, "law_classes", lambda table: np.arange(table.shape[0]))
    off = _bed(friction_b)
    assert np.array_equal(on.pos, off.pos) and np.array_equal(on.vel, off.vel)
    assert np.array_equal(on.omg, off.omg)


def test_spent_bonds_are_dropped_without_changing_the_bits(monkeypatch):
    on = _bed(0.5, bonds=True, steps=4000)
    monkeypatch.setattr(lists, "drop_spent_bonds", lambda sim: None)
    off = _bed(0.5, bonds=True, steps=4000)
    assert off.has_bonds and off.bonds_intact == 0 and off.bonds_broken > 0   # all broke
    assert not on.has_bonds and on.bond_state.size == 0                     # dropped
    assert on.bonds_broken == off.bonds_broken
    assert on.rebuilds == off.rebuilds
    assert np.array_equal(on.pos, off.pos) and np.array_equal(on.vel, off.vel)
    assert np.array_equal(on.omg, off.omg)

"""Size distributions, initial-overlap refusal, histories across rebuilds, tool torque, STL walls."""
import math

import numpy as np
import pytest

from dem import ContactLaw, Material, PrescribedMotion, Simulation, geometry, psd
from dem.engine.stl import write_stl


# ---------------------------------------------------------------- size distributions
def test_uniform_radius_is_seeded_and_in_range():
    d = psd.UniformRadius(0.001, 0.0025)
    a = d.sample(20000, np.random.default_rng(5))
    b = d.sample(20000, np.random.default_rng(5))
    assert np.array_equal(a, b)
    assert a.min() >= 0.001 and a.max() <= 0.0025
    assert a.mean() == pytest.approx(0.00175, rel=0.01)


def test_lognormal_median_and_truncation():
    d = psd.LogNormalRadius(0.002, 0.3, 0.001, 0.004)
    r = d.sample(40000, np.random.default_rng(1))
    assert r.min() >= 0.001 and r.max() <= 0.004
    assert np.median(r) == pytest.approx(0.002, rel=0.02)


def test_tabulated_mass_fraction_reproduces_the_sieve_curve():
    radii = (0.0005, 0.001, 0.002, 0.004)
    cum = (0.0, 0.2, 0.5, 1.0)
    r = psd.TabulatedMassFraction(radii, cum).sample(200000, np.random.default_rng(2))
    mass = r**3
    for k in range(1, 4):
        passing = mass[r <= radii[k]].sum() / mass.sum()
        assert passing == pytest.approx(cum[k], abs=0.01)


@pytest.mark.parametrize("args", [(-1e-3, 1e-3), (2e-3, 1e-3), (float("nan"), 1e-3)])
def test_bad_uniform_radius(args):
    with pytest.raises(ValueError, match="r_m"):
        psd.UniformRadius(*args)


def test_bad_table():
    with pytest.raises(ValueError, match="cumulative_mass_fraction"):
        psd.TabulatedMassFraction((0.001, 0.002), (0.0, 0.7))


# ---------------------------------------------------------------- initial overlaps
def _sim(**kw):
    sim = Simulation((-0.1, -0.1, -0.1), (0.1, 0.1, 0.1), threads=1, **kw)
    m = sim.add_material(Material("p", density=1000.0))
    w = sim.add_material(Material("w", rigid=True))
    law = ContactLaw("linear", kn=1e4, ks=1e4, restitution=0.5, friction=0.5)
    sim.set_contact(m, m, law)
    sim.set_contact(m, w, law)
    return sim, m, w


def test_initial_overlap_beyond_tolerance_is_refused():
    sim, m, _ = _sim()
    with pytest.raises(ValueError, match=r"initial overlap .* allowed range \[0, 0.05\]"):
        sim.add_particles([[0, 0, 0], [0.0018, 0, 0]], [0.001, 0.001], m)  # 20 % overlap
    sim2, m2, _ = _sim()
    sim2.add_particles([[0, 0, 0], [0.00199, 0, 0]], [0.001, 0.001], m2)  # 1 % is accepted


# ---------------------------------------------------------------- histories across rebuilds
def _incline_with_rebuilds(theta_deg, mu, skin):
    """A sphere on an incline; a far-away tool sweeping fast forces neighbour rebuilds."""
    sim, m, w = _sim(skin=skin, gravity=(0.0, 0.0, -9.81), record_every=50)
    th = math.radians(theta_deg)
    n = np.array([math.sin(th), 0.0, math.cos(th)])
    # rolling resistance mu_r = mu holds the sphere against rolling too (needs mu_r > tan theta)
    sim.set_contact(m, w, ContactLaw("linear", kn=1e4, ks=1e4, restitution=0.3, friction=mu,
                                     rolling_friction=mu))
    sim.walls.add(geometry.PLANE, geometry.plane_row((0, 0, 0), n), w)
    r = 0.002
    mass = 1000 * 4 / 3 * math.pi * r**3
    overlap = mass * 9.81 * math.cos(th) / 1e4
    sim.add_particles([n * (r - overlap)], [r], m)
    sweep = sim.add_tool("sweeper", PrescribedMotion([0.0, 1.0], [[-0.08, 0.08, 0.08], [0.08, 0.08, 0.08]]))
    sim.add_tool_primitive(sweep, geometry.BOX, geometry.box_row((0, 0, 0), (0.002, 0.002, 0.002)), w)
    return sim


def test_wall_spring_history_survives_rebuilds():
    # tan 20 deg = 0.36 < mu = mu_r = 0.5: the sphere must stick (apart from the elastic
    # deflection of the tangential and rolling springs); losing either history at a rebuild
    # would let it creep down each time
    sim = _incline_with_rebuilds(20.0, 0.5, skin=1e-4)
    x0 = sim.pos[0].copy()
    sim.run(duration=0.3)
    assert sim.rebuilds > 50
    slide = np.linalg.norm(sim.pos[0] - x0)
    mass = sim.mass[0]
    elastic = mass * 9.81 * math.sin(math.radians(20.0)) / 1e4 * 3.5  # spring + rolling mode
    assert slide < 2 * elastic, (slide, elastic)
    # control: beyond the friction angle it slides away
    slip = _incline_with_rebuilds(35.0, 0.5, skin=1e-4)
    slip.run(duration=0.1)
    assert np.linalg.norm(slip.pos[0] - x0) > 100 * elastic


def test_bonds_survive_rebuilds():
    sim, m, w = _sim(skin=1e-4, gravity=(0.0, 0.0, 0.0))
    sim.set_contact(m, m, ContactLaw("linear", kn=1e4, ks=1e4, restitution=0.5, friction=0.5,
                                     bond_tensile_N=1.0, bond_shear_N=1.0))
    sim.add_particles([[0, 0, 0.001], [0, 0, -0.001]], [0.001, 0.001], m)
    sweep = sim.add_tool("sweeper", PrescribedMotion([0.0, 1.0], [[-0.08, 0.08, 0.08], [0.08, 0.08, 0.08]]))
    sim.add_tool_primitive(sweep, geometry.BOX, geometry.box_row((0, 0, 0), (0.002, 0.002, 0.002)), w)
    assert sim.install_bonds(0.0) == 1
    sim.run(duration=0.05)
    assert sim.rebuilds > 20
    assert sim.bonds_intact == 1 and sim.bonds_broken == 0


# ---------------------------------------------------------------- tool loads
def test_tool_force_and_torque_of_a_resting_sphere():
    """A sphere resting on a still box tool at lever d: F_tool = -m g z, torque = d x F."""
    sim, m, w = _sim(gravity=(0.0, 0.0, -9.81), record_every=200)
    plate = sim.add_tool("plate", PrescribedMotion([0.0], [[0.0, 0.0, 0.0]]))
    sim.add_tool_primitive(plate, geometry.BOX, geometry.box_row((0, 0, -0.005), (0.03, 0.03, 0.005)), w)
    r, d = 0.002, 0.015
    sim.add_particles([[d, 0.0, r - 1e-6]], [r], m)
    sim.run(duration=0.4)
    row = sim.timeseries().iloc[-1]
    weight = sim.mass[0] * 9.81
    assert row["plate_Fz_mean_N"] == pytest.approx(-weight, rel=1e-3)
    assert row["plate_Ty_mean_Nm"] == pytest.approx(d * weight, rel=1e-3)  # (d,0,0) x (0,0,-W)
    assert abs(row["plate_Fx_mean_N"]) < 1e-6 * weight


# ---------------------------------------------------------------- STL walls
def test_sphere_rests_on_an_stl_box(tmp_path):
    lo, hi = np.array([-0.02, -0.02, -0.01]), np.array([0.02, 0.02, 0.0])
    c = [[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]]
    top = [[*c[0], 0.0], [*c[1], 0.0], [*c[2], 0.0], [*c[3], 0.0]]
    tris = np.array([[top[0], top[1], top[2]], [top[0], top[2], top[3]]])
    path = tmp_path / "top.stl"
    write_stl(str(path), tris)
    sim, m, w = _sim(gravity=(0.0, 0.0, -9.81))
    sim.walls.add_stl(str(path), w)
    r = 0.002
    sim.add_particles([[0.0, 0.0, r]], [r], m)  # on the diagonal shared by the two triangles
    sim.run(duration=0.4)
    assert r - sim.pos[0, 2] == pytest.approx(sim.mass[0] * 9.81 / 1e4, rel=1e-3)


# ---------------------------------------------------------------- pair lists
def test_pair_search_matches_brute_force_and_its_overflow_path():
    """The half pair list is the brute-force set of pairs i < j closer than r_i + r_j + skin,
    each once, rows sorted; the same list when every block's scratch segment is too short
    (the search goes again straight into the list); and a list stays intact through the next
    search (its buffers alternate)."""
    from dem.engine.neighbors import CellGrid, PairSearch, bin_particles

    rng = np.random.default_rng(7)
    lo, hi = np.zeros(3), np.array([0.03, 0.02, 0.025])
    n = 3000
    rad = rng.uniform(0.0005, 0.0015, size=n)
    skin = 0.0004
    grid = CellGrid(lo, hi, 2 * rad.max() + skin)
    pos = rng.uniform(lo, hi, size=(n, 3))
    cell_of, cell_start, order = bin_particles(pos, lo, grid.cell_size, grid.dims)
    p, r, c = pos[order], rad[order], cell_of[order]
    search = PairSearch()
    start, pi, pj = search(p, r, skin, c, cell_start, grid.dims)
    d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
    ii, jj = np.nonzero(np.triu(d < r[:, None] + r[None, :] + skin, k=1))
    assert pj.size > 5 * n  # a dense set: 5.6 pairs per particle (11 partners each)
    assert np.array_equal(pi, ii) and np.array_equal(pj, jj)  # ordered by i, then j
    assert np.array_equal(start, np.searchsorted(ii, np.arange(n + 1)))
    first = (start.copy(), pi.copy(), pj.copy())
    # segments sized for no pairs at all: every block overflows and is searched again
    tight = PairSearch(pairs_per_particle=0.0)
    got = tight(p, r, skin, c, cell_start, grid.dims)
    assert all(np.array_equal(a, b) for a, b in zip(got, first))
    # the next search (other positions) leaves the list it replaces untouched
    q = rng.uniform(lo, hi, size=(n, 3))
    cq, sq, oq = bin_particles(q, lo, grid.cell_size, grid.dims)
    search(q[oq], rad[oq], skin, cq[oq], sq, grid.dims, replaced=(pi, pj))
    assert np.array_equal(pi, first[1]) and np.array_equal(pj, first[2])


def test_recycled_buffers_never_hand_out_the_array_they_replace():
    from dem.engine.recycle import Recycled

    buf = Recycled((6,))
    a = buf.take(100)
    b = buf.take(120, keep=a)
    assert not np.may_share_memory(a, b)
    c = buf.take(90, keep=b)
    assert np.may_share_memory(c, a) and not np.may_share_memory(c, b)  # a's memory again
    d = buf.take(10 ** 5, keep=c)  # grows: a new buffer
    assert d.shape == (10 ** 5, 6) and not np.may_share_memory(d, c)


# ---------------------------------------------------------------- wall candidate lists
def test_wall_candidates_match_brute_force_for_bounded_and_unbounded_planes():
    """The candidate list (every particle within skin of a primitive, gap > -radius) is the
    brute-force set, whether the primitive's box bounds the cell search (a plane normal to an
    axis, a triangle) or not (a tilted plane), for cells numbered in any axis order."""
    from dem.engine.neighbors import CellGrid, bin_particles, cell_strides
    from dem.engine.walls import PrimitiveTable, wall_candidates

    rng = np.random.default_rng(4)
    lo, hi = np.zeros(3), np.array([0.1, 0.08, 0.12])
    n = 4000
    pos = rng.uniform(lo, hi, size=(n, 3))
    rad = rng.uniform(0.001, 0.002, size=n)
    skin = 0.0008
    walls = PrimitiveTable()
    rows = [geometry.plane_row([0, 0, 0.003], [0, 0, 1]),
            geometry.plane_row([0.1, 0, 0], [-1, 0, 0]),
            geometry.plane_row([0, 0.04, 0.06], [0, 0.6, 0.8])]
    for row in rows:
        walls.add(geometry.PLANE, [row], 0)
    walls.add_mesh(np.array([[[0.02, 0.02, 0.05], [0.07, 0.02, 0.05], [0.02, 0.07, 0.09]]]), 0)
    grid = CellGrid(lo, hi, 2 * rad.max() + skin)
    # cells numbered x fastest, and along another axis order (as the engine numbers them)
    for axes in (np.arange(3), np.array([2, 0, 1])):
        order = bin_particles(pos[:, axes].copy(), lo[axes], grid.cell_size[axes],
                              grid.dims[axes])[2]
        p, r = pos[order], rad[order]
        cell_start = bin_particles(p[:, axes].copy(), lo[axes], grid.cell_size[axes],
                                   grid.dims[axes])[1]
        cp, ck = wall_candidates(p, r, skin, walls.ptypes, walls.world, walls.active, lo,
                                 grid.cell_size, grid.dims, cell_strides(grid.dims, axes),
                                 cell_start, np.arange(n))
        got = set(zip(cp.tolist(), ck.tolist()))
        want = set()
        for k in range(len(walls)):
            for i in range(n):
                d = geometry.primitive_distance(int(walls.ptypes[k]), walls.world[k], *p[i])[0]
                if -r[i] < d < r[i] + skin:
                    want.add((i, k))
        assert len(cp) == len(got)  # no couple twice
        assert got == want
    assert all(sum(1 for _, k in want if k == kk) > 20 for kk in range(len(walls)))


# ---------------------------------------------------------------- laws per material pair
def test_each_pair_uses_its_own_material_pairs_law_in_a_mixed_packing():
    """In a packed lattice of two materials whose three laws have other stiffnesses, at rest and
    without gravity, every particle's force is the sum of kn(mi, mj) * overlap along its
    contacts' normals: each pair read its own law, whatever contact came before it in the pair
    kernel's buffers (thousands of contacts, many chunks, the materials in random order)."""
    from dem.engine import kernels

    kn = {(0, 0): 1e4, (0, 1): 3e4, (1, 1): 9e4}
    sim = Simulation((-0.1, -0.1, -0.1), (0.1, 0.1, 0.1), gravity=(0.0, 0.0, 0.0), threads=2)
    a = sim.add_material(Material("a", density=1000.0))
    b = sim.add_material(Material("b", density=1000.0))
    for (x, y), k in kn.items():
        sim.set_contact(x, y, ContactLaw("linear", kn=k, ks=k, restitution=0.5, friction=0.5))
    r, spacing, side = 0.001, 0.00198, 14   # 1 % overlaps
    grid = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)
    pos = grid * spacing - 0.5 * side * spacing
    pos = pos + np.random.default_rng(3).normal(scale=2e-6, size=pos.shape)  # unequal overlaps
    is_b = np.random.default_rng(4).random(len(pos)) < 0.5
    sim.add_particles(pos[~is_b], np.full((~is_b).sum(), r), a)
    sim.add_particles(pos[is_b], np.full(is_b.sum(), r), b)
    sim.prepare()
    sim._prime_forces(np.array([0.0, 0.0, 0.0, 0.0, (0.5 * sim.skin) ** 2]),
                      np.zeros(1, dtype=np.int64))
    i, j = sim.pair_i.astype(np.int64), sim.pair_j.astype(np.int64)
    d = sim.pos[i] - sim.pos[j]
    dist = np.linalg.norm(d, axis=1)
    touch = dist < 2 * r
    assert touch.sum() > 20 * kernels.PAIR_CHUNK  # many chunks (7,644 contacts)
    k = np.array([kn[tuple(sorted((int(p), int(q))))] for p, q in zip(sim.mat[i], sim.mat[j])])
    f = (k * (2 * r - dist) * touch / dist)[:, None] * d
    want = np.zeros_like(sim.pos)
    np.add.at(want, i, f)
    np.add.at(want, j, -f)
    assert len(set(k[touch].tolist())) == 3
    np.testing.assert_allclose(sim.force, want, rtol=0, atol=1e-9 * np.abs(want).max())


def test_law_row_reads_the_law_columns_in_their_documented_order():
    from dem.engine.contact import LAW_COLS, law_row
    from dem.engine.materials import N_COLS

    table = np.random.default_rng(0).random((2, 3, N_COLS))
    assert law_row(table, 1, 2) == tuple(table[1, 2, list(LAW_COLS)])

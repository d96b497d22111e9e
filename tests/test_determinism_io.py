"""Reproducibility (thread count, reruns, checkpoint restart), removal accounting, file output."""
import math
import os

import numba
import numpy as np
import pytest

from conftest import require_service

from dem import ContactLaw, Material, Simulation, SimulationError, geometry, psd
from dem.io.checkpoint import load_checkpoint
from dem.io.snapshots import write_snapshot_npz, write_vtk
from dem.engine.packing import lattice_positions


def build(threads, n=600, seed=3):
    sim = Simulation((-0.02, -0.02, -0.001), (0.02, 0.02, 0.08), record_every=50,
                     threads=threads, seed=1, skin=0.0002)
    m = sim.add_material(Material("p", density=2500, youngs=5e6, poisson=0.3))
    w = sim.add_material(Material("w", rigid=True))
    law = ContactLaw("hertz", restitution=0.3, friction=0.5, rolling_friction=0.1)
    sim.set_contact(m, m, law)
    sim.set_contact(m, w, law)
    sim.walls.add(geometry.PLANE, geometry.plane_row((0, 0, 0), (0, 0, 1)), w)
    sim.walls.add(geometry.CYLINDER, geometry.cylinder_row((0, 0, 0.0), (0, 0, 1), 0.01, 0.004), w)
    rng = np.random.default_rng(seed)
    r = psd.UniformRadius(0.0008, 0.0012).sample(n, rng)
    x = lattice_positions(n, (-0.019, -0.019, 0.012), (0.019, 0.019, 0.08), 0.0012, rng)
    sim.add_particles(x, r, m)
    return sim


def by_id(sim, arr):
    return arr[np.argsort(sim.ids)]


def test_work_blocks_balance_the_cost_and_never_change_a_result(monkeypatch):
    from dem.engine import neighbors
    cost = np.r_[np.full(500, 3.0), np.full(500, 1.0)]  # a bed: busy bottom, light top
    cuts = neighbors.balanced_blocks(cost, 4)
    assert cuts[0] == 0 and cuts[-1] == cost.size and np.all(np.diff(cuts) >= 0)
    shares = np.add.reduceat(cost, cuts[:-1])
    assert np.all(np.abs(shares - cost.sum() / 4) <= cost.max())
    assert cuts[2] < 400  # the even split (500) would give the first two blocks 3/4 of the work
    assert np.array_equal(neighbors.balanced_blocks(np.ones(3), 8), [0, 1, 2, 3])  # <= n blocks
    finals = []
    for blocks in (1, 5, 64):
        monkeypatch.setattr(neighbors, "WORK_BLOCKS", blocks)
        sim = build(2, n=300)
        sim.run(steps=800)
        assert sim.gather_blocks.size == min(blocks, sim.n_particles) + 1
        finals.append((by_id(sim, sim.pos), by_id(sim, sim.omg)))
    for pos, omg in finals[1:]:
        assert np.array_equal(pos, finals[0][0]) and np.array_equal(omg, finals[0][1])


def test_pair_blocks_sum_the_same_forces_in_place_or_through_rows(monkeypatch):
    """One block sums every reaction in place, one block per particle sends every reaction
    through the gather's rows: the forces agree to rounding (a wrong sign or a lost reaction
    would differ by the size of a contact force). A pressed lattice (every particle touches
    its neighbours) with random velocities and spins, so every force and torque term is on."""
    from dem.engine import neighbors
    rng = np.random.default_rng(5)
    sim = Simulation((-0.02, -0.02, -0.02), (0.02, 0.02, 0.02), threads=2, skin=0.0002)
    m = sim.add_material(Material("p", density=2500, youngs=5e6, poisson=0.3))
    sim.set_contact(m, m, ContactLaw("hertz", restitution=0.3, friction=0.5, rolling_friction=0.1))
    g = np.arange(7) * 0.00199
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    sim.add_particles(x, rng.uniform(0.00099, 0.001, len(x)), m,
                      velocities=rng.normal(0, 0.01, (len(x), 3)),
                      omegas=rng.normal(0, 10.0, (len(x), 3)))
    sim.run(steps=1)
    touching = np.linalg.norm(sim.pos[sim.pair_i] - sim.pos[sim.pair_j], axis=1) \
        < sim.rad[sim.pair_i] + sim.rad[sim.pair_j]
    assert touching.sum() > sim.n_particles
    params = np.array([*sim.gravity, sim.local_damping, (0.5 * sim.skin) ** 2])
    results = []
    for blocks in (1, neighbors.PAIR_BLOCKS, sim.n_particles):
        monkeypatch.setattr(neighbors, "PAIR_BLOCKS", blocks)
        sim.derive_list_arrays()
        sim._prime_forces(params, np.zeros(1, dtype=np.int64))
        results.append((sim.force.copy(), sim.torque.copy(), np.mean(sim.jslot >= 0)))
    assert results[0][2] == 0.0 and results[2][2] > 0.9 and 0.0 < results[1][2] < 0.5
    scale = np.abs(results[0][0]).max()
    tscale = np.abs(results[0][1]).max()
    assert scale > 0.0 and tscale > 0.0
    for force, torque, _ in results[1:]:
        assert np.abs(force - results[0][0]).max() < 1e-12 * scale
        assert np.abs(torque - results[0][1]).max() < 1e-12 * tscale


@numba.njit(parallel=True, cache=True)
def _threads_seen(n):
    """How many distinct threads ran the iterations of a parallel loop (at the current mask)."""
    seen = np.zeros(numba.config.NUMBA_NUM_THREADS, np.int64)
    for k in numba.prange(n):
        acc = 0.0
        for q in range(20000):            # long enough that every thread takes a share
            acc += math.sin(k + q)
        seen[numba.get_thread_id()] += 1 if acc < 1e300 else 0
    return int(np.sum(seen > 0))


def test_bitwise_identical_for_1_and_2_threads_and_reruns():
    """1, 2, 1 threads give the same bits. The 2-thread run must really use 2 threads: the
    kernels' thread mask is checked during the run and a parallel loop at that mask must be run
    by 2 distinct threads. Where fewer than 2 are available (NUMBA_NUM_THREADS < 2) the test
    skips, and fails under CI (.ci/run machines have 2 cores; or set NUMBA_NUM_THREADS=2)."""
    if numba.config.NUMBA_NUM_THREADS < 2:
        require_service(f"two-thread determinism: only {numba.config.NUMBA_NUM_THREADS} numba "
                        f"thread available (set NUMBA_NUM_THREADS=2)")
    runs = []
    for threads in (1, 2, 1):
        sim = build(threads)
        masks = []

        def watch(s, masks=masks):
            masks.append((numba.get_num_threads(), _threads_seen(64)))
            return False

        sim.run(steps=2500, callback=watch)
        assert masks and all(m == (threads, threads) for m in masks), (threads, masks[:3])
        assert sim.rebuilds > 3  # the lists were rebuilt and histories carried several times
        runs.append((by_id(sim, sim.pos), by_id(sim, sim.omg), sim.timeseries()))
    for pos, omg, ts in runs[1:]:
        assert np.array_equal(pos, runs[0][0])
        assert np.array_equal(omg, runs[0][1])
        assert ts.equals(runs[0][2])


def test_checkpoint_restart_continues_bitwise(tmp_path):
    sim = build(1)
    sim.run(steps=700)
    path = tmp_path / "state.ckpt"
    sim.save_checkpoint(str(path))
    sim.run(steps=800)
    again = load_checkpoint(str(path))
    again.run(steps=800)
    assert np.array_equal(by_id(sim, sim.pos), by_id(again, again.pos))
    assert np.array_equal(by_id(sim, sim.vel), by_id(again, again.vel))
    assert sim.timeseries().equals(again.timeseries())


def test_bad_checkpoint_is_refused(tmp_path):
    bad = tmp_path / "x.ckpt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a dem checkpoint"):
        load_checkpoint(str(bad))
    with pytest.raises(ValueError, match="does not exist"):
        load_checkpoint(str(tmp_path / "missing.ckpt"))


def test_escaped_particles_are_removed_and_counted():
    sim = Simulation((-0.01, -0.01, -0.01), (0.01, 0.01, 0.01), gravity=(0, 0, 0), threads=1)
    m = sim.add_material(Material("p", density=1000))
    sim.set_contact(m, m, ContactLaw("linear", kn=1e4, ks=1e4))
    sim.add_particles([[0, 0, 0], [0.005, 0, 0]], [0.001, 0.001], m,
                      velocities=[[0, 0, 5.0], [0, 0, 0]])
    total_mass = sim.mass.sum()
    sim.run(duration=0.01)
    assert sim.removed == 1 and sim.n_particles == 1
    assert sim.mass.sum() + sim.removed_mass == pytest.approx(total_mass, rel=1e-15)


def test_nonfinite_state_stops_with_particle_and_step():
    sim = Simulation((-0.01, -0.01, -0.01), (0.01, 0.01, 0.01), gravity=(0, 0, 0), threads=1)
    m = sim.add_material(Material("p", density=1000))
    sim.set_contact(m, m, ContactLaw("linear", kn=1e4, ks=1e4))
    sim.add_particles([[0, 0, 0]], [0.001], m)
    sim.run(steps=3)
    sim.vel[0, 0] = np.nan
    with pytest.raises(SimulationError, match=r"non-finite state at step 3 .*particle id 0"):
        sim.run(steps=5)


def test_vtk_and_npz_snapshots(tmp_path):
    sim = build(1, n=50)
    sim.run(steps=10)
    vtk = tmp_path / "p.vtk"
    write_vtk(str(vtk), sim)
    head = vtk.read_bytes()[:200]
    assert head.startswith(b"# vtk DataFile Version 3.0") and b"POINTS 50 double" in head
    npz = tmp_path / "p.npz"
    write_snapshot_npz(str(npz), sim)
    data = np.load(npz)
    assert np.array_equal(data["pos_m"], sim.pos) and data["ids"].shape == (50,)
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".tmp")]  # atomic: no leftovers


@pytest.mark.skipif("NUMBA_THREADING_LAYER" in os.environ
                    or "NUMBA_THREADING_LAYER_PRIORITY" in os.environ,
                    reason="the user chose a threading layer")
def test_threading_layer_is_not_tbb_by_default():
    """numba 0.68's TBB layer leaked ~10 bytes per particle per step here (docs/engine.md), so
    ``import dem`` makes Numba prefer OpenMP, then workqueue."""
    import numba
    sim = build(2, n=300)
    sim.run(steps=5)
    assert numba.threading_layer() in ("omp", "workqueue")


def test_kernel_cache_follows_every_engine_source(tmp_path, monkeypatch):
    """A change in any dem/*.py (e.g. contact.py, which kernels.py inlines) gives a fresh Numba
    cache folder, so stale machine code is never loaded."""
    import shutil

    import numba

    import dem

    assert numba.config.CACHE_DIR == dem._kernel_cache_dir()
    src = os.path.dirname(dem.__file__)
    copy = tmp_path / "dem"
    copy.mkdir()
    for name in os.listdir(src):
        if name.endswith(".py"):
            shutil.copy(os.path.join(src, name), copy / name)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    before = dem._kernel_cache_dir(str(copy))
    assert before.startswith(str(tmp_path / "cache"))
    assert dem._kernel_cache_dir(str(copy)) == before
    with open(copy / "contact.py", "a") as f:
        f.write("\n# edited\n")
    assert dem._kernel_cache_dir(str(copy)) != before

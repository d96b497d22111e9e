"""The sign of the tool force while moving (issue 25): a vertical rod pushed into a small bed,
dragged along +x and pulled out (dem/trials/anchor.py conventions: holding_N = -F_x on the
tool, positive when the soil resists the drag; perpendicular_N = +F_z, positive when the soil
pushes the tool up). Expected: perpendicular > 0 while inserting (the soil resists downward
motion), holding > 0 while dragging (passive resistance ahead of the rod), perpendicular < 0
while retracting (side friction resists the upward motion)."""
from __future__ import annotations

import numpy as np
import pytest

from dem import ContactLaw, Material, PrescribedMotion, Simulation, geometry as geo

R = 0.002
V = 0.2                       # m/s, every phase
DEPTH = 0.012                 # below the surface
LX, LY, NZ = 0.03, 0.016, 5   # half-lengths of the bin (m), layers


@pytest.fixture(scope="module")
def rod_run():
    return _rod_run()


def _rod_run(drag_m=0.015):
    sim = Simulation((-LX - 0.01, -LY - 0.01, -0.01), (LX + 0.01, LY + 0.01, 0.08),
                     record_every=100, threads=1, local_damping=0.3, seed=1)
    g = sim.add_material(Material("g", density=2000.0))
    steel = sim.add_material(Material("steel", rigid=True))
    law = ContactLaw("linear", kn=1e4, ks=1e4, restitution=0.3, friction=0.5)
    sim.set_contact(g, g, law)
    sim.set_contact(g, steel, law)
    for p, n in (((0, 0, 0), (0, 0, 1)), ((-LX, 0, 0), (1, 0, 0)), ((LX, 0, 0), (-1, 0, 0)),
                 ((0, -LY, 0), (0, 1, 0)), ((0, LY, 0), (0, -1, 0))):
        sim.walls.add(geo.PLANE, geo.plane_row(p, n), steel)
    s = 2.02 * R
    xs = np.arange(-LX + R * 1.01, LX - R, s)
    ys = np.arange(-LY + R * 1.01, LY - R, s)
    zs = R * 1.01 + s * np.arange(NZ)
    x = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(-1, 3)
    x[:, :2] += np.random.default_rng(0).uniform(-0.2 * R, 0.2 * R, (len(x), 2)) * (x[:, 2:3] > 2 * R)
    sim.add_particles(x, np.full(len(x), R), g, check_overlap=False)
    sim.run(duration=0.06)                       # settle, then find the surface
    surface = float(np.quantile(sim.pos[:, 2], 0.98)) + R
    sim.reset_clock()
    # rod: 6.5 mm, flat tip at the tool origin; above the bed -> insert -> drag 15 mm -> retract
    t_settle, x0, z_top = 0.01, -0.012, surface + 0.003
    z_bot = surface - DEPTH
    t1 = t_settle + (z_top - z_bot) / V
    t2 = t1 + drag_m / V
    t3 = t2 + (z_top - z_bot) / V
    times = [0.0, t_settle, t1, t2, t3]
    path = [[x0, 0, z_top], [x0, 0, z_top], [x0, 0, z_bot], [x0 + drag_m, 0, z_bot],
            [x0 + drag_m, 0, z_top]]
    if drag_m == 0.0:
        del times[3], path[3]
    motion = PrescribedMotion(times, path)
    rod = sim.add_tool("rod", motion)
    sim.add_tool_primitive(rod, geo.CYLINDER, geo.cylinder_row((0, 0, 0), (0, 0, 1), 0.04, 0.00325),
                           steel)
    sim.run(duration=t3)
    ts = sim.timeseries()
    ts["holding_N"] = -ts["rod_Fx_mean_N"]
    ts["perpendicular_N"] = ts["rod_Fz_mean_N"]
    phase = np.select([ts.t_s <= t_settle, ts.t_s <= t1, ts.t_s <= t2], ["settle", "insert", "drag"],
                      "retract")
    ts["phase"] = phase
    # samples with the rod well inside the bed (the last 2/3 of insertion; drag after 3 mm;
    # retraction while the tip is deeper than 3 mm)
    ts["tip_depth_m"] = surface - ts["rod_xz_m"]
    return sim, ts, float(sim.mass.sum() * 9.81)


def test_tool_force_signs_insert_and_drag(rod_run):
    """Insert: mean perpendicular > 0, > 0 in 90 % of the samples deeper than 4 mm; drag (after
    3 mm): mean holding > 0, > 0 in 90 % of the samples; each mean at least 5 % of the bed's
    weight (measured: insert 0.76 N, drag 0.18 N, bed weight 0.32 N)."""
    sim, ts, weight = rod_run
    ins = ts[(ts.phase == "insert") & (ts.tip_depth_m > 0.004)]
    drag = ts[(ts.phase == "drag") & (ts.rod_xx_m > -0.012 + 0.003)]
    assert len(ins) >= 5 and len(drag) >= 5
    msg = (f"insert perp {ins.perpendicular_N.mean():.4g} N, drag holding {drag.holding_N.mean():.4g} N, "
           f"weight {weight:.4g} N")
    print(msg)
    assert ins.perpendicular_N.mean() > 0.05 * weight and np.mean(ins.perpendicular_N > 0) > 0.9, msg
    assert drag.holding_N.mean() > 0.05 * weight and np.mean(drag.holding_N > 0) > 0.9, msg
    assert sim.removed == 0


def test_tool_force_sign_retracting():
    """Insert 12 mm, then pull straight out: from 1 to 4 mm into the retraction (the first
    millimetre, where the grains under the tip are still being pushed, left out) the perpendicular force is negative in 80 %
    of the samples and on average, the side friction of the bed at rest: about
    mu K0 (phi rho g) h^2 / 2 x pi d = 0.5 x 0.5 x (0.6 x 2000 x 9.81) x 0.012^2 / 2 x pi x
    0.0065 = 4.3 mN (K0 = 1 - sin 30 deg, Jaky); the mean must exceed a quarter of it (samples
    measured -0.4 to -4.7 mN, mean -1.9 mN). Past that the loosened grains fall away from the rod and the force is ~0."""
    sim, ts, weight = _rod_run(drag_m=0.0)
    ret = ts[(ts.phase == "retract") & (ts.tip_depth_m > DEPTH - 0.004)
             & (ts.tip_depth_m < DEPTH - 0.001)]
    assert len(ret) >= 5
    f_k0 = 0.5 * 0.5 * (0.6 * 2000.0 * 9.81) * DEPTH**2 / 2 * np.pi * 0.0065
    print(f"retract perp mean {ret.perpendicular_N.mean():.4g} N (K0 estimate {f_k0:.3g} N)")
    assert np.mean(ret.perpendicular_N < 0) > 0.8, ret.perpendicular_N.tolist()
    assert ret.perpendicular_N.mean() < -0.25 * f_k0, ret.perpendicular_N.tolist()

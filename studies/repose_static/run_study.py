"""Static angle of repose of the default card's contact law: the lifted-cylinder test (issue 3).

    NUMBA_NUM_THREADS=1 python studies/repose_static/run_study.py --rolling 0 0.1 0.3 0.5
    NUMBA_NUM_THREADS=1 python studies/repose_static/run_study.py --rolling 0.3 --floor rough
    python studies/repose_static/run_study.py --table

Test (the standard lifted-cylinder / "hollow cylinder" heap, as in PFC's rrlinear verification
example and many sphere-DEM calibrations): a column of spheres settled at rest inside a vertical
tube standing on a floor; the tube is lifted slowly (``--lift-speed``, default 0.05 m/s, about
0.2 sqrt(g d): quasi-static drainage, no free fall) and the spheres flow out of its bottom and
form a heap; the run stops when the heap is at rest. The heap's flank angle is
:func:`dem.repose.binned_repose_angle` (side view, highest sphere top per mean-diameter bin,
straight-line fit between 20 and 80 % of the heap height: the hopper trial's measure when these
figures were made; the trial now uses the silhouette method of ``dem.repose``) seen from four azimuths (0, 45, 90, 135 deg); the table gives the mean and spread of those
eight flank angles.

Contact law: the default card's (``dem/cards/seed_table1.json``): linear kn = ks = 1e4 N/m,
restitution 0.3, friction 0.5, rolling resistance ``--rolling`` (elastic-plastic spring,
k_r = ks R*^2, cap mu_r R* Fn), density 1000 kg/m3. Radii: the card's fine class times
``--radius-factor`` (default 2, i.e. 2-5 mm, the hopper's quick scale; 1 = paper scale,
1-2.5 mm). Floor: the particle law (``--floor flat``, a plane), the card's wall law on a plane
(``--floor wall``: friction 0.3, the hopper trial's floor) or a rough floor
(``--floor rough``: a square grid of fixed spheres of the mean radius, centres in the floor
plane, touching, i.e. glued grains as real repose rigs use; static wall primitives, so the
contact uses the wall convention R* = r of the moving sphere). Tube: 24-sided prism of
inscribed radius ``--tube-radius`` (default 5 cm), friction 0.3 (the card's wall friction),
no rolling resistance.

Fill (cached in ``~/.cache/regolith-anchor/repose_static``, one per radius factor, N, floor,
tube and seed): jittered cubic lattice (spacing 2.1 r_max) in the tube, settled under gravity
with the card law at rolling resistance 0 and local damping 0.3 until the kinetic energy drops
below 1e-4 M g d_mean. Each trial then applies its law, switches local damping off
(``--local-damping`` to keep some), re-settles 0.05 s with the tube in place and lifts it.

Rows are appended to ``results.csv`` next to this file; a rerun skips rows already there
(same key), ``--force`` reruns them.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.abspath(os.path.join(HERE, "..", "..")))
sys.path.insert(0, os.path.abspath(os.path.join(HERE, "..")))

from dem import geometry as geo # noqa: E402
from dem.io.card import load_card  # noqa: E402
from dem.trials import common  # noqa: E402
from dem.trials.repose import binned_repose_angle  # noqa: E402
from dem.io.checkpoint import load_checkpoint # noqa: E402
from dem.engine.kinematics import PrescribedMotion  # noqa: E402
from dem.engine.materials import ContactLaw, Material  # noqa: E402
from dem.engine.simulation import Simulation  # noqa: E402
import results_csv  # noqa: E402

RESULTS = os.path.join(HERE, "results.csv")
KEY = ["radius_factor", "particles", "floor", "rolling", "friction", "lift_speed_m_s",
       "local_damping", "seed"]
COLUMNS = KEY + ["repose_mean_deg", "repose_std_deg", "repose_min_deg", "repose_max_deg",
                 "heap_height_m", "heap_height_over_d", "lost", "simulated_s", "stop",
                 "wall_s", "fill_wall_s"]
AZIMUTHS_DEG = (0.0, 45.0, 90.0, 135.0)
TUBE_SIDES = 24
TUBE_FRICTION = 0.3
FILL_VERSION = 1


def cache_dir() -> str:
    return common.cache_dir("repose_static")


def card_values():
    """The default card's particle-particle values and fine-class radii (m)."""
    card = load_card(None)
    c = card.data["contact"]
    fine = card.particle_class("fine")
    return card, c, fine


def particle_law(friction: float, rolling: float) -> ContactLaw:
    _, c, _ = card_values()
    return ContactLaw("linear", kn=c["kn_N_per_m"], ks=c["ks_N_per_m"],
                      restitution=c["restitution"], friction=friction, rolling_friction=rolling)


def floor_law(args, rolling: float) -> ContactLaw:
    """The floor's law: the particle law (``flat``, ``rough``) or the card's wall law
    (``wall``: friction 0.3, rolling resistance = the particles', restitution 0.3)."""
    if args.floor != "wall":
        return particle_law(args.friction, rolling)
    _, c, _ = card_values()
    w = load_card(None).data["wall"]
    return ContactLaw("linear", kn=c["kn_N_per_m"], ks=c["ks_N_per_m"],
                      restitution=w["restitution"], friction=w["friction"],
                      rolling_friction=rolling)


def tube_law() -> ContactLaw:
    _, c, _ = card_values()
    return ContactLaw("linear", kn=c["kn_N_per_m"], ks=c["ks_N_per_m"],
                      restitution=c["restitution"], friction=TUBE_FRICTION)


def tube_triangles(radius: float, height: float, sides: int = TUBE_SIDES) -> np.ndarray:
    """Triangles (2 sides, 3, 3) of a vertical prism whose faces are tangent to a circle of
    ``radius`` (m), from z = 0 to ``height`` (m), in the tool's body frame."""
    half = radius * math.tan(math.pi / sides)
    tris = []
    for k in range(sides):
        a = 2.0 * math.pi * k / sides
        n = np.array([math.cos(a), math.sin(a), 0.0])
        t = np.array([-math.sin(a), math.cos(a), 0.0])
        centre = radius * n + np.array([0.0, 0.0, 0.5 * height])
        tris.extend(geo.rectangle_triangles(centre, half * t, np.array([0.0, 0.0, 0.5 * height])))
    return np.array(tris)


def rough_floor_rows(r_floor: float, extent: float) -> np.ndarray:
    """Capsules of zero length (spheres) of radius ``r_floor`` centred in z = 0 on a touching
    square grid within a disc of radius ``extent`` (m)."""
    s = 2.0 * r_floor
    xs = np.arange(-extent, extent + 1e-12, s)
    gx, gy = np.meshgrid(xs, xs, indexing="ij")
    keep = gx ** 2 + gy ** 2 <= extent ** 2
    return np.array([geo.cylinder_row((x, y, 0.0), (0, 0, 1), 0.0, r_floor, caps="round")
                     for x, y in zip(gx[keep], gy[keep])])


def build(args, radii, sites, domain_half, z_top):
    """Simulation with floor, tube (tool ``tube``, at rest) and particles; returns (sim, ids)."""
    sim = Simulation((-domain_half, -domain_half, -0.01), (domain_half, domain_half, z_top),
                     record_every=200, seed=args.seed, threads=args.threads)
    _, _, fine = card_values()
    grain = sim.add_material(Material("grain", density=fine.density))
    floor = sim.add_material(Material("floor", rigid=True))
    tube = sim.add_material(Material("tube", rigid=True))
    sim.set_contact(grain, grain, particle_law(args.friction, 0.0))
    sim.set_contact(grain, floor, floor_law(args, 0.0))
    sim.set_contact(grain, tube, tube_law())
    sim.walls.add(geo.PLANE, geo.plane_row((0, 0, 0), (0, 0, 1)), floor)
    if args.floor == "rough":
        r_floor = float(np.mean(radii))
        sim.walls.add(geo.CYLINDER, rough_floor_rows(r_floor, 0.8 * domain_half), floor)
    tool = sim.add_tool("tube", PrescribedMotion([0.0], [[0.0, 0.0, 0.0]]))
    sim.add_tool_primitive(tool, geo.TRIANGLE, geo.triangle_rows(tube_triangles(args.tube_radius,
                                                                                z_top - 0.02)),
                           tube, mesh=True)
    sim.add_particles(sites, radii, grain)
    return sim, {"grain": grain, "floor": floor, "tube": tube}


def lattice_in_tube(n: int, tube_radius: float, r_max: float, z0: float, rng) -> np.ndarray:
    """``n`` jittered cubic-lattice sites (spacing 2.1 r_max) inside the tube, lowest first."""
    s = 2.1 * r_max
    lim = tube_radius - 1.1 * r_max
    xs = np.arange(-lim, lim + 1e-12, s)
    per_layer = [(x, y) for x in xs for y in xs if x * x + y * y <= lim * lim]
    layers = int(math.ceil(n / len(per_layer)))
    pts = [(x, y, z0 + r_max + k * s) for k in range(layers) for (x, y) in per_layer]
    p = np.array(pts[:n])
    p += rng.uniform(-0.02 * s, 0.02 * s, p.shape)
    return p


def fill_key(args) -> str:
    blob = json.dumps({"rf": args.radius_factor, "n": args.particles, "floor": args.floor,
                       "tube": args.tube_radius, "seed": args.seed, "friction": args.friction,
                       "v": FILL_VERSION}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def make_fill(args):
    """The settled column (cached checkpoint). Returns (sim, fill wall seconds)."""
    path = os.path.join(cache_dir(), f"fill_{fill_key(args)}.ckpt")
    if os.path.exists(path):
        return load_checkpoint(path), 0.0
    t0 = time.perf_counter()
    _, _, fine = card_values()
    rng = np.random.default_rng(args.seed)
    radii = fine.radius.sample(args.particles, rng) * args.radius_factor
    r_max = fine.radius.largest * args.radius_factor
    z0 = float(np.mean(radii)) if args.floor == "rough" else 0.0
    sites = lattice_in_tube(args.particles, args.tube_radius, r_max, z0, rng)
    z_top = float(sites[:, 2].max()) + 0.05
    sim, _ = build(args, radii, sites, args.domain_half, z_top)
    sim.local_damping = 0.3
    sim.set_time_step(fraction=1.0)
    sim.prepare()
    sim.run(duration=3.0, callback=common.settled_test(sim, 1e-4, 0.2))
    os.makedirs(cache_dir(), exist_ok=True)
    sim.save_checkpoint(path)
    return sim, time.perf_counter() - t0


def heap_angles(sim, floor_z: float) -> dict:
    """Flank angles of the heap from four azimuths (side views)."""
    x, y, z, r = sim.pos[:, 0], sim.pos[:, 1], sim.pos[:, 2], sim.rad
    angles, heights = [], []
    for az in AZIMUTHS_DEG:
        a = math.radians(az)
        xp = x * math.cos(a) + y * math.sin(a)
        res = binned_repose_angle(xp, z, r, floor_z=floor_z)
        angles += [res["left_deg"], res["right_deg"]]
        heights.append(res["height_m"])
    ang = np.array(angles, float)
    ok = ang[np.isfinite(ang)]
    if ok.size == 0:
        return {"mean": float("nan"), "std": float("nan"), "min": float("nan"),
                "max": float("nan"), "height": float(np.max(heights))}
    return {"mean": float(ok.mean()), "std": float(ok.std()), "min": float(ok.min()),
            "max": float(ok.max()), "height": float(np.max(heights))}


def run_trial(args, rolling: float) -> dict:
    t_start = time.perf_counter()
    sim, fill_wall = make_fill(args)
    sim.threads = args.threads
    ids = {m.name: i for i, m in enumerate(sim.materials)}
    law = particle_law(args.friction, rolling)
    sim.set_contact(ids["grain"], ids["grain"], law)
    sim.set_contact(ids["grain"], ids["floor"], floor_law(args, rolling))
    sim.local_damping = float(args.local_damping)
    sim.set_time_step(fraction=0.5)
    sim.prepare()
    sim.reset_clock()
    sim.run(duration=0.05)
    column_top = float(np.max(sim.pos[:, 2] + sim.rad))
    lift = column_top + 0.02
    t0 = sim.time
    t_lift = lift / args.lift_speed
    sim.tools[0].motion = PrescribedMotion([t0, t0 + t_lift], [[0.0, 0.0, 0.0], [0.0, 0.0, lift]])
    floor_z = float(np.mean(sim.rad)) if args.floor == "rough" else 0.0
    mg_d = common.weight_diameter(sim)
    state = {"stop": "max_time"}

    def rest(s):
        if s.time < t0 + t_lift:
            return False
        if common.translational_energy(s) < 1e-4 * mg_d:
            state["stop"] = "rest"
            return True
        return False

    sim.run(duration=t_lift + args.settle_max_s, callback=rest)
    ang = heap_angles(sim, floor_z)
    d_mean = 2.0 * float(np.mean(sim.rad))
    return {"radius_factor": args.radius_factor, "particles": args.particles, "floor": args.floor,
            "rolling": rolling, "friction": args.friction, "lift_speed_m_s": args.lift_speed,
            "local_damping": args.local_damping, "seed": args.seed,
            "repose_mean_deg": ang["mean"], "repose_std_deg": ang["std"],
            "repose_min_deg": ang["min"], "repose_max_deg": ang["max"],
            "heap_height_m": ang["height"], "heap_height_over_d": ang["height"] / d_mean,
            "lost": int(sim.removed), "simulated_s": sim.time, "stop": state["stop"],
            "wall_s": time.perf_counter() - t_start, "fill_wall_s": fill_wall}


def read_rows():
    return results_csv.read_rows(RESULTS)


def row_key(d) -> tuple:
    return tuple(results_csv.format_value(float(d[k])) if k != "floor" else d[k] for k in KEY)


def print_table():
    rows = read_rows()
    print("| radii x | N | floor | mu | mu_r | lift (m/s) | local damping | seed | repose mean +- sd "
          "(deg) | min-max (deg) | heap h (cm) | h/d | lost | stop | wall (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        f = {k: (float(r[k]) if r[k] not in ("", "rest", "max_time", "flat", "wall", "rough")
                 else r[k])
             for k in r}

        def g(k, fmt):
            return fmt.format(f[k]) if isinstance(f[k], float) else (f[k] or "-")
        print(f"| {g('radius_factor', '{:g}')} | {g('particles', '{:.0f}')} | {r['floor']} | "
              f"{g('friction', '{:g}')} | {g('rolling', '{:g}')} | {g('lift_speed_m_s', '{:g}')} | "
              f"{g('local_damping', '{:g}')} | {g('seed', '{:.0f}')} | "
              f"{g('repose_mean_deg', '{:.1f}')} +- {g('repose_std_deg', '{:.1f}')} | "
              f"{g('repose_min_deg', '{:.1f}')}-{g('repose_max_deg', '{:.1f}')} | "
              f"{100 * f['heap_height_m']:.2f} | {g('heap_height_over_d', '{:.1f}')} | "
              f"{g('lost', '{:.0f}')} | {r['stop']} | {g('wall_s', '{:.0f}')} |")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rolling", type=float, nargs="+", default=[0.0, 0.1, 0.3, 0.5])
    p.add_argument("--friction", type=float, default=0.5)
    p.add_argument("--particles", type=int, default=2000)
    p.add_argument("--radius-factor", type=float, default=2.0)
    p.add_argument("--floor", choices=("flat", "wall", "rough"), default="flat")
    p.add_argument("--tube-radius", type=float, default=0.05)
    p.add_argument("--lift-speed", type=float, default=0.05)
    p.add_argument("--local-damping", type=float, default=0.0)
    p.add_argument("--settle-max-s", type=float, default=1.5)
    p.add_argument("--domain-half", type=float, default=0.2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--force", action="store_true")
    p.add_argument("--table", action="store_true")
    args = p.parse_args(argv)
    if args.table:
        print_table()
        return
    done = {row_key(r) for r in read_rows()}
    for rolling in args.rolling:
        probe = {"radius_factor": args.radius_factor, "particles": args.particles,
                 "floor": args.floor, "rolling": rolling, "friction": args.friction,
                 "lift_speed_m_s": args.lift_speed, "local_damping": args.local_damping,
                 "seed": args.seed}
        key = row_key(probe)
        if key in done and not args.force:
            print("skip", key, flush=True)
            continue
        row = run_trial(args, rolling)
        print(json.dumps(row), flush=True)
        results_csv.append_row(RESULTS, COLUMNS, row)


if __name__ == "__main__":
    main()

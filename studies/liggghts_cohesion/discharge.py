"""A small cohesive hopper discharge, run the same way by this engine and by LIGGGHTS 3.8.

The seed's hopper (square, faces at 60 deg, 8 x 8 cm top, 3.2 cm outlet; :class:`dem.trials.hopper.
HopperGeometry`) with its outlet ``Z_OUT`` above a floor, ``N`` spheres of radii uniform in
1.2-2.4 mm (the issue-20 material: Hertz, E 5 MPa, nu 0.3, 2500 kg/m3, friction 0.5, wall
friction 0.4, SJKR cohesion between spheres), placed on a jittered lattice in the hopper
(``seed``), settled for ``SETTLE_S`` with the outlet closed by a plane, then released. Both
engines start from the same positions and use the same time step; the walls are of the spheres'
elastic material (LIGGGHTS' wall is an atom type; the engine's a rigid material with the same
E, nu), and cohere with nothing.

Restitution: the engine's Hertz dashpot is alpha sqrt(m* K) delta^(1/4) v with alpha chosen so
that a binary impact rebounds at exactly e (:mod:`dem.engine.damping`); LIGGGHTS' is
2 sqrt(5/6) beta sqrt(Sn m*) v, beta = ln e / sqrt(ln^2 e + pi^2), the same form with
alpha = sqrt(5) |beta| (:func:`liggghts_alpha`), and the two agree: the engine's alpha for
e = 0.4 rebounds LIGGGHTS' at 0.4000000003 (:func:`rebound_of_liggghts_dashpot`), so both get
e = 0.4 as is. Not matched: LIGGGHTS caps the tangential spring at mu |Fn| and adds the
tangential dashpot only while sticking, the engine caps spring + dashpot at mu max(Fn, 0); and
mesh-edge handling differs in detail.

Measured: the discharged mass against time (a sphere has left when its centre is more than
r_max below the outlet plane, or it left the domain), the flow rate as :func:`dem.hopper.
flow_rate_fit` (straight line through the 20-80 % part), and the wall time of each engine.

    python studies/liggghts_cohesion/discharge.py --seeds 0 1 2 3 --k 3e4   # both engines, table
"""
from __future__ import annotations

import argparse
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from dem import geometry as geo # noqa: E402
from dem.engine.damping import _hertz_restitution  # noqa: E402
from dem.trials.hopper import HopperGeometry, flow_rate_fit  # noqa: E402
from dem.engine.materials import ContactLaw, Material  # noqa: E402
from dem.engine.simulation import Simulation  # noqa: E402

TEMPLATE = os.path.join(ROOT, "tests", "liggghts", "in.discharge")

E, NU, RHO = 5e6, 0.3, 2500.0
R_MIN, R_MAX = 0.0012, 0.0024
MU, MU_WALL, E_REST = 0.5, 0.4, 0.4
OPENING, Z_OUT = 0.032, 0.05
N = 500
DT = 2e-5
SETTLE_S, RUN_S, EVERY_S = 0.15, 0.25, 0.005
HALF = 0.1          # domain half width (m); spheres beyond it count as discharged
Z_TOP = 0.2         # domain top (m)


def liggghts_alpha(e: float) -> float:
    """LIGGGHTS' Hertz dashpot as the engine's alpha: sqrt(5) |ln e| / sqrt(ln^2 e + pi^2)."""
    ln_e = math.log(e)
    return math.sqrt(5.0) * -ln_e / math.sqrt(ln_e * ln_e + math.pi ** 2)


def rebound_of_liggghts_dashpot(e_liggghts: float) -> float:
    """The restitution of a Hertz impact with LIGGGHTS' dashpot for ``e_liggghts`` (the engine's
    ODE of :mod:`dem.engine.damping`)."""
    return _hertz_restitution(liggghts_alpha(e_liggghts))


def fill(seed: int, n: int = N, geom: HopperGeometry | None = None):
    """n sphere centres (m) on a jittered lattice (spacing 2.1 r_max) in the hopper, lowest
    first, each at least its radius from the faces and the outlet plane; radii uniform."""
    geom = geom or HopperGeometry(OPENING, outlet_z_m=Z_OUT)
    rng = np.random.default_rng(seed)
    s = 2.1 * R_MAX
    clear = R_MAX / math.sin(math.radians(geom.wall_angle_deg)) + 0.1 * R_MAX
    xs = np.arange(-geom.top_half_m, geom.top_half_m + 1e-12, s)
    zs = Z_OUT + 1.1 * R_MAX + s * np.arange(200)
    pts = [(x, y, z) for z in zs for x in xs for y in xs
           if max(abs(x), abs(y)) <= geom.half_width(z) - clear]
    if len(pts) < n:
        raise ValueError(f"the lattice holds {len(pts)} spheres, fewer than {n}")
    pos = np.array(pts[:n]) + rng.uniform(-0.04 * s, 0.04 * s, (n, 3))
    rad = rng.uniform(R_MIN, R_MAX, n)
    return pos, rad


def hopper_triangles(geom: HopperGeometry) -> np.ndarray:
    return np.concatenate([geo.convex_polygon_triangles(f) for f in geom.faces()])


def write_stl(path: str, triangles) -> None:
    """The mesh for LIGGGHTS (ASCII, full precision: :func:`dem.engine.stl.write_ascii_stl`)."""
    from dem.engine.stl import write_ascii_stl
    write_ascii_stl(path, triangles, "hopper")


def write_data(path: str, pos: np.ndarray, rad: np.ndarray) -> None:
    """LAMMPS data file, atom_style granular: id type diameter density x y z."""
    lines = ["LIGGGHTS data file (studies/liggghts_cohesion/discharge.py)", "",
             f"{len(rad)} atoms", "2 atom types", "",
             f"{-HALF} {HALF} xlo xhi", f"{-HALF} {HALF} ylo yhi", f"-0.01 {Z_TOP} zlo zhi", "",
             "Atoms", ""]
    lines += [f"{k + 1} 1 {2 * r:.17g} {RHO:.17g} {p[0]:.17g} {p[1]:.17g} {p[2]:.17g}"
              for k, (p, r) in enumerate(zip(pos, rad))]
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")


def discharged(z_rows, rad, ids_rows):
    """Discharged mass (kg) of one snapshot: total minus the spheres still above
    z_out - r_max (spheres gone from the snapshot have left the domain)."""
    m = RHO * 4.0 / 3.0 * math.pi * rad ** 3
    kept = np.zeros(rad.size, dtype=bool)
    kept[ids_rows[z_rows >= Z_OUT - R_MAX]] = True
    return float(m.sum() - m[kept].sum())


def _result(t, mass, wall_s, total):
    t = np.asarray(t)
    mass = np.asarray(mass)
    return {"t_s": t, "discharged_kg": mass, "flow_kg_per_s": flow_rate_fit(t, mass),
            "discharged_fraction": float(mass[-1] / total), "wall_s": wall_s}


def run_engine(seed: int, k: float, n: int = N, threads: int = 1, run_s: float = RUN_S) -> dict:
    """The discharge in this engine (cohesion k J/m3 between spheres), ``run_s`` after opening."""
    t0 = time.perf_counter()
    pos, rad = fill(seed, n)
    geom = HopperGeometry(OPENING, outlet_z_m=Z_OUT)
    sim = Simulation((-HALF, -HALF, -0.01), (HALF, HALF, Z_TOP), record_every=int(round(EVERY_S / DT)),
                     seed=seed, threads=threads)
    grain = sim.add_material(Material("grain", density=RHO, youngs=E, poisson=NU))
    wall = sim.add_material(Material("wall", rigid=True, youngs=E, poisson=NU))
    e = E_REST
    sim.set_contact(grain, grain, ContactLaw("hertz", restitution=e, friction=MU,
                                             cohesion_energy_density=k))
    sim.set_contact(grain, wall, ContactLaw("hertz", restitution=e, friction=MU_WALL))
    sim.walls.add(geo.PLANE, geo.plane_row((0, 0, 0), (0, 0, 1)), wall)
    sim.walls.add_mesh(hopper_triangles(geom), wall)
    plate = sim.walls.add(geo.PLANE, geo.plane_row((0, 0, Z_OUT), (0, 0, 1)), wall)
    sim.add_particles(pos, rad, grain)
    sim.set_time_step(DT)
    sim.run(steps=int(round(SETTLE_S / DT)))
    sim.set_walls_active(plate, False)
    total = float(RHO * 4.0 / 3.0 * math.pi * (rad ** 3).sum())
    t, mass = [], []

    def record(s_):
        t.append(s_.time - SETTLE_S)
        mass.append(discharged(s_.pos[:, 2], rad, s_.ids))
        return False

    sim.run(steps=int(round(run_s / DT)), callback=record)
    return _result(t, mass, time.perf_counter() - t0, total)


def liggghts_binary() -> str | None:
    return shutil.which(os.environ.get("LIGGGHTS", "liggghts"))


def run_liggghts(seed: int, k: float, n: int = N, workdir: str | None = None,
                 exe: str | None = None, run_s: float = RUN_S) -> dict:
    """The same discharge in LIGGGHTS (``in.discharge``), run in ``workdir`` (a temporary folder
    by default)."""
    exe = exe or liggghts_binary()
    if exe is None:
        raise FileNotFoundError("liggghts not found")
    own = workdir is None
    workdir = tempfile.mkdtemp(prefix="lig-discharge-") if own else workdir
    try:
        t0 = time.perf_counter()
        pos, rad = fill(seed, n)
        write_data(os.path.join(workdir, "spheres.data"), pos, rad)
        write_stl(os.path.join(workdir, "hopper.stl"),
                  hopper_triangles(HopperGeometry(OPENING, outlet_z_m=Z_OUT)))
        every = int(round(EVERY_S / DT))
        var = {"DATA": "spheres.data", "STL": "hopper.stl", "OUT": "discharge.dump",
               "E": E, "NU": NU, "E_REST": E_REST, "MU": MU, "MU_WALL": MU_WALL, "K": k,
               "COH": "cohesion sjkr" if k > 0 else "", "DT": DT, "SKIN": 0.4 * R_MAX,
               "ZOUT": Z_OUT, "SETTLE": int(round(SETTLE_S / DT)), "RUN": int(round(run_s / DT)),
               "EVERY": every}
        # (no "-screen none": Debian's 3.8.0 build crashed with it on this input)
        cmd = [exe, "-in", TEMPLATE, "-log", "log.liggghts"]
        for name, value in var.items():
            cmd += ["-var", name, value if isinstance(value, str) else repr(value)]
        proc = subprocess.run(cmd, cwd=workdir, capture_output=True, text=True,
                              env={**os.environ, "OMP_NUM_THREADS": "1"})
        log = open(os.path.join(workdir, "log.liggghts")).read() if os.path.exists(
            os.path.join(workdir, "log.liggghts")) else ""
        if proc.returncode != 0 or "ERROR" in log:
            raise RuntimeError(f"liggghts failed ({proc.returncode}): {log[-3000:]}{proc.stderr[-2000:]}")
        t, mass = _read_discharge(os.path.join(workdir, "discharge.dump"), rad)
        total = float(RHO * 4.0 / 3.0 * math.pi * (rad ** 3).sum())
        return _result(t, mass, time.perf_counter() - t0, total)
    finally:
        if own:
            shutil.rmtree(workdir, ignore_errors=True)


def _read_discharge(path: str, rad: np.ndarray):
    """Discharged mass per snapshot of the dump (the first is the opening, t = 0)."""
    t, mass = [], []
    with open(path) as fh:
        lines = fh.read().splitlines()
    k = 0
    while k < len(lines):
        step = int(lines[k + 1])
        count = int(lines[k + 3])
        rows = np.array([line.split() for line in lines[k + 9:k + 9 + count]], dtype=float)
        rows = rows.reshape(-1, 5)
        t.append(step * DT - SETTLE_S)
        mass.append(discharged(rows[:, 4], rad, rows[:, 0].astype(np.int64) - 1))
        k += 9 + count
    return t[1:], mass[1:]


def summarize(path: str) -> str:
    """Markdown table of a CSV written by ``--csv``: per engine and cohesion, the runs (unique
    seeds; a rerun of a seed repeats it bit for bit), mean flow rate, scatter (sample std / mean),
    runs that emptied the hopper (> 95 % out) and the mean wall time."""
    import csv
    runs = {}
    with open(path) as fh:
        for r in csv.DictReader(fh):
            runs[(r["engine"], float(r["k_J_per_m3"]), int(r["seed"]))] = r
    groups = sorted({(e, k) for e, k, _ in runs})
    out = ["| engine | k (J/m3) | seeds | mean flow (kg/s) | scatter | emptied | wall (s) | flows (kg/s) |",
           "|---|---|---|---|---|---|---|---|"]
    for e, k in groups:
        rows = [runs[key] for key in sorted(runs) if key[:2] == (e, k)]
        f = np.array([float(r["flow_kg_per_s"]) for r in rows])
        emptied = sum(float(r["discharged_fraction"]) > 0.95 for r in rows)
        sc = f"{f.std(ddof=1) / f.mean():.3f}" if f.size > 1 and f.mean() > 0 else "-"
        wall = np.mean([float(r["wall_s"]) for r in rows])
        out.append(f"| {e} | {k:g} | {len(rows)} | {f.mean():.4f} | {sc} | {emptied}/{len(rows)} | "
                   f"{wall:.1f} | {' '.join(f'{x:.3f}' for x in f)} |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--summary", default=None, help="print the table of this CSV and stop")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    ap.add_argument("--k", type=float, nargs="+", default=[3e4], help="cohesion, J/m3")
    ap.add_argument("--engines", nargs="+", default=["dem", "liggghts"])
    ap.add_argument("--csv", default=None, help="append rows to this CSV")
    a = ap.parse_args(argv)
    if a.summary:
        print(summarize(a.summary))
        return 0
    import platform
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    print(f"# {stamp}, {platform.node()}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cpus; N={N}, dt={DT}, outlet {OPENING} m at {Z_OUT} m")
    rows = []
    for k in a.k:
        for seed in a.seeds:
            for engine in a.engines:
                r = run_engine(seed, k) if engine == "dem" else run_liggghts(seed, k)
                row = (engine, k, seed, r["flow_kg_per_s"], r["discharged_fraction"], r["wall_s"])
                rows.append(row)
                print("%-8s k=%-8g seed=%d flow=%.5f kg/s out=%.3f wall=%.1f s" % row, flush=True)
    if a.csv:
        new = not os.path.exists(a.csv)
        with open(a.csv, "a") as fh:
            if new:
                fh.write("engine,k_J_per_m3,seed,flow_kg_per_s,discharged_fraction,wall_s,date\n")
            for row in rows:
                fh.write("%s,%g,%d,%.6f,%.4f,%.2f,%s\n" % (*row, stamp))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

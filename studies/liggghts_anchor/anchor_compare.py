"""A poured bed and a rod insertion + drag, run the same way by this engine and by LIGGGHTS 3.8
(issue 24).

Bin: floor z = 0, walls x = +-HX, y = +-HY (6 x 4 cm), planes in both engines. Grains: radii
uniform R_MIN-R_MAX (1.5-2.5 mm), 2500 kg/m3, Hertz E 5 MPa, nu 0.3, e 0.4, friction 0.5 (walls
0.4), rolling 0.4 (LIGGGHTS epsd2 = the engine's ``spring``: kr = kt R*^2, cap mu_r R* |Fn|),
SJKR cohesion K (grains) and K_WALL (walls and rod), both written as LIGGGHTS defines it.

Bed (``bed``): N_POUR grains on a jittered lattice (``seed``) above the bin, at rest, the SAME
positions in both engines; poured POUR_S, grains with centres above Z_TRIM removed, settled
SETTLE_S. Measured (:func:`bed_metrics`, one estimator for both engines, from positions only):
packing fraction (whole bed: grain volume / (bin area x Z_TRIM); core: centres in a box clear of
the walls by 2 r_max and of the surface), mean coordination of core grains (touching: centre
distance < r_i + r_j), and the vertical contact stress sigma_zz in 5 mm slabs with depth (Love-
Weber sum of the Hertz elastic normal force minus the SJKR attraction over touching pairs, the
same law in both engines; tangential forces are not in it).

Rod (``rod``): a vertical cylinder of radius R_ROD, flat bottom (LIGGGHTS: a closed STL mesh of
N_SEG sides; the engine: the same triangles, or ``--analytic`` its analytic flat-capped
cylinder) starts with its tip TIP_GAP above the surface at x = X_ROD, relaxes RELAX_S, moves down
at V_IN to a tip depth d, then along +x at V_DRAG for DRAG_M. Both engines start the rod stage
from the SAME bed (``--bed-from liggghts|dem``, seed), so the bed and the contact law separate.
Forces of the grains on the rod every EVERY steps (instantaneous, both): insertion peak = max Fz
during insertion, holding = -mean Fx over the drag (whole drag and its second half).

    python studies/liggghts_anchor/anchor_compare.py bed --seeds 0 1
    python studies/liggghts_anchor/anchor_compare.py rod --bed-from liggghts --seeds 0 --depths 0.01 0.02
    python studies/liggghts_anchor/anchor_compare.py summary
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
# DEM_ROOT: run the engine from another checkout (an experimental copy of dem/), e.g. the
# friction-cap experiment of the README
ROOT = os.environ.get("DEM_ROOT") or os.path.abspath(os.path.join(HERE, "..", ".."))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

RESULTS = os.path.join(HERE, "results")
E, NU, RHO = 5e6, 0.3, 2500.0
E_REST, MU, MU_WALL, MUR, MUR_WALL = 0.4, 0.5, 0.4, 0.4, 0.4
K, K_WALL = 3e4, 3e4                       # SJKR cohesion energy density, J/m3
R_MIN, R_MAX = 0.0015, 0.0025
HX, HY, Z_TOP = 0.03, 0.02, 0.16
N_POUR = 1700
Z_TRIM = 0.03
DT = 2e-5
POUR_S, SETTLE_S = 0.4, 0.15
R_ROD, N_SEG, L_ROD = 0.004, 24, 0.06
X_ROD, TIP_GAP = -0.012, 0.004
V_IN, V_DRAG, DRAG_M = 0.1, 0.05, 0.015
RELAX_S = 0.02
EVERY = 50
SLAB = 0.005
SMOOTH = 5          # records in the running mean of the smoothed insertion peak (5 ms)


def opts_default() -> dict:
    return {"k": K, "k_wall": K_WALL, "mur": MUR, "mur_wall": MUR_WALL, "rolling": "spring"}


# ---------------------------------------------------------------- initial positions, files
def lattice(seed: int, n: int = N_POUR):
    """n centres on a jittered lattice (spacing 2.1 r_max) filling the bin from z = 1.1 r_max up,
    each at least r_max + 0.05 r_max from the walls; radii uniform (seeded)."""
    rng = np.random.default_rng(seed)
    s = 2.1 * R_MAX
    clear = 1.1 * R_MAX
    xs = np.arange(-HX + clear, HX - clear + 1e-12, s)
    ys = np.arange(-HY + clear, HY - clear + 1e-12, s)
    layer = [(x, y) for x in xs for y in ys]
    nz = int(math.ceil(n / len(layer)))
    pts = [(x, y, clear + s * k) for k in range(nz) for x, y in layer][:n]
    pos = np.array(pts) + rng.uniform(-0.04 * s, 0.04 * s, (n, 3))
    if pos[:, 2].max() > Z_TOP - R_MAX:
        raise ValueError("lattice higher than the domain")
    return pos, rng.uniform(R_MIN, R_MAX, n)


def write_data(path: str, pos, rad) -> None:
    lines = ["LIGGGHTS data file (studies/liggghts_anchor/anchor_compare.py)", "",
             f"{len(rad)} atoms", "2 atom types", "",
             f"{-HX - 0.002} {HX + 0.002} xlo xhi", f"{-HY - 0.002} {HY + 0.002} ylo yhi",
             f"-0.002 {Z_TOP} zlo zhi", "", "Atoms", ""]
    lines += [f"{k + 1} 1 {2 * r:.17g} {RHO:.17g} {p[0]:.17g} {p[1]:.17g} {p[2]:.17g}"
              for k, (p, r) in enumerate(zip(pos, rad))]
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")


def rod_triangles(tip=(0.0, 0.0, 0.0), radius=R_ROD, length=L_ROD, nseg=N_SEG, rows=12):
    """A closed cylinder (axis +z from ``tip``), sides split in ``rows`` bands, flat caps;
    outward normals."""
    tip = np.asarray(tip, float)
    a = 2 * math.pi * np.arange(nseg) / nseg
    ring = np.stack([radius * np.cos(a), radius * np.sin(a), np.zeros(nseg)], 1)
    zs = np.linspace(0.0, length, rows + 1)
    tris = []
    for k in range(rows):
        for i in range(nseg):
            j = (i + 1) % nseg
            p0, p1 = ring[i] + [0, 0, zs[k]], ring[j] + [0, 0, zs[k]]
            q0, q1 = ring[i] + [0, 0, zs[k + 1]], ring[j] + [0, 0, zs[k + 1]]
            tris += [(p0, p1, q1), (p0, q1, q0)]
    bot, top = np.zeros(3), np.array([0, 0, length])
    for i in range(nseg):
        j = (i + 1) % nseg
        tris.append((bot, ring[j], ring[i]))
        tris.append((top, ring[i] + top, ring[j] + top))
    return np.array(tris) + tip


def write_stl(path: str, triangles) -> None:
    """The mesh for LIGGGHTS (ASCII, full precision: :func:`dem.engine.stl.write_ascii_stl`)."""
    from dem.engine.stl import write_ascii_stl
    write_ascii_stl(path, triangles, "rod")


def read_dump(path: str):
    with open(path) as fh:
        lines = fh.read().splitlines()
    start = max(k for k, line in enumerate(lines) if line.startswith("ITEM: ATOMS"))
    rows = np.array([[float(v) for v in line.split()] for line in lines[start + 1:] if line.strip()])
    rows = rows[np.argsort(rows[:, 0])]
    return rows[:, 2:5].copy(), rows[:, 1].copy()


# ---------------------------------------------------------------- LIGGGHTS
def liggghts_binary() -> str:
    exe = shutil.which(os.environ.get("LIGGGHTS", "liggghts"))
    if exe is None:
        raise FileNotFoundError("liggghts not found; apt-get install liggghts")
    return exe


def _lig_vars(o: dict) -> dict:
    roll = o["mur"] > 0 or o["mur_wall"] > 0
    return {"E": E, "NU": NU, "E_REST": E_REST, "MU": MU, "MU_WALL": o.get("mu_wall", MU_WALL), "K": o["k"],
            "K_WALL": o["k_wall"], "MUR": o["mur"], "MUR_WALL": o["mur_wall"],
            "ROLL": "rolling_friction epsd2" if roll else "",
            "WROLL": "rolling_friction epsd2" if roll else "",
            "COH": "cohesion sjkr" if o["k"] > 0 or o["k_wall"] > 0 else "",
            "WCOH": "cohesion sjkr" if o["k"] > 0 or o["k_wall"] > 0 else "",
            "DT": DT, "SKIN": 0.4 * R_MAX, "HX": HX, "HY": HY}


def _run_lig(template: str, workdir: str, var: dict, log_as: str | None = None) -> str:
    cmd = [liggghts_binary(), "-in", os.path.join(HERE, template), "-log", "log.liggghts"]
    for name, value in var.items():
        cmd += ["-var", name, value if isinstance(value, str) else repr(value)]
    proc = subprocess.run(cmd, cwd=workdir, capture_output=True, text=True,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    if proc.returncode != 0 or "ERROR" in proc.stdout:
        raise RuntimeError(f"liggghts failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-2000:]}")
    if log_as:
        os.makedirs(os.path.join(RESULTS, "logs"), exist_ok=True)
        shutil.copy(os.path.join(workdir, "log.liggghts"), os.path.join(RESULTS, "logs", log_as))
    return proc.stdout


def liggghts_bed(seed: int, o: dict, n: int = N_POUR, pour_s: float = POUR_S,
                 settle_s: float = SETTLE_S):
    work = tempfile.mkdtemp(prefix="lig-anchor-bed-")
    try:
        pos, rad = lattice(seed, n)
        write_data(os.path.join(work, "grains.data"), pos, rad)
        var = {"DATA": "grains.data", "OUT": "bed.dump", "POUR": int(round(pour_s / DT)),
               "SETTLE": int(round(settle_s / DT)), "ZTRIM": Z_TRIM, **_lig_vars(o)}
        _run_lig("in.anchor_bed", work, var, log_as=f"bed_s{seed}.log")
        return read_dump(os.path.join(work, "bed.dump"))
    finally:
        shutil.rmtree(work, ignore_errors=True)


def liggghts_rod(pos, rad, depth: float, o: dict, drag_m: float = DRAG_M):
    work = tempfile.mkdtemp(prefix="lig-anchor-rod-")
    try:
        write_data(os.path.join(work, "bed.data"), pos, rad)
        z0 = surface_z(pos, rad) + TIP_GAP
        write_stl(os.path.join(work, "rod.stl"), rod_triangles((X_ROD, 0.0, z0), nseg=o.get("rod_nseg", N_SEG),
                                                               rows=o.get("rod_rows", 12)))
        nin, ndrag = _rod_steps(depth, drag_m)
        var = {"DATA": "bed.data", "STL": "rod.stl", "FORCES": "forces.txt",
               "RELAX": int(round(RELAX_S / DT)), "NIN": nin, "NDRAG": ndrag, "VIN": V_IN,
               "VDRAG": V_DRAG, "EVERY": EVERY, **_lig_vars(o)}
        _run_lig("in.anchor_rod", work, var, log_as=f"rod_d{depth * 100:g}cm.log")
        f = np.loadtxt(os.path.join(work, "forces.txt"), comments="#", skiprows=1)
        step = f[:, 0] - int(round(RELAX_S / DT))
        return {"t_s": step * DT, "F_N": f[:, 1:4], "n_in": nin, "n_drag": ndrag}
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _rod_steps(depth: float, drag_m: float):
    return int(round((TIP_GAP + depth) / V_IN / DT)), int(round(drag_m / V_DRAG / DT))


def surface_z(pos, rad) -> float:
    """The reference surface: Z_TRIM (both beds are trimmed at the same level; the rod's start and
    depth are measured from it)."""
    return Z_TRIM


# ---------------------------------------------------------------- engine
def _engine_sim(o: dict, record_every: int = EVERY, threads: int = 1, damping: float = 0.0):
    from dem import ContactLaw, Material, Simulation, geometry as geo
    sim = Simulation((-HX - 0.002, -HY - 0.002, -0.002), (HX + 0.002, HY + 0.002, Z_TOP),
                     record_every=record_every, seed=0, threads=threads, local_damping=damping)
    g = sim.add_material(Material("grain", density=RHO, youngs=E, poisson=NU))
    w = sim.add_material(Material("wall", rigid=True, youngs=E, poisson=NU))
    sim.set_contact(g, g, ContactLaw("hertz", restitution=E_REST, friction=MU,
                                     rolling_friction=o["mur"], rolling_model=o["rolling"],
                                     cohesion_energy_density=o["k"], caps=o.get("caps", "elastic")))
    sim.set_contact(g, w, ContactLaw("hertz", restitution=E_REST, friction=o.get("mu_wall", MU_WALL),
                                     rolling_friction=o["mur_wall"], rolling_model=o["rolling"],
                                     cohesion_energy_density=o["k_wall"], caps=o.get("caps", "elastic")))
    for point, normal in (((0, 0, 0), (0, 0, 1)), ((-HX, 0, 0), (1, 0, 0)), ((HX, 0, 0), (-1, 0, 0)),
                          ((0, -HY, 0), (0, 1, 0)), ((0, HY, 0), (0, -1, 0))):
        sim.walls.add(geo.PLANE, geo.plane_row(point, normal), w)
    return sim, g, w


def engine_bed(seed: int, o: dict, n: int = N_POUR, pour_s: float = POUR_S,
               settle_s: float = SETTLE_S):
    sim, g, _ = _engine_sim(o, record_every=1000, damping=o.get("settle_damping", 0.0))
    pos, rad = lattice(seed, n)
    sim.add_particles(pos, rad, g)
    sim.set_time_step(DT)
    sim.run(steps=int(round(pour_s / DT)))
    sim.remove_particles(np.nonzero(sim.pos[:, 2] > Z_TRIM)[0])
    sim.run(steps=int(round(settle_s / DT)))
    order = np.argsort(sim.ids)
    return sim.pos[order].copy(), sim.rad[order].copy()


def engine_rod(pos, rad, depth: float, o: dict, analytic: bool = False, drag_m: float = DRAG_M):
    from dem import PrescribedMotion, geometry as geo
    sim, g, w = _engine_sim(o)
    sim.add_particles(pos, rad, g, check_overlap=False)
    z0 = surface_z(pos, rad) + TIP_GAP
    nin, ndrag = _rod_steps(depth, drag_m)
    nrel = int(round(RELAX_S / DT))
    t = np.array([0.0, nrel, nrel + nin, nrel + nin + ndrag]) * DT
    p = np.array([[X_ROD, 0, z0], [X_ROD, 0, z0], [X_ROD, 0, z0 - V_IN * nin * DT],
                  [X_ROD + V_DRAG * ndrag * DT, 0, z0 - V_IN * nin * DT]])
    tool = sim.add_tool("rod", PrescribedMotion(t, p))
    if analytic:
        sim.add_tool_primitive(tool, geo.CYLINDER, geo.cylinder_row((0, 0, 0), (0, 0, 1), L_ROD, R_ROD), w)
    else:
        tris = rod_triangles(nseg=o.get("rod_nseg", N_SEG), rows=o.get("rod_rows", 12))
        sim.add_tool_primitive(tool, geo.TRIANGLE, geo.triangle_rows(tris), w, mesh=True)
    sim.set_time_step(DT)
    sim.run(steps=nrel + nin + ndrag)
    ts = sim.timeseries()
    tt = ts["t_s"].to_numpy() - nrel * DT
    F = ts[["rod_Fx_N", "rod_Fy_N", "rod_Fz_N"]].to_numpy()
    keep = tt > 1e-12
    return {"t_s": tt[keep], "F_N": F[keep], "n_in": nin, "n_drag": ndrag}


# ---------------------------------------------------------------- measures
def bed_metrics(pos, rad) -> dict:
    from scipy.spatial import cKDTree
    vol = 4.0 / 3.0 * math.pi * rad ** 3
    phi_bed = float(vol.sum() / (4 * HX * HY * Z_TRIM))
    c = 2 * R_MAX
    core = ((np.abs(pos[:, 0]) < HX - c) & (np.abs(pos[:, 1]) < HY - c) & (pos[:, 2] > c)
            & (pos[:, 2] < Z_TRIM - c))
    phi_core = float(vol[core].sum() / ((2 * (HX - c)) * (2 * (HY - c)) * (Z_TRIM - 2 * c)))
    tree = cKDTree(pos)
    pairs = np.array(sorted(tree.query_pairs(2 * R_MAX)), dtype=np.int64).reshape(-1, 2)
    i, j = pairs[:, 0], pairs[:, 1]
    d = np.linalg.norm(pos[i] - pos[j], axis=1)
    delta = rad[i] + rad[j] - d
    touch = delta > 0
    i, j, d, delta = i[touch], j[touch], d[touch], delta[touch]
    z = np.bincount(i, minlength=len(rad)) + np.bincount(j, minlength=len(rad))
    # Love-Weber sigma_zz from the normal force (Hertz elastic - SJKR) per slab of branch midpoints
    estar = E / (2 * (1 - NU ** 2))
    rs = rad[i] * rad[j] / (rad[i] + rad[j])
    ri, rj = rad[i], rad[j]
    area = math.pi / (4 * d ** 2) * (ri + rj - d) * (d + ri - rj) * (d - ri + rj) * (d + ri + rj)
    fn = 4.0 / 3.0 * estar * np.sqrt(rs) * delta ** 1.5 - K * area
    lz = pos[i, 2] - pos[j, 2]
    szz_c = fn * lz * lz / d
    mid = 0.5 * (pos[i, 2] + pos[j, 2])
    edges = np.arange(0.0, Z_TRIM + 1e-9, SLAB)
    prof = []
    for a, b in zip(edges[:-1], edges[1:]):
        sel = (mid >= a) & (mid < b)
        prof.append(float(szz_c[sel].sum() / (4 * HX * HY * (b - a))))
    return {"n": int(len(rad)), "phi_bed": phi_bed, "phi_core": phi_core,
            "coord_core": float(z[core].mean()), "coord_all": float(z.mean()),
            "mean_overlap_rel": float((delta / rs).mean()),
            "szz_Pa_by_depth": {f"{Z_TRIM - 0.5 * (a + b):.4f}": s
                                for a, b, s in zip(edges[:-1], edges[1:], prof)},
            "mass_kg": float((RHO * vol).sum())}


def rod_metrics(r: dict) -> dict:
    t, F = np.asarray(r["t_s"]), np.asarray(r["F_N"])
    t_in = r["n_in"] * DT
    ins = t <= t_in + 1e-12
    drag = t > t_in + 1e-12
    tail = t > t_in + 0.5 * r["n_drag"] * DT
    fz = np.convolve(F[:, 2], np.ones(SMOOTH) / SMOOTH, mode="same")
    return {"peak_insert_Fz_N": float(F[ins, 2].max()),
            "peak_insert_Fz_smooth_N": float(fz[ins][SMOOTH // 2:].max()), "end_insert_Fz_N": float(F[ins, 2][-1]),
            "hold_mean_N": float(-F[drag, 0].mean()), "hold_mean_2nd_half_N": float(-F[tail, 0].mean()),
            "hold_max_N": float(-F[drag, 0].min()), "drag_mean_Fz_N": float(F[drag, 2].mean())}


# ---------------------------------------------------------------- command line
def _stamp() -> dict:
    return {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "host": platform.node(),
            "cpus": os.cpu_count(), "load_1min": os.getloadavg()[0]}


def _save(name: str, obj) -> None:
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, name), "w") as fh:
        json.dump(obj, fh, indent=1, default=lambda a: np.asarray(a).tolist())


def _load(name: str):
    with open(os.path.join(RESULTS, name)) as fh:
        return json.load(fh)


def cmd_bed(a) -> None:
    o = opts_default()
    o.update(json.loads(a.opts))
    for seed in a.seeds:
        for eng in a.engines:
            t0 = time.perf_counter()
            pos, rad = (liggghts_bed if eng == "liggghts" else engine_bed)(seed, o)
            wall = time.perf_counter() - t0
            m = bed_metrics(pos, rad)
            tag = f"bed_{eng}_s{seed}{a.tag}"
            _save(tag + ".json", {"engine": eng, "seed": seed, "opts": o, "metrics": m,
                                  "wall_s": wall, **_stamp(), "pos": pos, "rad": rad})
            print(f"{tag}: n={m['n']} phi_bed={m['phi_bed']:.4f} phi_core={m['phi_core']:.4f} "
                  f"Z_core={m['coord_core']:.3f} wall={wall:.0f}s", flush=True)


def cmd_rod(a) -> None:
    o = opts_default()
    o.update(json.loads(a.opts))
    for seed in a.seeds:
        bed = _load(f"bed_{a.bed_from}_s{seed}{a.bed_tag}.json")
        pos, rad = np.array(bed["pos"]), np.array(bed["rad"])
        for depth in a.depths:
            for eng in a.engines:
                t0 = time.perf_counter()
                if eng == "liggghts":
                    r = liggghts_rod(pos, rad, depth, o, a.drag)
                else:
                    r = engine_rod(pos, rad, depth, o, analytic=a.analytic, drag_m=a.drag)
                wall = time.perf_counter() - t0
                m = rod_metrics(r)
                tag = f"rod_{eng}{'A' if a.analytic and eng == 'dem' else ''}_on_{a.bed_from}{a.bed_tag}_s{seed}_d{depth * 100:g}cm{a.tag}"
                _save(tag + ".json", {"engine": eng, "bed_from": a.bed_from, "seed": seed,
                                      "depth_m": depth, "opts": o, "analytic": a.analytic,
                                      "metrics": m, "wall_s": wall, **_stamp(), **r})
                print(f"{tag}: peak_Fz={m['peak_insert_Fz_N']:.4f} hold={m['hold_mean_N']:.4f} "
                      f"hold2={m['hold_mean_2nd_half_N']:.4f} N wall={wall:.0f}s", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("bed")
    b.add_argument("--seeds", type=int, nargs="+", default=[0])
    b.add_argument("--engines", nargs="+", default=["liggghts", "dem"])
    b.add_argument("--opts", default="{}", help='JSON overrides, e.g. {"rolling": "constant"}')
    b.add_argument("--tag", default="")
    r = sub.add_parser("rod")
    r.add_argument("--bed-from", default="liggghts")
    r.add_argument("--bed-tag", default="")
    r.add_argument("--seeds", type=int, nargs="+", default=[0])
    r.add_argument("--depths", type=float, nargs="+", default=[0.01, 0.02])
    r.add_argument("--engines", nargs="+", default=["liggghts", "dem"])
    r.add_argument("--analytic", action="store_true", help="engine: analytic cylinder, not the mesh")
    r.add_argument("--drag", type=float, default=DRAG_M)
    r.add_argument("--opts", default="{}")
    r.add_argument("--tag", default="")
    a = ap.parse_args(argv)
    {"bed": cmd_bed, "rod": cmd_rod}[a.cmd](a)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

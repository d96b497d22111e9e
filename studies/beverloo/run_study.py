"""Beverloo check: orifice discharge of cohesionless spheres from a flat-bottomed box.

    python studies/beverloo/run_study.py [--workers 2] [--quick]

Writes, next to this file: results.csv (one row per run), fit.json (Beverloo fits), beverloo.png.
Set-up (see dem/orifice.py for the method): spheres r 4.5-5.5 mm (d_mean ~1 cm), 1000 kg/m3,
linear kn = ks = 1e4 N/m, restitution 0.3, friction 0.5 (wall 0.3), no bonds, no cohesion, no
rolling resistance; square box 14 x 14 cm; one settled column (0.11 m) reused by every run;
square orifices of side D = 4.0 ... 6.0 cm at fill height 0.09 m, and fill heights 0.07 / 0.09 /
0.11 m at D = 5.0 cm.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.abspath(os.path.join(HERE, "..", "..")))

from dem.util.files import write_csv, write_text # noqa: E402
from dem.trials.orifice import Grains, OrificeConfig, run_orifice, settle_column  # noqa: E402

BOX = 0.07
R_MIN, R_MAX = 0.0045, 0.0055
GRAINS = Grains(r_min_m=R_MIN, r_max_m=R_MAX)
DIAMETERS = [0.040, 0.045, 0.050, 0.055, 0.060]
H_SWEEP = 0.09
H_CHECK = [0.07, 0.11]
D_CHECK = 0.050
G = 9.81


def _one(args):
    D, H, column_file = args
    z = np.load(column_file)
    t = time.perf_counter()
    r = run_orifice(OrificeConfig(D, "square", H, box_half_m=BOX, grains=GRAINS, threads=1, max_s=6.0),
                    column=(z["pos"], z["rad"]))
    r["run_wall_s"] = time.perf_counter() - t
    return r


def beverloo(X, C, k):
    D, rho, d = X
    return C * rho * math.sqrt(G) * np.clip(D - k * d, 1e-9, None) ** 2.5


def beverloo_free(X, C, k, n):
    D, rho, d = X
    return C * rho * math.sqrt(G) * np.clip(D - k * d, 1e-9, None) ** n


def fit(rows):
    from scipy.optimize import curve_fit
    D = np.array([r["diameter_m"] for r in rows])
    W = np.array([r["mass_flow_rate_kg_s"] for r in rows])
    rho = np.array([r["bulk_density_kg_m3"] for r in rows])
    d = np.array([r["mean_diameter_m"] for r in rows])
    X = (D, rho, d)
    p, cov = curve_fit(beverloo, X, W, p0=(0.6, 1.5))
    out = {"fixed_exponent_2.5": {"C": p[0], "C_se": math.sqrt(cov[0, 0]), "k": p[1],
                                  "k_se": math.sqrt(cov[1, 1]), "corr_Ck": cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1])}}
    p3, cov3 = curve_fit(beverloo_free, X, W, p0=(p[0], p[1], 2.5), maxfev=20000)
    se3 = np.sqrt(np.diag(cov3))
    out["free_exponent"] = {"C": p3[0], "C_se": se3[0], "k": p3[1], "k_se": se3[1], "n": p3[2], "n_se": se3[2]}
    # bootstrap over runs (resample the points) for the fixed-exponent fit
    rng = np.random.default_rng(0)
    boot = []
    for _ in range(400):
        idx = rng.integers(0, len(D), len(D))
        if len(set(idx.tolist())) < 3:
            continue
        try:
            pb, _ = curve_fit(beverloo, (D[idx], rho[idx], d[idx]), W[idx], p0=p)
            boot.append(pb)
        except Exception:
            pass
    boot = np.array(boot)
    out["fixed_exponent_2.5"]["bootstrap_C_16_84"] = np.percentile(boot[:, 0], [16, 84]).tolist()
    out["fixed_exponent_2.5"]["bootstrap_k_16_84"] = np.percentile(boot[:, 1], [16, 84]).tolist()
    out["n_points"] = len(D)
    out["d_mean_m"] = float(d.mean())
    out["rho_b_mean_kg_m3"] = float(rho.mean())
    return out, (p, p3)


def plot(rows, hrows, params, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    p, p3 = params
    D = np.array([r["diameter_m"] for r in rows])
    W = np.array([r["mass_flow_rate_kg_s"] for r in rows])
    se = np.array([r["mass_flow_rate_fit_se_kg_s"] for r in rows])
    rho = float(np.mean([r["bulk_density_kg_m3"] for r in rows]))
    d = float(np.mean([r["mean_diameter_m"] for r in rows]))
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.3))
    Dl = np.linspace(p[1] * d, D.max() * 1.05, 200)
    ax[0].errorbar(D * 100, W, yerr=se, fmt="o", label="DEM (square orifice, side D)")
    ax[0].plot(Dl * 100, beverloo((Dl, rho, d), *p), label=f"Beverloo n=5/2: C={p[0]:.3f}, k={p[1]:.2f}")
    ax[0].plot(Dl * 100, beverloo_free((Dl, rho, d), *p3), "--",
               label=f"free n: C={p3[0]:.3f}, k={p3[1]:.2f}, n={p3[2]:.2f}")
    ax[0].set_xlabel("orifice side D (cm)")
    ax[0].set_ylabel("mass-flow rate W (kg/s)")
    ax[0].legend(fontsize=8)
    ax[0].set_title(f"d = {d * 1000:.1f} mm, rho_b = {rho:.0f} kg/m3")
    y = (W / (rho * math.sqrt(G))) ** 0.4
    ax[1].plot(D / d, y / d, "o", label="(W / rho_b g^1/2)^(2/5) / d")
    x = np.linspace(p[1], D.max() / d * 1.05, 10)
    ax[1].plot(x, p[0] ** 0.4 * (x - p[1]), label="fit: C^(2/5) (D/d - k)")
    ax[1].set_xlabel("D / d")
    ax[1].legend(fontsize=8)
    ax[1].set_title("linearised Beverloo")
    if hrows:
        ins = ax[1].inset_axes([0.58, 0.1, 0.38, 0.35])
        ins.errorbar([r["fill_height_m"] * 100 for r in hrows], [r["mass_flow_rate_kg_s"] for r in hrows],
                     yerr=[r["mass_flow_rate_fit_se_kg_s"] for r in hrows], fmt="s")
        ins.set_xlabel("fill height (cm)", fontsize=7)
        ins.set_ylabel(f"W at D={D_CHECK * 100:.1f} cm", fontsize=7)
        ins.tick_params(labelsize=6)
        wv = [r["mass_flow_rate_kg_s"] for r in hrows]
        ins.set_ylim(0, 1.3 * max(wv))
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default=HERE)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    col_file = os.path.join(a.out, "column.npz")
    tc = time.perf_counter()
    pos, rad = settle_column(BOX, max(H_CHECK + [H_SWEEP]), GRAINS, threads=1)
    np.savez(col_file, pos=pos, rad=rad)
    column_wall = time.perf_counter() - tc
    print(f"column: {pos.shape[0]} particles, {column_wall:.0f} s", flush=True)
    jobs = [(D, H_SWEEP, col_file) for D in DIAMETERS] + [(D_CHECK, H, col_file) for H in H_CHECK]
    with ProcessPoolExecutor(a.workers) as ex:
        res = list(ex.map(_one, jobs))
    for r in res:
        print(f"D={r['diameter_m']:.4f} H={r['fill_height_m']:.3f} W={r['mass_flow_rate_kg_s']:.4f}"
              f" +- {r['mass_flow_rate_fit_se_kg_s']:.4f} kg/s rho_b={r['bulk_density_kg_m3']:.0f}"
              f" n={r['particles']} {r['stop_reason']} {r['run_wall_s']:.0f} s", flush=True)
    rows = res[:len(DIAMETERS)]
    hrows = sorted([r for r in res if r["diameter_m"] == D_CHECK], key=lambda r: r["fill_height_m"])
    f, params = fit([r for r in rows if r["flowed"]])
    wv = np.array([r["mass_flow_rate_kg_s"] for r in hrows])
    f["fill_height_check"] = {"D_m": D_CHECK, "fill_heights_m": [r["fill_height_m"] for r in hrows],
                              "rates_kg_s": wv.tolist(),
                              "rate_se_kg_s": [r["mass_flow_rate_fit_se_kg_s"] for r in hrows],
                              "max_rel_spread": float((wv.max() - wv.min()) / wv.mean())}
    f["wall_s_total"] = time.perf_counter() - t0
    f["column_wall_s"] = column_wall
    f["workers"] = a.workers
    f["machine"] = f"{platform.node()} {platform.machine()} {os.cpu_count()} cores, {platform.python_version()}"
    f["date"] = subprocess.run(["date"], capture_output=True, text=True).stdout.strip()
    import pandas as pd
    write_csv(os.path.join(a.out, "results.csv"), pd.DataFrame(res))
    write_text(os.path.join(a.out, "fit.json"), json.dumps(f, indent=2, default=float) + "\n")
    plot(rows, hrows, params, os.path.join(a.out, "beverloo.png"))
    os.remove(col_file)
    print(json.dumps(f, indent=2, default=float))


if __name__ == "__main__":
    main()

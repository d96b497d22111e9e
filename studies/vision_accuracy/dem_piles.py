"""Vision vs geometry on DEM piles: the rendered-frame check of the vision issue.

Twenty piles are made on our engine by releasing a column of spheres onto a floor (the column
collapses into a cone); the rolling resistance (0.15-0.6), friction (0.4-0.7) and seed vary so the
angles spread. Each final state is
* measured geometrically from the particle positions (``dem.repose.geometric_repose_angle``, side
  view x-z, flank window 20-70 % of the height, the same window the vision pipeline uses; and, for
  comparison, with the former one-point-per-diameter reference ``dem.repose.binned_repose_angle``),
  and
* rendered with ``dem.render`` (side view, 960 x 720, floor visible) and measured by
  ``calib.measure_image`` with the camera's px_per_m.
Writes ``dem_piles.csv`` and ``dem_piles.png`` here; the figures go into README.md.

    python studies/vision_accuracy/dem_piles.py [--piles 20] [--particles 1200]
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np
import pandas as pd

import calib
from dem import ContactLaw, Material, Simulation, geometry
from dem.trials.repose import binned_repose_angle, geometric_repose_angle
from dem.engine.packing import lattice_positions
from dem.engine.psd import UniformRadius
from dem.render import Camera, render_frame

HERE = os.path.dirname(os.path.abspath(__file__))


def make_pile(n: int, mu: float, mu_r: float, seed: int) -> Simulation:
    sim = Simulation((-0.15, -0.15, -0.01), (0.15, 0.15, 0.4), record_every=500, seed=seed)
    grain = sim.add_material(Material("grain", density=1000.0))
    floor = sim.add_material(Material("floor", rigid=True))
    law = ContactLaw("linear", kn=1e4, ks=1e4, restitution=0.3, friction=mu, rolling_friction=mu_r)
    sim.set_contact(grain, grain, law)
    sim.set_contact(grain, floor, ContactLaw("linear", kn=1e4, ks=1e4, restitution=0.3,
                                             friction=0.6, rolling_friction=0.6))
    sim.walls.add(geometry.PLANE, geometry.plane_row((0, 0, 0), (0, 0, 1)), floor)
    r = UniformRadius(0.0015, 0.0025)
    half = 0.02
    spacing = 2.0 * r.largest * 1.05  # the lattice of dem.packing with its default gap
    per_layer = (int((2 * half - 2 * r.largest) / spacing) + 1) ** 2
    height = (int(np.ceil(n / per_layer)) + 1) * spacing + 2 * r.largest
    x = lattice_positions(n, (-half, -half, 0.001), (half, half, 0.001 + height), r.largest, sim.rng)
    sim.add_particles(x, r.sample(n, sim.rng), grain)
    return sim


def settled_pile(k: int, n: int, mu: float, mu_r: float, duration: float, cache: str):
    """Final (pos, rad, ids) of pile ``k`` (m); simulated once, then read from ``cache`` (an npz per
    pile, keyed by its parameters) so the study can be interrupted and resumed, and the
    measurement re-run without the simulation."""
    path = os.path.join(cache, f"pile{k}_n{n}_mu{mu:.6f}_mur{mu_r:.6f}_t{duration:g}.npz")
    if os.path.exists(path):
        d = np.load(path)
        return d["pos"], d["rad"], d["ids"]
    sim = make_pile(n, mu, mu_r, seed=k)
    sim.run(duration=duration)
    os.makedirs(cache, exist_ok=True)
    tmp = path + ".tmp.npz"
    np.savez(tmp, pos=sim.pos, rad=sim.rad, ids=sim.ids)
    os.replace(tmp, path)
    return sim.pos.copy(), sim.rad.copy(), sim.ids.copy()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--piles", type=int, default=20)
    ap.add_argument("--particles", type=int, default=1200)
    ap.add_argument("--duration", type=float, default=0.8, help="simulated s per pile")
    ap.add_argument("--cache", default=os.path.join(os.path.expanduser("~"), ".cache",
                                                    "regolith-anchor", "dem_piles"),
                    help="folder for the settled piles (delete it after an engine change)")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    rows = []
    for k in range(args.piles):
        mu_r = 0.15 + 0.45 * k / max(args.piles - 1, 1)
        mu = float(rng.uniform(0.4, 0.7))
        t0 = time.perf_counter()
        pos, rad, ids = settled_pile(k, args.particles, mu, mu_r, args.duration, args.cache)
        geo = geometric_repose_angle(pos[:, 0], pos[:, 2], rad, 0.2, 0.7)
        bins = binned_repose_angle(pos[:, 0], pos[:, 2], rad, 0.2, 0.7)
        cam = Camera.framing((-0.12, -0.12, -0.01), (0.12, 0.12, 0.08), image_size=(960, 720))
        img = render_frame(pos, rad, cam, floor_z=0.0, ids=ids)
        try:
            vis = calib.measure_image(img, px_per_m=cam.px_per_m).to_dict()
            v_mean, v_l, v_r, err = (vis["repose_angle_deg"], vis["repose_angle_left_deg"],
                                     vis["repose_angle_right_deg"], "")
        except calib.MeasurementError as exc:
            v_mean = v_l = v_r = float("nan")
            err = str(exc)
        rows.append({"pile": k, "friction": mu, "rolling_friction": mu_r,
                     "geometric_deg": geo["mean_deg"], "geometric_left_deg": geo["left_deg"],
                     "geometric_right_deg": geo["right_deg"],
                     "geometric_bins_deg": bins["mean_deg"], "vision_deg": v_mean,
                     "vision_left_deg": v_l, "vision_right_deg": v_r,
                     "error_deg": v_mean - geo["mean_deg"],
                     "error_vs_bins_deg": v_mean - bins["mean_deg"], "vision_error": err,
                     "wall_s": time.perf_counter() - t0})
        print(rows[-1], flush=True)
        if k == args.piles // 2:
            import cv2
            cv2.imwrite(os.path.join(HERE, "dem_pile_example.png"), img)
    df = pd.DataFrame(rows)
    df.to_csv(os.path.join(HERE, "dem_piles.csv.tmp"), index=False)
    os.replace(os.path.join(HERE, "dem_piles.csv.tmp"), os.path.join(HERE, "dem_piles.csv"))
    ok = df.dropna(subset=["error_deg"])
    print(f"piles measured: {len(ok)}/{len(df)}; mean abs error {ok.error_deg.abs().mean():.3f} deg; "
          f"max {ok.error_deg.abs().max():.3f} deg; bias {ok.error_deg.mean():+.3f} deg; against the "
          f"binned reference: mean abs error {ok.error_vs_bins_deg.abs().mean():.3f} deg, bias "
          f"{ok.error_vs_bins_deg.mean():+.3f} deg")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.plot(ok.geometric_deg, ok.vision_deg, "o")
    lim = [min(ok.geometric_deg.min(), ok.vision_deg.min()) - 1, max(ok.geometric_deg.max(), ok.vision_deg.max()) + 1]
    ax.plot(lim, lim, "k--", lw=0.8)
    ax.set_xlabel("geometric angle from particle positions (deg)")
    ax.set_ylabel("vision angle from rendered frame (deg)")
    ax.set_title(f"{len(ok)} DEM piles: MAE {ok.error_deg.abs().mean():.2f} deg")
    fig.tight_layout()
    fig.savefig(os.path.join(HERE, "dem_piles.png"), dpi=100)


if __name__ == "__main__":
    main()

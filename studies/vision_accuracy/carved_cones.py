"""Both angle measurements against a known angle: cones carved out of a settled random bed.

A box (14 x 14 cm) of 14,000 spheres (radii 1.5-2.5 mm, linear kn = ks = 1e4 N/m, friction 0.3,
restitution 0.3) is poured and settled on our engine once (cached). From it, cones of known flank
angle theta and height H are carved: a sphere is kept when it lies wholly below the cone surface
z = H - rho tan(theta) (rho: distance from a randomly shifted axis). Each cone is measured by
``dem.repose.geometric_repose_angle`` (side-view silhouette from the positions) and, rendered by
``dem.render`` (960 x 720), by ``calib.measure_image``; both against theta. This checks the two
measurements of the rendered-pile check against a truth neither of them defines. Expected caveat:
the side-view silhouette of a rough cone is not its surface: near the apex fewer spheres compete
for the outline than near the toe, so the outline sags at the top and the measured angle is a
little flatter than theta for piles only a few diameters high (for both methods alike).

    python studies/vision_accuracy/carved_cones.py [--cache DIR]      # ~6 min with the bed, 2 cores

Writes ``carved_cones.csv`` here (one row per cone and flank).
"""
from __future__ import annotations

import argparse
import math
import os

import numpy as np
import pandas as pd

import calib
from dem import ContactLaw, Material, Simulation, geometry, psd
from dem.engine.packing import lattice_positions
from dem.render import Camera, render_frame
from dem.trials.repose import geometric_repose_angle

HERE = os.path.dirname(os.path.abspath(__file__))
HALF_M = 0.07  # bed half width (m)


def settled_bed(cache: str, n: int = 14000):
    """(pos, rad) of the settled bed (m), made once and cached as an npz."""
    path = os.path.join(cache, f"carve_bed_n{n}.npz")
    if os.path.exists(path):
        d = np.load(path)
        return d["pos"], d["rad"]
    sim = Simulation((-HALF_M, -HALF_M, -0.01), (HALF_M, HALF_M, 0.25), record_every=2000, seed=1)
    grain = sim.add_material(Material("grain", density=1000.0))
    wall = sim.add_material(Material("wall", rigid=True))
    law = ContactLaw("linear", kn=1e4, ks=1e4, restitution=0.3, friction=0.3, rolling_friction=0.0)
    sim.set_contact(grain, grain, law)
    sim.set_contact(grain, wall, law)
    sim.walls.add(geometry.PLANE, geometry.plane_row((0, 0, 0), (0, 0, 1)), wall)
    for normal in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)):
        sim.walls.add(geometry.PLANE, geometry.plane_row(-HALF_M * np.array(normal), normal), wall)
    radii = psd.UniformRadius(0.0015, 0.0025).sample(n, sim.rng)
    sim.add_particles(lattice_positions(n, (-HALF_M, -HALF_M, 0.0), (HALF_M, HALF_M, 0.24), 0.0025,
                                        sim.rng), radii, grain)
    sim.run(duration=0.6, progress=True)
    os.makedirs(cache, exist_ok=True)
    np.savez(path + ".tmp.npz", pos=sim.pos, rad=sim.rad)
    os.replace(path + ".tmp.npz", path)
    return sim.pos.copy(), sim.rad.copy()


def carve(pos, rad, theta_deg, height_m, cx, cy):
    """Spheres wholly below the cone z = H - rho tan(theta) about the axis (cx, cy), recentred."""
    t = math.tan(math.radians(theta_deg))
    rho = np.hypot(pos[:, 0] - cx, pos[:, 1] - cy)
    keep = pos[:, 2] <= height_m - rho * t - rad / math.cos(math.radians(theta_deg))
    p = pos[keep] - np.array([cx, cy, 0.0])
    return p, rad[keep]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cache", default=os.path.join(os.path.expanduser("~"), ".cache",
                                                    "regolith-anchor", "dem_piles"))
    ap.add_argument("--repeats", type=int, default=6, help="cones per (angle, height)")
    args = ap.parse_args()
    pos, rad = settled_bed(args.cache)
    rng = np.random.default_rng(0)
    cam = Camera.framing((-HALF_M, -HALF_M, -0.01), (HALF_M, HALF_M, 0.05), image_size=(960, 720))
    rows = []
    for theta in (20, 25, 30, 35, 40):
        for height in (0.02, 0.03, 0.04):
            if height / math.tan(math.radians(theta)) > HALF_M - 0.008:
                continue  # the cone would not fit in the bed
            for rep in range(args.repeats):
                cx, cy = rng.uniform(-0.004, 0.004, 2)
                p, r = carve(pos, rad, theta, height, cx, cy)
                geo = geometric_repose_angle(p[:, 0], p[:, 2], r, 0.2, 0.7)
                img = render_frame(p, r, cam, floor_z=0.0)
                vis = calib.measure_image(img, px_per_m=cam.px_per_m).to_dict()
                for side in ("left", "right"):
                    rows.append({"theta_deg": theta, "height_m": height, "repeat": rep,
                                 "particles": len(p), "side": side,
                                 "geometric_deg": geo[f"{side}_deg"],
                                 "vision_deg": vis[f"repose_angle_{side}_deg"]})
    df = pd.DataFrame(rows)
    df["geometric_err_deg"] = df.geometric_deg - df.theta_deg
    df["vision_err_deg"] = df.vision_deg - df.theta_deg
    tmp = os.path.join(HERE, "carved_cones.csv.tmp")
    df.to_csv(tmp, index=False)
    os.replace(tmp, os.path.join(HERE, "carved_cones.csv"))
    g = df.groupby(["theta_deg", "height_m"])[["geometric_err_deg", "vision_err_deg"]]
    print(g.agg(["mean", "std"]).round(2).to_string())
    print(f"all flanks ({len(df)}): geometric {df.geometric_err_deg.mean():+.2f} +- "
          f"{df.geometric_err_deg.std():.2f} deg, vision {df.vision_err_deg.mean():+.2f} +- "
          f"{df.vision_err_deg.std():.2f} deg, vision - geometric "
          f"{(df.vision_deg - df.geometric_deg).mean():+.2f} +- "
          f"{(df.vision_deg - df.geometric_deg).std():.2f} deg")


if __name__ == "__main__":
    main()

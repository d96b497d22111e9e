"""Renderer benchmark: one 10,000-particle frame (random bed of 1-2.5 mm spheres, 8 cm wide
side view, floor band and a hopper-like polygon), median of 10 after a warm-up.

    python benchmarks/bench_render.py [--threads N]
"""
import argparse
import time

import numba
import numpy as np

from dem.render import Camera, render_frame


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=None, help="Numba threads (default: all)")
    ap.add_argument("--particles", type=int, default=10_000)
    a = ap.parse_args()
    if a.threads:
        numba.set_num_threads(a.threads)
    rng = np.random.default_rng(0)
    n = a.particles
    pos = np.c_[rng.uniform(-0.04, 0.04, n), rng.uniform(-0.02, 0.02, n), rng.uniform(0.0, 0.06, n)]
    rad = rng.uniform(0.001, 0.0025, n)
    hopper = [{"polygon": np.array([[-0.03, -0.025, 0.07], [0.03, -0.025, 0.07],
                                    [0.005, -0.025, 0.05], [-0.005, -0.025, 0.05]])}]
    print(f"threads = {numba.get_num_threads()}, particles = {n}")
    for size in ((960, 720), (1920, 1080)):
        cam = Camera(center=(0.0, 0.0, 0.03), width_m=0.08, image_size=size)
        kw = dict(walls=hopper, floor_z=0.002, ids=np.arange(n))
        render_frame(pos, rad, cam, **kw)                 # warm-up (JIT / cache load)
        ts = []
        for _ in range(10):
            t0 = time.perf_counter()
            render_frame(pos, rad, cam, **kw)
            ts.append(time.perf_counter() - t0)
        print(f"{size[0]}x{size[1]}: median {np.median(ts):.4f} s  (min {min(ts):.4f} s, "
              f"max {max(ts):.4f} s)")


if __name__ == "__main__":
    main()

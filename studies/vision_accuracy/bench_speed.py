"""Speed benchmark: a 10 s, 1920x1080, 30 fps synthetic hopper video.

Usage:  python studies/vision_accuracy/bench_speed.py [--keep PATH] [--shadow]
Generates the video (not timed), then times ``calib.measure_video`` on it.
``--shadow``: the pile lit from the left, casting a 50 % deep soft shadow beside its
right flank (issue 21), so the shadow removal runs on its full path.
"""

import argparse
import os
import platform
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", ".."))

from calib import measure_video # noqa: E402
from calib.vision.synthetic import Degradations, Scene, write_video  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--keep", default=None, help="path to keep the generated video")
    ap.add_argument("--shadow", action="store_true", help="a cast shadow beside the right flank")
    ap.add_argument("--reuse", action="store_true", help="with --keep: reuse the kept video if it exists")
    a = ap.parse_args()
    sh = dict(cast_shadow=0.5, cast_shadow_dx=0.1, cast_shadow_dy=0.2, cast_shadow_soft=0.06,
              cast_shadow_stretch=1.4, lighting_dir=-1.0, self_shade=0.15) if a.shadow else {}
    d = tempfile.mkdtemp()
    path = a.keep or os.path.join(d, "bench_1080p30_10s.mp4")
    t0 = time.perf_counter()
    if not (a.reuse and a.keep and os.path.exists(path)):
        write_video(path, Scene(width=1920, height=1080, angle_left_deg=31, angle_right_deg=35, rig=True),
                    Degradations(tilt_deg=2.0, lighting=0.3, noise_sigma=4.0, **sh), fps=30, n_frames=300,
                    onset_frame=30, end_frame=200)
    tg = time.perf_counter() - t0
    t0 = time.perf_counter()
    r = measure_video(path)
    tm = time.perf_counter() - t0
    t0 = time.perf_counter()
    measure_video(path, shadows=False)  # the same without the shadow stage (its cost, same load)
    t_off = time.perf_counter() - t0
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, python {platform.python_version()}")
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")
    print(f"generate: {tg:.1f} s;  measure 300 frames 1080p: {tm:.2f} s  (limit 10 s); "
          f"without the shadow stage: {t_off:.2f} s")
    print(f"angle {r.repose_angle_deg:.2f} (L {r.repose_angle_left_deg:.2f} / R {r.repose_angle_right_deg:.2f}), "
          f"onset {r.flow_onset_s:.3f} s end {r.flow_end_s:.3f} s")
    print(f"shadow check: {r.shadow_check}; warnings: {r.warnings}")
    if not a.keep:
        os.remove(path)
    return 0 if tm <= 10 else 1


if __name__ == "__main__":
    sys.exit(main())

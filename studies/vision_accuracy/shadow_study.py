"""Shadow study (issue 21): hopper videos lit from one side, the pile casting its own shadow.

Usage:  python studies/vision_accuracy/shadow_study.py [--quick] [--audit DIR] [--stills]

A seeded set of synthetic videos (``clips()``): flank angles 20-43 deg (the two flanks
of one pile within 3 deg, as from a centred outlet), the lamp on the left or the
right (the cast shadow on the other side, onto the backdrop and the floor), hard
(penumbra 1.5 % of the pile height) or soft (6-9 %), 35-65 % deep, three lamp
azimuths (shadow stretch 1.2 / 1.4 / 1.6) and two elevations (shadow displaced down
by 10 / 25 % of the pile height), the lighting gradient brighter on the lamp's side,
the flank away from the lamp 15 % darker, with the realistic camera degradations
(tilt 3 deg, keystone 3 %, lighting gradient 35 %, a static rig shadow band,
noise sd 6, JPEG q60 before the codec, stream blur), landscape 960x540 or portrait
540x960, 25-60 fps, mp4v or MJPG; dark material (the shadow has the material's
polarity) in 20 clips, light material in 4.  Each clip is measured with the
shadow removal (``shadows=True``, shipped) and without it (``shadows=False``, the
previous segmentation; the flank checks and the widened uncertainty act in both).

Writes shadow.csv (one row per clip, flank and setting) next to this script,
atomically, and prints per setting: mean absolute flank error, worst flank, worst
unflagged flank, flanks flagged and clips whose uncertainty covers the error.
``--quick``: the first 6 clips only.  ``--audit DIR``: write each audit image there.
``--stills``: instead, the settled frame of each clip as a still (``calib.measure_image``,
background from the illumination model: no empty-rig frame), written to shadow_stills.csv.
"""

import argparse
import os
import sys
import tempfile
import time

import numpy as np
import pandas as pd

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", ".."))

from calib import MeasurementError, measure_image, measure_video # noqa: E402
from calib.vision.measure import atomic_write_bytes, write_audit  # noqa: E402
from calib.vision.synthetic import Degradations, Scene, render_still, write_video  # noqa: E402


def clips(n=24, seed=21):
    """The study's clip list: (name, Scene, Degradations, fps, extension)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        side = 1 if i % 2 == 0 else -1  # +1: lamp on the left, shadow on the right
        soft = 0.015 if (i // 2) % 2 == 0 else float(rng.choice([0.06, 0.09]))
        depth = float([0.35, 0.5, 0.65][(i // 4) % 3])
        stretch = float([1.2, 1.4, 1.6][i % 3])
        dy = float([0.1, 0.25][(i // 3) % 2])
        a = float(rng.uniform(20, 43))
        b = float(np.clip(a + rng.uniform(-3, 3), 20, 43))
        portrait = i % 5 == 4
        mat = "light" if i % 6 == 5 else "dark"
        fps = float([25, 30, 50, 60][i % 4])
        ext = ".avi" if i % 4 == 3 else ".mp4"
        W, H = (540, 960) if portrait else (960, 540)
        sc = Scene(width=W, height=H, angle_left_deg=a, angle_right_deg=b, rig=True, material=mat, seed=300 + i)
        deg = Degradations.realistic(cast_shadow=depth, cast_shadow_dx=0.1 * side,
                                     cast_shadow_dy=dy, cast_shadow_soft=soft, cast_shadow_stretch=stretch,
                                     lighting_dir=-side, self_shade=0.15)
        name = f"c{i:02d}_{'R' if side > 0 else 'L'}shadow_d{depth:.2f}_s{soft:.3f}_x{stretch:.1f}_{mat}"
        out.append((name, sc, deg, fps, ext))
    return out


def measure_clip(path, t, name, shadows, audit_dir=None):
    rows = []
    try:
        r = measure_video(path, shadows=shadows) if isinstance(path, str) else measure_image(path, shadows=shadows)
        if audit_dir:
            write_audit(r, audit_dir, f"{name}_{'on' if shadows else 'off'}")
        res = {"left": r.repose_angle_left_deg, "right": r.repose_angle_right_deg}
        flagged = {s: any(w.startswith(s + " flank:") for w in r.warnings) for s in res}
        disagree = any(w.startswith("flanks differ") for w in r.warnings)
        fail, unc, status = "", r.repose_angle_uncertainty_deg, r.shadow_check
        mean_err = r.repose_angle_deg - t["repose_angle_deg"]
    except MeasurementError as e:
        res, flagged, disagree, fail, unc, status, mean_err = {}, {}, False, str(e), np.nan, "", np.nan
    for side in ("left", "right"):
        true = t[f"repose_angle_{side}_deg"]
        m = res.get(side, np.nan)
        rows.append(dict(clip=name, shadows="on" if shadows else "off", side=side, true_deg=true, measured_deg=m,
                         error_deg=m - true, flagged=bool(flagged.get(side, False) or disagree),
                         mean_err_deg=mean_err, uncertainty_deg=unc, shadow_check=status, failure=fail))
    return rows


def summarise(df):
    out = []
    for key, g in df.groupby("shadows", sort=False):
        e = g["error_deg"].abs()
        unf = g[~g["flagged"]]["error_deg"].abs()
        per_clip = g.groupby("clip").first()
        covered = (per_clip["mean_err_deg"].abs() <= 2 * per_clip["uncertainty_deg"]).mean()
        out.append(dict(shadows=key, flanks=len(g), mae_deg=e.mean(), worst_deg=e.max(),
                        worst_unflagged_deg=unf.max() if len(unf) else np.nan, flanks_flagged=int(g["flagged"].sum()),
                        flanks_over_3deg_unflagged=int((unf > 3).sum()), failures=int((g["failure"] != "").sum() // 2),
                        clips_mean_within_2u=covered))
    return pd.DataFrame(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--audit", default=None)
    ap.add_argument("--stills", action="store_true")
    a = ap.parse_args()
    d = tempfile.mkdtemp()
    rows = []
    todo = clips()[:6] if a.quick else clips()
    if a.stills:
        for name, sc, deg, fps, ext in todo:
            img, t = render_still(sc, deg)
            for shadows in (True, False):
                rows += measure_clip(img, t, name, shadows, a.audit)
        df = pd.DataFrame(rows)
        atomic_write_bytes(os.path.join(HERE, "shadow_stills.csv"), df.to_csv(index=False, float_format="%.4f").encode())
        print(summarise(df).to_string(index=False, float_format=lambda x: f"{x:.2f}"))
        return 0
    for name, sc, deg, fps, ext in todo:
        p = os.path.join(d, name + ext)
        t = write_video(p, sc, deg, fps=fps, n_frames=48, onset_frame=8, end_frame=30)
        t0 = time.perf_counter()
        for shadows in (True, False):
            rows += measure_clip(p, t, name, shadows, a.audit)
        os.remove(p)
        on = [r for r in rows[-4:] if r["shadows"] == "on"]
        print(f"{name}: " + "  ".join(f"{r['side'][0].upper()} {r['error_deg']:+.2f}{'*' if r['flagged'] else ''}"
                                      for r in on) + f"  ({time.perf_counter() - t0:.1f} s)", flush=True)
    df = pd.DataFrame(rows)
    if not a.quick:
        atomic_write_bytes(os.path.join(HERE, "shadow.csv"), df.to_csv(index=False, float_format="%.4f").encode())
    print(summarise(df).to_string(index=False, float_format=lambda x: f"{x:.2f}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())

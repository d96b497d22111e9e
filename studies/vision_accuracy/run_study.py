"""Accuracy study: flank angles 20-50 deg x degradations x material polarity.

Usage:  python studies/vision_accuracy/run_study.py
Writes accuracy.csv (one row per flank) and accuracy.png (abs error vs
angle, one line per condition) next to this script, atomically, and prints
mean / max absolute error per condition.  Synthetic stills, 960x540.
Also writes flow.csv: onset/end frame errors on 18 small videos
(24/30/60 fps x mp4v/MJPG x clean/combined/combined-portrait).
"""

import io
import os
import sys

import numpy as np
import pandas as pd

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", ".."))

from calib import MeasurementError, measure_image  # noqa: E402
from calib.measure import atomic_write_bytes  # noqa: E402
from calib.synthetic import Degradations, Scene, render_still  # noqa: E402

CONDITIONS = {
    "clean": Degradations(),
    "tilt 3deg": Degradations(tilt_deg=3.0),
    "perspective 3%": Degradations(perspective=0.03),
    "lighting 35%": Degradations(lighting=0.35),
    "shadow 30%": Degradations(shadow=0.3),
    "noise sd6": Degradations(noise_sigma=6.0),
    "jpeg q60": Degradations(jpeg_quality=60),
    "portrait": Degradations(portrait=True),
    "combined": Degradations.realistic(),
    "combined portrait": Degradations.realistic(portrait=True),
    "perspective 2%": Degradations(perspective=0.02),
    "combined portrait persp 2%": Degradations.realistic(portrait=True, perspective=0.02),
}
ANGLES = [20, 25, 30, 35, 40, 45, 50]


def flow_study():
    """Onset/end frame errors on small synthetic videos (fps x codec x degradation)."""
    import tempfile
    from calib import measure_video
    from calib.synthetic import write_video
    rows = []
    d = tempfile.mkdtemp()
    i = 0
    for fps in (24, 30, 60):
        for ext in (".mp4", ".avi"):
            for dname, deg in (("clean", Degradations()), ("combined", Degradations.realistic()),
                               ("combined portrait", Degradations.realistic(portrait=True))):
                i += 1
                on, end, n = 6 + i % 5, 30 + i % 7, 50
                p = os.path.join(d, f"v{i}{ext}")
                t = write_video(p, Scene(width=480, height=270, angle_left_deg=25 + i % 20, angle_right_deg=30,
                                         rig=True, material="dark" if i % 2 else "light", seed=i),
                                deg, fps=fps, n_frames=n, onset_frame=on, end_frame=end)
                try:
                    r = measure_video(p)
                    eo = round(r.flow_onset_s * fps) - on
                    ee = round(r.flow_end_s * fps) - end
                    ea = r.repose_angle_deg - t["repose_angle_deg"]
                    fail = ""
                except MeasurementError as e:
                    eo = ee = ea = np.nan
                    fail = str(e)
                os.remove(p)
                rows.append(dict(fps=fps, codec=ext, condition=dname, onset_err_frames=eo, end_err_frames=ee,
                                 mean_angle_err_deg=ea, failure=fail))
    df = pd.DataFrame(rows)
    atomic_write_bytes(os.path.join(HERE, "flow.csv"), df.to_csv(index=False, float_format="%.4f").encode())
    print(df.to_string())
    return df


def main():
    fdf = flow_study()
    rows = []
    for cname, deg in CONDITIONS.items():
        for mat in ("dark", "light"):
            for i, a in enumerate(ANGLES):
                b = ANGLES[(i + 3) % len(ANGLES)]  # asymmetric partner flank
                sc = Scene(angle_left_deg=a, angle_right_deg=b, material=mat, rig=True, seed=100 + i)
                img, t = render_still(sc, deg)
                try:
                    r = measure_image(img)
                    ml, mr, err = r.repose_angle_left_deg, r.repose_angle_right_deg, ""
                except MeasurementError as e:
                    ml = mr = np.nan
                    err = str(e)
                for side, true, meas in (("left", a, ml), ("right", b, mr)):
                    rows.append(dict(condition=cname, material=mat, side=side, true_deg=true, measured_deg=meas,
                                     error_deg=meas - true, failure=err))
    df = pd.DataFrame(rows)
    atomic_write_bytes(os.path.join(HERE, "accuracy.csv"), df.to_csv(index=False, float_format="%.4f").encode())
    summ = df.groupby("condition", sort=False)["error_deg"].agg(
        mean_abs=lambda e: np.abs(e).mean(), max_abs=lambda e: np.abs(e).max(), n="count")
    print(summ.to_string(float_format=lambda x: f"{x:.3f}"))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for cname in CONDITIONS:
        s = df[df.condition == cname].groupby("true_deg")["error_deg"].apply(lambda e: np.abs(e).max())
        ax[0].plot(s.index, s.values, marker="o", label=cname)
    ax[0].axhline(0.5, color="k", ls=":", lw=1)
    ax[0].axhline(1.5, color="k", ls="--", lw=1)
    ax[0].set_xlabel("true flank angle (deg)")
    ax[0].set_ylabel("max |error| (deg), both materials")
    ax[0].legend(fontsize=7)
    ax[1].bar(range(len(summ)), summ["max_abs"], label="max")
    ax[1].bar(range(len(summ)), summ["mean_abs"], label="mean")
    ax[1].set_xticks(range(len(summ)))
    ax[1].set_xticklabels(summ.index, rotation=60, ha="right", fontsize=7)
    ax[1].axhline(1.5, color="k", ls="--", lw=1)
    ax[1].set_ylabel("|error| (deg)")
    ax[1].legend()
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    atomic_write_bytes(os.path.join(HERE, "accuracy.png"), buf.getvalue())
    return 0 if (df["failure"].fillna("").eq("").all() and fdf["failure"].eq("").all()) else 1


if __name__ == "__main__":
    sys.exit(main())

"""Accuracy study: flank angles 20-50 deg x degradations x material polarity.

Usage:  python studies/vision_accuracy/run_study.py
Writes accuracy.csv (one row per flank) and accuracy.png (abs error vs
angle, one line per condition) next to this script, atomically, and prints
mean / max absolute error per condition.  Synthetic stills, 960x540.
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
}
ANGLES = [20, 25, 30, 35, 40, 45, 50]


def main():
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
    return 0 if df["failure"].eq("").all() else 1


if __name__ == "__main__":
    sys.exit(main())

"""Accuracy study: flank angles 20-50 deg x degradations x material polarity.

Usage:  python studies/vision_accuracy/run_study.py
Writes accuracy.csv (one row per flank and per perspective setting: the
pipeline as shipped, ``perspective=on``, and with the keystone correction
disabled, ``off``, on the same images) and accuracy.png (max abs error vs
angle, one line per condition; bars per condition, on and off) next to this
script, atomically, and prints mean / max absolute error per condition.
Synthetic stills, 960x540 (540x960 portrait).  Every still is also measured
with ``object_width_m`` = the hopper rim's true width: scale.csv gives the
error of px_per_m (hopper rim) and of the pile height in metres.
Also writes flow.csv: onset/end frame errors on 18 small videos
(24/30/60 fps x mp4v/MJPG x clean/combined/combined-portrait), with the
hopper-rim scale error.
"""

import io
import os
import sys

import numpy as np
import pandas as pd

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", ".."))

from calib import MeasurementError, ScaleNotFoundError, measure_image # noqa: E402
from calib.vision.measure import atomic_write_bytes  # noqa: E402
from calib.vision.synthetic import Degradations, Scene, render_still  # noqa: E402

PINHOLE = dict(perspective=0.0, camera_pitch_deg=4.0, camera_yaw_deg=3.0, focal_frac=1.0)
CONDITIONS = {  # name: Degradations, or (Degradations, rig in view)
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
    "pinhole pitch5 yaw4 f0.9": Degradations(camera_pitch_deg=5.0, camera_yaw_deg=4.0, focal_frac=0.9),
    "pinhole portrait": Degradations(portrait=True, camera_pitch_deg=5.0, camera_yaw_deg=4.0, focal_frac=0.9),
    "combined pinhole": Degradations.realistic(**PINHOLE),
    "combined pinhole portrait": Degradations.realistic(portrait=True, **PINHOLE),
    "combined no rig": (Degradations.realistic(), False),
    "combined portrait no rig": (Degradations.realistic(portrait=True), False),
}
ANGLES = [20, 25, 30, 35, 40, 45, 50]


def flow_study():
    """Onset/end frame errors on small synthetic videos (fps x codec x degradation)."""
    import tempfile
    from calib import measure_video
    from calib.vision.synthetic import write_video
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
                sfail = ""
                try:
                    try:
                        r = measure_video(p, object_width_m=t["hopper_rim_width_m"])
                    except ScaleNotFoundError as e:  # the angle and the timing do not need the scale
                        sfail = str(e)
                        r = measure_video(p)
                    eo = round(r.flow_onset_s * fps) - on
                    ee = round(r.flow_end_s * fps) - end
                    ea = r.repose_angle_deg - t["repose_angle_deg"]
                    es = 100 * (r.px_per_m / t["px_per_m"] - 1) if r.px_per_m else np.nan
                    fail = ""
                except MeasurementError as e:
                    eo = ee = ea = es = np.nan
                    fail = str(e)
                os.remove(p)
                rows.append(dict(fps=fps, codec=ext, condition=dname, onset_err_frames=eo, end_err_frames=ee,
                                 mean_angle_err_deg=ea, rim_scale_err_pct=es, failure=fail, scale_failure=sfail))
    df = pd.DataFrame(rows)
    atomic_write_bytes(os.path.join(HERE, "flow.csv"), df.to_csv(index=False, float_format="%.4f").encode())
    print(df.to_string())
    return df


def main():
    fdf = flow_study()
    rows, srows = [], []
    for cname, cond in CONDITIONS.items():
        deg, rig = cond if isinstance(cond, tuple) else (cond, True)
        for mat in ("dark", "light"):
            for i, a in enumerate(ANGLES):
                b = ANGLES[(i + 3) % len(ANGLES)]  # asymmetric partner flank
                sc = Scene(angle_left_deg=a, angle_right_deg=b, material=mat, rig=rig, seed=100 + i)
                img, t = render_still(sc, deg)
                for persp in ("on", "off"):
                    serr = ""
                    try:
                        try:
                            r = measure_image(img, perspective=persp == "on",
                                              object_width_m=t["hopper_rim_width_m"] if persp == "on" else None)
                        except ScaleNotFoundError as e:  # the angle does not need the scale
                            serr = str(e)
                            r = measure_image(img, perspective=persp == "on")
                        ml, mr, err, st = r.repose_angle_left_deg, r.repose_angle_right_deg, "", r.perspective
                    except MeasurementError as e:
                        ml = mr = np.nan
                        err, st, r = str(e), "", None
                    for side, true, meas in (("left", a, ml), ("right", b, mr)):
                        rows.append(dict(condition=cname, perspective=persp, material=mat, side=side, true_deg=true,
                                         measured_deg=meas, error_deg=meas - true, correction=st, failure=err))
                    if persp == "on":
                        h_m = t["pile_height_px"] / t["px_per_m"]
                        ok = r is not None and r.px_per_m is not None
                        srows.append(dict(condition=cname, material=mat, true_deg=a,
                                          px_per_m_true=t["px_per_m"], px_per_m=r.px_per_m if ok else np.nan,
                                          scale_err_pct=100 * (r.px_per_m / t["px_per_m"] - 1) if ok else np.nan,
                                          height_m_err_pct=100 * (r.pile_height_m / h_m - 1) if ok else np.nan,
                                          failure=serr or err))
    df = pd.DataFrame(rows)
    atomic_write_bytes(os.path.join(HERE, "accuracy.csv"), df.to_csv(index=False, float_format="%.4f").encode())
    sdf = pd.DataFrame(srows)
    atomic_write_bytes(os.path.join(HERE, "scale.csv"), sdf.to_csv(index=False, float_format="%.4f").encode())
    summ = df.groupby(["condition", "perspective"], sort=False)["error_deg"].agg(
        mean=lambda e: e.mean(), mean_abs=lambda e: np.abs(e).mean(), max_abs=lambda e: np.abs(e).max(), n="count")
    summ = summ.unstack("perspective").reindex(list(CONDITIONS))
    print(summ.to_string(float_format=lambda x: f"{x:.3f}"))
    ss = sdf.groupby("condition", sort=False)[["scale_err_pct", "height_m_err_pct"]].agg(
        lambda e: np.abs(e).max())
    print("max |error| of the hopper-rim scale and of the pile height in m (%):")
    print(ss.to_string(float_format=lambda x: f"{x:.2f}"))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    on = df[df.perspective == "on"]
    for cname in CONDITIONS:
        sel = on[on.condition == cname].groupby("true_deg")["error_deg"].apply(lambda e: np.abs(e).max())
        ax[0].plot(sel.index, sel.values, marker="o", label=cname)
    ax[0].axhline(0.5, color="k", ls=":", lw=1)
    ax[0].axhline(1.5, color="k", ls="--", lw=1)
    ax[0].set_xlabel("true flank angle (deg)")
    ax[0].set_ylabel("max |error| (deg), both materials, perspective on")
    ax[0].legend(fontsize=6)
    x = np.arange(len(summ))
    ax[1].bar(x - 0.2, summ[("max_abs", "off")], 0.4, label="max, correction off", color="0.7")
    ax[1].bar(x + 0.2, summ[("max_abs", "on")], 0.4, label="max, correction on")
    ax[1].bar(x + 0.2, summ[("mean_abs", "on")], 0.4, label="mean, correction on")
    ax[1].set_xticks(x)
    ax[1].set_xticklabels(summ.index, rotation=60, ha="right", fontsize=7)
    ax[1].axhline(1.5, color="k", ls="--", lw=1)
    ax[1].set_ylabel("|error| (deg)")
    ax[1].legend(fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    atomic_write_bytes(os.path.join(HERE, "accuracy.png"), buf.getvalue())
    return 0 if (df["failure"].fillna("").eq("").all() and fdf["failure"].fillna("").eq("").all()) else 1


if __name__ == "__main__":
    sys.exit(main())

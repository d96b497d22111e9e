"""``calib`` command line.  Subcommands are registered in ``SUBCOMMANDS``:
each is a pair (add_arguments(parser), run(args) -> int).  Later issues add
``fit`` and ``report`` the same way.

Errors the pipeline diagnoses (:class:`calib.errors.MeasurementError`) are
printed as one line on stderr and give exit code 2 (as do argparse usage
errors); ``main`` returns the exit code.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from .errors import MeasurementError

__all__ = ["main", "SUBCOMMANDS"]


def _add_measure(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--video", metavar="FILE", help="hopper-test video (MP4/AVI/...)")
    src.add_argument("--image", metavar="FILE", help="still image of the settled pile")
    p.add_argument("--px-per-m", type=float, default=None, help="known scale, pixels per metre")
    p.add_argument("--marker-size-m", type=float, default=None, help="side of an ArUco marker in view (m)")
    p.add_argument("--object-width-m", type=float, default=None,
                   help="outer width of the hopper's top rim (m): scale from its width measured in the frame")
    p.add_argument("--aruco-dict", default="DICT_4X4_50", help="ArUco dictionary name (default DICT_4X4_50)")
    p.add_argument("--require-scale", action="store_true", help="fail if no metric scale can be found")
    p.add_argument("--fps", type=float, default=None, help="override the video's frame rate")
    p.add_argument("--window", type=float, nargs=2, default=(0.2, 0.7), metavar=("LO", "HI"),
                   help="flank height window as fractions of pile height (default 0.2 0.7)")
    p.add_argument("--no-perspective", action="store_true",
                   help="do not correct the camera's keystone from the frame's vertical/horizontal edges")
    p.add_argument("--no-shadows", action="store_true",
                   help="do not look for the pile's cast shadow (hue/texture cues) in the segmentation")
    p.add_argument("--flank-scatter-deg", type=float, default=None, metavar="DEG",
                   help="normal difference between the two flanks (deg, default 5); beyond it the "
                        "uncertainty is widened and a warning given")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--out", metavar="DIR", help="write the audit image and JSON into DIR")


def _run_measure(a: argparse.Namespace) -> int:
    from .measure import measure_file, write_audit

    lo, hi = a.window
    if not (0 <= lo < hi <= 1):
        raise MeasurementError(f"invalid --window {lo} {hi}: need 0 <= LO < HI <= 1")
    kw = dict(px_per_m=a.px_per_m, marker_size_m=a.marker_size_m, object_width_m=a.object_width_m,
              aruco_dict=a.aruco_dict, require_scale=a.require_scale, window=(lo, hi), perspective=not a.no_perspective,
              shadows=not a.no_shadows)
    if a.flank_scatter_deg is not None:
        if not a.flank_scatter_deg > 0:
            raise MeasurementError(f"invalid --flank-scatter-deg {a.flank_scatter_deg}: need > 0")
        kw["flank_scatter_deg"] = a.flank_scatter_deg
    if a.video:
        res = measure_file(a.video, "video", fps=a.fps, **kw)
        stem = os.path.splitext(os.path.basename(a.video))[0]
    else:
        res = measure_file(a.image, "image", **kw)
        stem = os.path.splitext(os.path.basename(a.image))[0]
    d = res.to_dict()
    if a.out:
        write_audit(res, a.out, stem)
    if a.json:
        print(json.dumps(d, indent=2, allow_nan=False))
    else:
        print(f"angle of repose: {d['repose_angle_deg']:.2f} +- {d['repose_angle_uncertainty_deg']:.2f} deg "
              f"(left {d['repose_angle_left_deg']:.2f}, right {d['repose_angle_right_deg']:.2f})")
        print(f"pile: height {d['pile_height_px']:.1f} px, base {d['pile_base_width_px']:.1f} px"
              + (f" ({d['pile_height_m']:.4f} m, {d['pile_base_width_m']:.4f} m; scale {d['scale_source']})" if d["px_per_m"] else ""))
        for w in d["warnings"]:
            print(f"warning: {w}")
        if d["flowed"]:
            print(f"flow: onset {d['flow_onset_s']:.3f} s, end {d['flow_end_s']:.3f} s, "
                  f"duration {d['discharge_duration_s']:.3f} s; frames used {d['frames_used']}")
    return 0


def _add_fit(p):
    from .fit import add_fit_arguments
    add_fit_arguments(p)


def _run_fit(a):
    from .fit import run_fit
    return run_fit(a)


def _add_worker(p):
    from .fit import add_worker_arguments
    add_worker_arguments(p)


def _run_worker(a):
    from .fit import run_worker
    return run_worker(a)


def _add_report(p):
    from .report import add_report_arguments
    add_report_arguments(p)


def _run_report(a):
    from .report import run_report
    return run_report(a)


SUBCOMMANDS = {
    "measure": ("measure a hopper-test video or still", _add_measure, _run_measure),
    "fit": ("fit DEM contact parameters to a hopper-test video (optuna study)", _add_fit, _run_fit),
    "worker": ("join a calibration study in a shared storage and run its trials", _add_worker, _run_worker),
    "report": ("write an HTML report of a calibration study", _add_report, _run_report),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="calib", description="Hopper-test calibration tools")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, (help_, add, _) in SUBCOMMANDS.items():
        add(sub.add_parser(name, help=help_, description=help_))
    return p


def main(argv=None) -> int:
    # FFmpeg's own log lines ("moov atom not found") would break the one-line error contract
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    a = build_parser().parse_args(argv)
    _, _, run = SUBCOMMANDS[a.command]
    import cv2

    try:
        return run(a)
    except (MeasurementError, cv2.error) as e:
        msg = " ".join(str(e).split())
        if isinstance(e, cv2.error):
            msg = f"OpenCV could not process the input: {msg[:200]}"
        sys.stderr.write(f"calib {a.command}: error: {msg}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"calib {a.command}: interrupted\n")
        return 130
    except BrokenPipeError:  # e.g. `calib measure ... --json | head`
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())

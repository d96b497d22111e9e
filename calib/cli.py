"""``calib`` command line.  Subcommands are registered in ``SUBCOMMANDS``: each is
(help, add_arguments(parser), run(args) -> int); ``run`` turns the parsed flags into the
config object of the library function it calls.

Errors the pipeline diagnoses (:class:`calib.errors.MeasurementError`) are
printed as one line on stderr and give exit code 2 (as do argparse usage
errors); ``main`` returns the exit code.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from calib.errors import MeasurementError
from dem.util.cli import HelpWithDefaults, package_version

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
    from calib.vision.measure import measure_file, write_audit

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
    p.add_argument("--video", metavar="FILE", help="hopper-test video: the targets are measured on it")
    p.add_argument("--target", action="append", default=[], metavar="NAME=V[+-TOL]",
                   help="a target given directly (repose_deg, discharge_s, opening_m, no_flow_opening_m); repeatable")
    p.add_argument("--targets", metavar="JSON", help="targets from a JSON file")
    p.add_argument("--opening", type=float, default=0.032, metavar="M", help="outlet at which it flowed (m, default 0.032)")
    p.add_argument("--no-flow-opening", type=float, default=None, metavar="M",
                   help="outlet at which it did not flow (m; the seed: 0.013)")
    p.add_argument("--tolerance", type=float, default=1.0, metavar="DEG",
                   help="base tolerance on the repose angle (deg, default 1); the video's uncertainty adds to it")
    p.add_argument("--card-in", "--card", dest="card_in", metavar="F", help="input card (sizes, density, fixed values); default: "
                   "<video stem>_card_in.json beside the video if present, else the seed card")
    p.add_argument("--card-out", metavar="F", help="write the fitted card here")
    _common(p)
    p.add_argument("--study", metavar="NAME", default=None, help="study name (default: derived from the targets)")
    p.add_argument("--scale", choices=["paper", "quick"], default=None,
                   help="paper: the seed's radii; quick: radii x2, for a fit in minutes (default paper, with a "
                        "note: a later version defaults to quick, as dem fill and dem anchor)")
    p.add_argument("--seed", type=int, default=0, help="seed of the fills and of the sampler")
    p.add_argument("--repeats", type=int, default=3, help="seeds (fills) averaged for promising trials (default 3)")
    p.add_argument("--flow-votes", type=int, default=5, metavar="N",
                   help="fills that vote on 'flows' when the first one jams (odd, default 5)")
    p.add_argument("--sampler", choices=["tpe", "cmaes", "random"], default="tpe", help="optuna sampler")
    p.add_argument("--param", action="append", default=[], metavar="NAME=LO:HI[:log]",
                   help="override a range, or NAME=fixed to keep the card value; repeatable")
    p.add_argument("--rolling", action="store_true", help="also search the rolling resistance (--model bonded)")
    p.add_argument("--model", choices=["bonded", "cohesive"], default="bonded",
                   help="search-space preset: bonded (contact bonds, friction, stiffness: the seed's) or "
                        "cohesive (SJKR cohesion, rolling, friction; no bonds), see calib/fit/space.py")
    p.add_argument("--no-reach-check", action="store_true",
                   help="skip the corner trials that check, before the study, that the model reaches the target angle")
    p.add_argument("--charge-mass-kg", type=float, default=None, metavar="KG",
                   help="mass weighed into the hopper (kg): the film's mean discharge rate (charge / "
                        "duration) becomes a target in place of the duration; refused when it contradicts "
                        "what the outlet can pass (Beverloo)")
    p.add_argument("--enqueue", action="append", default=[], metavar="CARD",
                   help="try this card's contact values first (e.g. a previous calibration); repeatable")


def _common(p):
    p.add_argument("--storage", metavar="URL", default=None,
                   help="optuna RDB URL (default sqlite:///calibration.db); postgresql://... to share")
    p.add_argument("--trials", type=int, default=None, help="finished trials the study should hold (default 40)")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="stop starting trials after S seconds (default 2700 paper, 540 quick)")
    p.add_argument("--heartbeat", type=int, default=30, metavar="S", help="trial heartbeat interval (s)")
    p.add_argument("--grace", type=int, default=None, metavar="S", help="heartbeat grace period (s, default 2x heartbeat)")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.add_argument("--json", action="store_true",
                   help="print the result (study, counts, best trial) as JSON on stdout; progress goes to stderr")


def _add_worker(p):
    _common(p)
    p.add_argument("--study", metavar="NAME", default=None, help="study to join (default: the only one)")
    p.add_argument("--seed", type=int, default=None, help="sampler seed (default: from the process id)")


def _run_fit(a):
    from calib.fit.config import FitConfig
    from calib.fit.study import run_fit
    from dem.util.cli import scale_given_or
    a.scale = scale_given_or(a.scale, "paper", "calib fit", note=not a.quiet)
    return run_fit(FitConfig.from_namespace(a))


def _run_worker(a):
    from calib.fit.config import WorkerConfig
    from calib.fit.study import run_worker
    return run_worker(WorkerConfig.from_namespace(a))


def _add_report(p):
    p.add_argument("--storage", metavar="URL", default=None, help="optuna RDB URL (default sqlite:///calibration.db)")
    p.add_argument("--study", metavar="NAME", default=None, help="study (default: the only one)")
    p.add_argument("--out", metavar="DIR", required=True, help="output folder (index.html + PNGs)")
    p.add_argument("--json", action="store_true", help="print {study, report, trials} as JSON instead of a line")


def _run_report(a):
    from calib.report import run_report
    return run_report(a.storage, a.study, a.out, as_json=a.json)


def _add_gap(p):
    from calib.gap.cli import add_arguments
    add_arguments(p)


def _run_gap(a):
    from calib.gap.cli import run
    return run(a)


SUBCOMMANDS = {
    "measure": ("measure a hopper-test video or still", _add_measure, _run_measure),
    "fit": ("fit DEM contact parameters to a hopper-test video (optuna study)", _add_fit, _run_fit),
    "worker": ("join a calibration study in a shared storage and run its trials", _add_worker, _run_worker),
    "report": ("write an HTML report of a calibration study", _add_report, _run_report),
    "gap": ("diagnose the gap between measured and simulated anchor forces (calib gap [selfcheck|worker])",
            _add_gap, _run_gap),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="calib", description="Hopper-test calibration tools: measure footage, fit DEM "
                "contact parameters to it, report the fit")
    p.add_argument("--version", action="version", version=f"%(prog)s {package_version()}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, (help_, add, _) in SUBCOMMANDS.items():
        add(sub.add_parser(name, help=help_, description=help_,
                           formatter_class=HelpWithDefaults))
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

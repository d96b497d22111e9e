"""The ``dem`` command line: ``dem impact`` here, the trials in :mod:`dem.cli.commands`.

Bad input gives a one-line message on stderr and exit code 2 (no traceback), before any work:
an output folder is created and tested first; a simulation that fails (non-finite state) also
ends in one line, exit code 3.
"""
from __future__ import annotations

import argparse
import json
import sys


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def _add_impact(sub):
    p = sub.add_parser("impact", help="single sphere-wall or sphere-sphere impact (contact-law check)")
    p.add_argument("--model", choices=["hertz", "linear"], required=True, help="contact law")
    p.add_argument("--target", choices=["wall", "sphere"], required=True,
                   help="a rigid flat wall, or an identical sphere approaching head-on")
    p.add_argument("--radius", type=float, required=True, help="sphere radius (m)")
    p.add_argument("--density", type=float, required=True, help="kg/m3")
    p.add_argument("--youngs", type=float, help="Young's modulus (Pa), hertz")
    p.add_argument("--poisson", type=float, default=0.3, help="Poisson ratio, hertz")
    p.add_argument("--kn", type=float, help="normal stiffness (N/m), linear")
    p.add_argument("--ks", type=float, help="shear stiffness (N/m), linear")
    p.add_argument("--restitution", type=float, required=True, help="in (0, 1]")
    p.add_argument("--friction", type=float, required=True, help=">= 0")
    p.add_argument("--vn", type=float, required=True, help="relative normal approach speed (m/s)")
    p.add_argument("--vt", type=float, default=0.0, help="tangential speed of the sphere (m/s)")
    p.add_argument("--omega", type=float, default=0.0, help="initial spin about t x n... y axis (rad/s)")
    p.add_argument("--steps-per-contact", type=int, default=2000, help="time steps over the contact's duration")
    p.add_argument("--json", action="store_true", help="print JSON (default: a short table)")
    p.set_defaults(func=_cmd_impact)


def _cmd_impact(args) -> int:
    from dem.trials.impact import run_impact
    if args.model == "hertz" and args.youngs is None:
        raise ValueError("--youngs (Pa) is required with --model hertz")
    if args.model == "linear" and (args.kn is None or args.ks is None):
        raise ValueError("--kn and --ks (N/m) are required with --model linear")
    res = run_impact(args.model, args.target, args.radius, args.density, args.youngs,
                     args.poisson, args.kn, args.ks, args.restitution, args.friction, args.vn,
                     args.vt, args.omega, args.steps_per_contact)
    d = {k: (float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and k != "steps" else v)
         for k, v in res.to_dict().items()}
    if args.json:
        print(json.dumps(d, indent=2))
    else:
        for k, v in d.items():
            print(f"{k:28s} {v}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from dem.util.cli import describe_subcommands, package_version

    parser = _Parser(prog="dem", description="Numba DEM engine and its lab trials (SI units)")
    parser.add_argument("--version", action="version", version=f"%(prog)s {package_version()}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    describe_subcommands(sub)
    _add_impact(sub)
    for extra in _EXTRA_COMMANDS:
        extra(sub)
    return parser


#: later modules register their sub-commands here (bench, pile, ...)
_EXTRA_COMMANDS: list = []


def main(argv=None) -> int:
    from dem.cli.commands import register_all
    register_all(_EXTRA_COMMANDS)
    from dem.util.cli import writable_folder
    from dem.util.errors import SimulationError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        out = getattr(args, "out", None)
        if out and args.command not in ("fill",):          # fill's --out is a file (BED.npz)
            writable_folder(out)
        return int(args.func(args) or 0)
    except ValueError as exc:
        sys.stderr.write(f"dem {args.command}: error: {' '.join(str(exc).split())}\n")
        return 2
    except SimulationError as exc:
        sys.stderr.write(f"dem {args.command}: simulation failed: {' '.join(str(exc).split())}\n")
        return 3
    except KeyboardInterrupt:
        sys.stderr.write(f"\ndem {args.command}: interrupted; finished results and the last "
                         f"checkpoint are kept (fill and anchor: run the same command to resume)\n")
        return 130


if __name__ == "__main__":
    raise SystemExit(main())

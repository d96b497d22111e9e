"""Registry of the optional ``dem`` sub-commands (each lives in its own module)."""
from __future__ import annotations

import json


def _add_bench(sub):
    p = sub.add_parser("bench", help="throughput benchmarks")
    p.add_argument("case", choices=["bed"], help="bed: the settled bed of shared/reference/liggghts/in.bed")
    p.add_argument("--particles", type=int, default=20000)
    p.add_argument("--steps", type=int, default=10000)
    p.add_argument("--settle-steps", type=int, default=30000)
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_bench)


def _cmd_bench(args) -> int:
    from .bench import run_bed_benchmark
    if args.particles < 1:
        raise ValueError(f"--particles must be >= 1, got {args.particles}")
    if args.steps < 1:
        raise ValueError(f"--steps must be >= 1, got {args.steps}")
    res = run_bed_benchmark(args.particles, args.steps, args.settle_steps, args.seed, args.threads,
                            progress=not args.json)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        for k, v in res.items():
            print(f"{k:36s} {v}")
    return 0


def _add_pile(sub):
    p = sub.add_parser("pile", help="demonstration: pour spheres onto a floor and let them settle")
    p.add_argument("--particles", type=int, default=1500)
    p.add_argument("--duration", type=float, default=0.6, help="simulated time (s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_cmd_pile)


def _cmd_pile(args) -> int:
    from .pile import run_pile
    res = run_pile(args.particles, args.duration, args.out, args.seed)
    print(json.dumps(res, indent=2))
    return 0


def register_all(registry: list) -> None:
    if registry:
        return
    registry.extend([_add_bench, _add_pile])

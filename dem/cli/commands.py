"""Registry of the optional ``dem`` sub-commands (each lives in its own module).

Conventions shared by the sub-commands: ``--seed`` and ``--threads`` (:func:`_seed_threads`),
``--progress`` / ``--no-progress`` (:func:`_progress`), ``--json`` accepted by every command.
"""
from __future__ import annotations

import argparse
import json


def _seed_threads(p, seed: int = 0, threads: bool = True) -> None:
    p.add_argument("--seed", type=int, default=seed, help="seed of the particle placement (same seed, same result)")
    if threads:
        p.add_argument("--threads", type=int, default=None,
                       help="engine threads (default: all cores; the result is the same for any count)")


def _progress(p, default: bool) -> None:
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=default,
                   help="a progress bar on stderr")


def _json_always(p) -> None:
    p.add_argument("--json", action="store_true",
                   help="print the result as JSON (this command's only output; accepted so that scripts can "
                        "pass it to every command)")


def _add_bench(sub):
    p = sub.add_parser("bench", help="throughput benchmarks")
    p.add_argument("case", choices=["bed"], help="bed: the settled bed of shared/reference/liggghts/in.bed")
    p.add_argument("--particles", type=int, default=20000, help="particles in the bed")
    p.add_argument("--steps", type=int, default=10000, help="timed steps")
    p.add_argument("--settle-steps", type=int, default=30000, help="untimed steps that settle the bed first")
    _seed_threads(p, seed=1)
    p.add_argument("--rolling-model", choices=["constant", "spring"], default="constant",
                   help="particle-particle rolling resistance: constant = LIGGGHTS cdt as in in.bed "
                        "(default, like for like); spring = our default model (epsd2 type)")
    p.add_argument("--json", action="store_true", help="print JSON (default: a table)")
    p.set_defaults(func=_cmd_bench)


def _cmd_bench(args) -> int:
    from dem.trials.bench import run_bed_benchmark
    if args.particles < 1:
        raise ValueError(f"--particles must be >= 1, got {args.particles}")
    if args.steps < 1:
        raise ValueError(f"--steps must be >= 1, got {args.steps}")
    res = run_bed_benchmark(args.particles, args.steps, args.settle_steps, args.seed, args.threads,
                            progress=not args.json, rolling_model=args.rolling_model)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        for k, v in res.items():
            print(f"{k:36s} {v}")
    return 0


def _add_pile(sub):
    p = sub.add_parser("pile", help="demonstration: pour spheres onto a floor and let them settle")
    p.add_argument("--particles", type=int, default=1500, help="spheres poured")
    p.add_argument("--duration", type=float, default=0.6, help="simulated time (s)")
    _seed_threads(p, threads=False)
    _json_always(p)
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_cmd_pile)


def _cmd_pile(args) -> int:
    from dem.trials.pile import run_pile
    res = run_pile(args.particles, args.duration, args.out, args.seed)
    print(json.dumps(res, indent=2))
    return 0


def _add_hopper(sub):
    p = sub.add_parser("hopper", help="hopper trial (the seed's calibration test): flow or not, "
                                      "mass-flow rate, pile repose angle")
    p.add_argument("--card", default=None, help="material card JSON (default: seed Table 1)")
    p.add_argument("--opening", type=float, default=0.032, help="square outlet side (m), in (0, 0.08)")
    p.add_argument("--scale", default=None, help="paper | quick (default paper, with a note: a later version "
                                                 "defaults to quick, as dem fill and dem anchor)")
    _seed_threads(p)
    p.add_argument("--dt-fraction", type=float, default=0.5,
                   help="time step as a fraction of the stability limit, in (0, 1]")
    p.add_argument("--local-damping", type=float, default=0.0, help="in [0, 1) (PFC-style)")
    p.add_argument("--floor", default="flat",
                   help="flat (a plane, the card's wall law) | rough (a layer of glued grains, "
                        "the card's particle law)")
    p.add_argument("--outlet-height", type=float, default=None,
                   help="outlet height above the floor (m), in (0, 1]; default the seed's 0.16")
    p.add_argument("--no-cache", action="store_true", help="always refill the hopper")
    p.add_argument("--film", "--video", dest="video", action="store_true",
                   help="write the side-view film OUT/hopper.mp4 (--video: the former spelling)")
    p.add_argument("--vtk-every", type=float, default=None, metavar="S",
                   help="ParaView series in OUT/vtk every S simulated seconds (particles, walls; series.pvd)")
    _progress(p, False)
    _json_always(p)
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_cmd_hopper)


def _cmd_hopper(args) -> int:
    from dem.io.card import load_card
    from dem.trials.common import check_choice, check_scale
    from dem.trials.hopper import HopperConfig, run_hopper_trial
    from dem.trials.hopper_geometry import FLOORS, OUTLET_Z_M, check_opening, check_outlet_z
    from dem.trials.hopper_output import jsonable
    from dem.util.cli import scale_given_or
    check_opening(args.opening)
    check_choice("--floor", args.floor, FLOORS)
    outlet_z = OUTLET_Z_M if args.outlet_height is None else check_outlet_z(args.outlet_height, "--outlet-height")
    args.scale = check_scale(scale_given_or(args.scale, "paper", "dem hopper"), "--scale")
    if not (0.0 < args.dt_fraction <= 1.0):
        raise ValueError(f"--dt-fraction must be in (0, 1], got {args.dt_fraction}")
    if not (0.0 <= args.local_damping < 1.0):
        raise ValueError(f"--local-damping must be in [0, 1), got {args.local_damping}")
    card = load_card(args.card)
    res = run_hopper_trial(card, HopperConfig(
        opening_m=args.opening, scale=args.scale, seed=args.seed, out=args.out, video=args.video,
        progress=args.progress, threads=args.threads, dt_fraction=args.dt_fraction,
        use_cache=not args.no_cache, local_damping=args.local_damping, floor=args.floor,
        outlet_z_m=outlet_z, vtk_every_s=args.vtk_every))
    d = res.to_dict()
    d.pop("thresholds", None)
    print(json.dumps(jsonable(d), indent=2))
    return 0


def _add_orifice(sub):
    p = sub.add_parser("orifice", help="flat-bottomed container discharge (Beverloo check)")
    p.add_argument("--diameter", type=float, required=True, help="orifice diameter or side (m)")
    p.add_argument("--shape", default="square", help="square | round")
    p.add_argument("--fill-height", type=float, default=None, help="fill level (m); default 2.5 D")
    p.add_argument("--box-half", type=float, default=None,
                   help="container half side (m); default max(1.3 D, 5 r_max)")
    p.add_argument("--r-min", type=float, default=0.0045, help="smallest radius (m)")
    p.add_argument("--r-max", type=float, default=0.0055, help="largest radius (m)")
    p.add_argument("--friction", type=float, default=0.5, help="particle and wall friction coefficient")
    _seed_threads(p)
    p.add_argument("--max-time", type=float, default=4.0, help="simulated discharge time (s)")
    p.add_argument("--vtk-every", type=float, default=None, metavar="S",
                   help="ParaView series of the discharge in OUT/vtk every S simulated seconds "
                        "(particles, walls; series.pvd)")
    _progress(p, False)
    _json_always(p)
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_cmd_orifice)


def _check_vtk_every(value) -> None:
    """--vtk-every S: None (no series) or a finite number of seconds > 0."""
    import math
    if value is not None and not (value > 0 and math.isfinite(value)):
        raise ValueError(f"--vtk-every must be > 0 s, got {value}")


def _cmd_orifice(args) -> int:
    from dem.trials.orifice import Grains, OrificeConfig, run_orifice
    if not args.max_time > 0:
        raise ValueError(f"--max-time must be > 0 s, got {args.max_time}")
    _check_vtk_every(args.vtk_every)
    grains = Grains(r_min_m=args.r_min, r_max_m=args.r_max, friction=args.friction)
    res = run_orifice(OrificeConfig(args.diameter, args.shape, args.fill_height, args.box_half,
                                    grains=grains, seed=args.seed, threads=args.threads,
                                    max_s=args.max_time, out=args.out, progress=args.progress,
                                    vtk_every_s=args.vtk_every))
    print(json.dumps(res, indent=2))
    return 0


def _add_fill(sub):
    p = sub.add_parser("fill", help="layered bin fill (the seed's four layers); resumable")
    p.add_argument("--card", default=None, help="material card JSON (default: the seed's Table 1)")
    p.add_argument("--scale", default="quick", help="paper (50 x 25 x 10 cm, 100,000 particles) or quick (16 x 8 cm section, 5,000)")
    p.add_argument("--test", default=None, metavar="TEST",
                   help="test spec JSON or built-in name (paper, quick, micro, micro_wide): its bin and layers "
                        "instead of --scale's (dem/io/test_spec.py)")
    _seed_threads(p)
    p.add_argument("--vtk-every", type=float, default=None, metavar="S",
                   help="ParaView series every S simulated seconds (particles, walls; "
                        "series.pvd) in the folder OUT without .npz plus _vtk (bed.npz: bed_vtk/), "
                        "written while the fill is simulated: continued on resume, left as it is "
                        "when the bed is already complete")
    _progress(p, True)
    _json_always(p)
    p.add_argument("--out", required=True, help="bed file (.npz); OUT.fill.ckpt holds the per-layer checkpoint")
    p.set_defaults(func=_cmd_fill)


def _cmd_fill(args) -> int:
    from dem.trials.fill import run_fill, spec_for_scale
    from dem.io.card import load_card
    from dem.io.test_spec import check_card_classes, load_test_spec
    from dem.trials.replay import anchor_config_for, fill_spec_for
    _check_vtk_every(args.vtk_every)
    card = load_card(args.card)
    if args.test is not None:
        test = load_test_spec(args.test)
        check_card_classes(test, card)
        spec = fill_spec_for(test, card)
    else:
        spec = spec_for_scale(args.scale)
    if args.threads is not None and args.threads < 1:
        raise ValueError(f"--threads must be >= 1, got {args.threads}")
    if not args.out.endswith(".npz"):
        raise ValueError(f"--out must be a .npz file name, got {args.out!r}")
    res = run_fill(args.out, card=card, spec=spec, seed=args.seed, threads=args.threads,
                   progress=args.progress, vtk_every_s=args.vtk_every)
    print(json.dumps({k: v for k, v in res.items() if k != "layers"}, indent=2))
    return 0


def _add_anchor(sub):
    p = sub.add_parser("anchor", help="anchor run: insert, drag, retract a tool through a filled bed")
    p.add_argument("--card", default=None, help="material card JSON (contact properties; particle set must match the bed)")
    p.add_argument("--bed", default=None, help="bed from dem fill (default: fill one at --scale into OUT/bed.npz)")
    p.add_argument("--scale", default="quick", help="paper or quick (motion and, without --bed, the fill)")
    p.add_argument("--test", default=None, metavar="TEST",
                   help="test spec JSON or built-in name (paper, quick, micro, micro_wide): bin, tool, "
                        "orientation and motion of a measured test, instead of --scale's "
                        "(dem/io/test_spec.py); the speed flags still override its speeds")
    p.add_argument("--orientation", type=float, default=None, help="tool rotation about +y (deg, in [-45, 45]); + tilts the top towards the drag (default 0)")
    p.add_argument("--tool", default=None, help="tool spec JSON, built-in name (three_rod, single_rod, plate) or STL file (default three_rod)")
    p.add_argument("--insert-speed", type=float, default=None, help="m/s")
    p.add_argument("--drag-speed", type=float, default=None, help="m/s")
    p.add_argument("--retract-speed", type=float, default=None, help="m/s")
    p.add_argument("--zone-margin", type=float, default=None,
                   help="EXPERIMENTAL: simulate only the particles within this horizontal "
                        "distance (m) of the tool's path, behind a shell of fixed ones (default: "
                        "the whole bed). With the seed card the forces are still +84 %% (mean "
                        "holding) at one insertion depth: check it on your material "
                        "(studies/anchor_zone) before trusting it")
    p.add_argument("--sleep-margin", type=float, default=None, metavar="M",
                   help="let particles at rest farther than M (m) from the tool sleep: not "
                        "integrated, their contacts with each other not computed, woken when the "
                        "tool comes within M or a moving grain touches them (dem/engine/sleep.py; "
                        "default: all awake). An approximation: check the margin "
                        "(studies/sleeping_far_field)")
    p.add_argument("--sleep-speed", type=float, default=None, metavar="V",
                   help="speed (m/s) below which a particle counts as at rest for --sleep-margin "
                        "(default 1e-4)")
    p.add_argument("--skin-factor", type=float, default=None, metavar="F",
                   help="Verlet skin as F x the largest radius, in [0.05, 1] (default 0.4); 0.2 "
                        "runs the seed's paper bed 1.1-1.35x faster (benchmarks/README.md)")
    p.add_argument("--checkpoint-every", type=float, default=None,
                   help="simulated seconds between checkpoints OUT/anchor.ckpt (default 0.05; 0 = "
                        "none); rerunning the command resumes")
    _seed_threads(p)
    p.add_argument("--film", "--video", dest="video", action="store_true",
                   help="write the film OUT/anchor.mp4 (a film cannot be resumed; --video: the former spelling)")
    p.add_argument("--vtk-every", type=float, default=None, metavar="S",
                   help="ParaView series in OUT/vtk every S simulated seconds (particles, walls and "
                        "tool; series.pvd); continued on resume")
    _progress(p, True)
    _json_always(p)
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_cmd_anchor)


def _cmd_anchor(args) -> int:
    import os
    from dem.trials.anchor import paper_config, quick_config, run_anchor
    from dem.trials.fill import run_fill, spec_for_scale
    from dem.io.card import load_card
    from dem.io.tool_spec import load_tool_spec
    from dem.trials.common import check_scale
    check_scale(args.scale, "--scale")
    if args.threads is not None and args.threads < 1:
        raise ValueError(f"--threads must be >= 1, got {args.threads}")
    from dem.io.test_spec import check_card_classes, load_test_spec
    from dem.trials.replay import anchor_config_for, fill_spec_for
    card = load_card(args.card)
    test = load_test_spec(args.test) if args.test is not None else None
    if test is not None:
        check_card_classes(test, card)
        for flag, value in (("--tool", args.tool), ("--orientation", args.orientation)):
            if value is not None:
                raise ValueError(f"{flag} cannot be combined with --test (the test spec gives it)")
    tool = test.tool if test is not None else load_tool_spec(args.tool or "three_rod")
    kw = {}
    for name, key in (("insert_speed", "insert_speed_m_s"), ("drag_speed", "drag_speed_m_s"),
                      ("retract_speed", "retract_speed_m_s"), ("zone_margin", "zone_margin_m"),
                      ("sleep_margin", "sleep_margin_m"), ("sleep_speed", "sleep_speed_m_s"),
                      ("skin_factor", "skin_factor"), ("checkpoint_every", "checkpoint_every_s")):
        v = getattr(args, name)
        if v is not None:
            kw[key] = v
    if test is not None:
        cfg = anchor_config_for(test, **kw)
        fill_spec = fill_spec_for(test, card)
    else:
        cfg = (paper_config if args.scale == "paper" else quick_config)(
            orientation_deg=args.orientation or 0.0, **kw)
        fill_spec = spec_for_scale(args.scale)
    cfg.validate()
    if args.vtk_every is not None and not args.vtk_every > 0:
        raise ValueError(f"--vtk-every must be > 0 s, got {args.vtk_every}")
    bed = args.bed
    if bed is None:
        bed = os.path.join(args.out, "bed.npz")
        run_fill(bed, card=card, spec=fill_spec, seed=args.seed, threads=args.threads,
                 progress=args.progress)
    res = run_anchor(args.out, bed, card=card, tool=tool, cfg=cfg, threads=args.threads,
                     video=args.video, vtk_every_s=args.vtk_every, progress=args.progress)
    print(json.dumps({k: v for k, v in res.items() if k != "config"}, indent=2))
    return 0


def register_all(registry: list) -> None:
    if registry:
        return
    registry.extend([_add_bench, _add_pile, _add_hopper, _add_orifice, _add_fill, _add_anchor])

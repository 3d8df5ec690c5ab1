"""Command line of ismpc_ros: ``python -m ismpc_ros {simulate,bench}``.

Every error a user can cause (unknown robot, parameter out of range, malformed push) is reported
as one line on stderr with exit code 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .controllers import CONTROLLERS, run_controller, with_footprint
from .core.errors import ConfigError, IsmpcError
from .core.simulation import Push
from .robots import load_robot
from .sweep import FAST_ZMP_MPS


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m ismpc_ros",
        description="IS-MPC gait generation with feasibility-driven step timing adaptation.")
    sub = parser.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("simulate", help="walk the LIP in closed loop, optionally pushed")
    sim.add_argument("--robot", default="hrp4", help="params/<robot>.yaml (hrp4, nao)")
    sim.add_argument("--duration", type=float, default=10.0, metavar="S",
                     help="simulated time [s] (default 10)")
    sim.add_argument("--velocity", type=float, nargs=2, metavar=("VX", "VY"),
                     help="walking velocity [m/s] (default: the robot's walk_velocity_mps)")
    sim.add_argument("--push", type=float, nargs=4, metavar=("FX", "FY", "T0", "DUR"),
                     help="force [N] on the CoM from T0 [s] for DUR [s]")
    sim.add_argument("--sta", choices=("on", "off"), default="on",
                     help="step timing adaptation (default on; off still records F_est)")
    sim.add_argument("--controller", choices=CONTROLLERS,
                     help="controller (ismpc = --sta off, ismpc-sta = --sta on, dcm-sta = the "
                          "DCM step timing baseline)")
    sim.add_argument("--footprint", type=float, metavar="D",
                     help="ZMP region size d_z on both axes [m] (default: the params file)")
    sim.add_argument("--backend", help="QP backend (default: the robot's qp_backend)")
    sim.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="override a parameter of the params file (repeatable)")
    sim.add_argument("--out", default="out/simulate", metavar="DIR",
                     help="where run.json and run.png go (default out/simulate)")

    sw = sub.add_parser("sweep", help="bisect the interval of push forces withstood")
    sw.add_argument("--robot", default="hrp4")
    sw.add_argument("--controller", choices=CONTROLLERS, default="ismpc-sta")
    sw.add_argument("--axis", choices=("x", "y"), required=True)
    sw.add_argument("--push-time", type=float, default=2.7, metavar="T0",
                    help="push start [s] (default 2.7: start of a single support)")
    sw.add_argument("--push-duration", type=float, default=0.1, metavar="DUR",
                    help="push duration [s] (default 0.1)")
    sw.add_argument("--footprint", type=float, metavar="D",
                    help="ZMP region size d_z on both axes [m]")
    sw.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    sw.add_argument("--scan", type=float, metavar="STEP",
                    help="scan up from 0 N in STEP newtons before bisecting: the interval "
                    "withstood up to the first failure the scan meets (holes narrower than STEP "
                    "can slip through; default: bisect [0, 1000] N)")
    sw.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a parameter of the params file (repeatable)")
    sw.add_argument("--json", metavar="OUT", help="write the interval and every run as JSON")

    dm = sub.add_parser("demo", help="the node graph on the LIP plant, recorded to MCAP")
    dm.add_argument("--robot", default="hrp4")
    dm.add_argument("--push", type=float, nargs=4, metavar=("FX", "FY", "T0", "DUR"),
                    default=None, help="push (default: the paper's V-A push for hrp4, a "
                    "frontal 12 N push at 2.7 s for nao)")
    dm.add_argument("--no-push", action="store_true", help="walk without a push")
    dm.add_argument("--sta", choices=("on", "off"), default="on")
    dm.add_argument("--duration", type=float, default=8.0, metavar="S")
    dm.add_argument("--real-time-factor", type=float, default=1.0, metavar="R",
                    help="pace the plant's cycles at R times real time like a robot's loop "
                    "(default 1); 0 runs lock-step as fast as the controller answers")
    dm.add_argument("--out", default="out/demo", metavar="DIR")

    rp = sub.add_parser("replay", help="replay a bag into the node graph, validate each cycle")
    rp.add_argument("bag", help="an MCAP bag in rosbag2's layout (file or bag directory)")
    rp.add_argument("--robot", default="nao")
    rp.add_argument("--report", metavar="OUT.json", help="write the validation report")
    rp.add_argument("--out", default="out/replay", metavar="DIR")

    rep = sub.add_parser("reproduce", help="sweep a section of the paper, table beside its own")
    rep.add_argument("--section", default="V-A", help="V-A (default) or V-B")
    rep.add_argument("--push-time", type=float, metavar="T0",
                     help="push start [s] (default: the section's)")
    rep.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="override a parameter of the params file (repeatable)")
    rep.add_argument("--json", metavar="OUT", help="also write the table as JSON")
    rep.add_argument("--scan", type=float, metavar="STEP",
                     help="scan up from 0 N in STEP newtons before bisecting (see sweep)")
    rep.add_argument("--require-recovery", action="store_true",
                     help="a push is withstood only if the walk is back to its commanded "
                          "velocity (+-0.05 m/s) over the last second")
    rep.add_argument("--no-fast-zmp", action="store_true",
                     help="skip the second pass of the STA rows with v_z_max = "
                          f"{FAST_ZMP_MPS:g} m/s")

    fig = sub.add_parser("figures", help="draw the paper-like figures (Fig. 4, Fig. 6)")
    fig.add_argument("--out", default="doc/figures", metavar="DIR")

    bench = sub.add_parser("bench", help="print per-tick costs of the controllers")
    bench.add_argument("--ticks", type=int, default=1000,
                       help="receding-horizon ticks per row (at least 1000)")
    bench.add_argument("--json", metavar="OUT", help="also write the figures as JSON")
    return parser


def _controller(args: argparse.Namespace) -> str:
    from_sta = "ismpc-sta" if args.sta == "on" else "ismpc"
    if args.controller is None:
        return from_sta
    if args.sta == "off" and args.controller != "ismpc":
        raise ConfigError("sta", args.sta, f"contradicts --controller {args.controller}")
    return args.controller


def parse_overrides(items: list[str]) -> dict[str, object]:
    """KEY=VALUE pairs (values read as YAML scalars) for RobotConfig.replace."""
    import yaml

    out: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ConfigError("set", item, "must read KEY=VALUE")
        out[key.strip()] = yaml.safe_load(value)
    return out


def _simulate(args: argparse.Namespace) -> int:
    config = with_footprint(load_robot(args.robot, parse_overrides(args.set)), args.footprint)
    controller = _controller(args)
    push = Push(tuple(args.push[:2]), args.push[2], args.push[3]) if args.push else None
    settings = {
        "controller": controller,
        "robot": args.robot,
        "duration_s": args.duration,
        "velocity_mps": list(args.velocity or config.walk_velocity_mps),
        "push": list(args.push) if args.push else None,
        "backend": args.backend or config.qp_backend,
    }
    result = run_controller(controller, config, args.duration,
                            velocity_mps=tuple(args.velocity) if args.velocity else None,
                            push=push, backend=args.backend, settings=settings)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    document = result.as_json()
    (out / "run.json").write_text(json.dumps(document))
    from .plotting import plot_run

    plot_run(document, out / "run.png", title=f"{args.robot}, {controller}")
    ticks = result.ticks
    status = (f"FELL at t = {result.failure_time_s:.2f} s: {result.failure_reason}"
              if result.fell else "walked without failure")
    print(f"{args.robot} ({controller}): {len(ticks)} ticks, {status}")
    for line in timing_summary(ticks):
        print("  " + line)
    print(f"wrote {out / 'run.json'} and {out / 'run.png'}")
    return 0


def timing_summary(ticks: list[dict]) -> list[str]:
    """One line per step whose landing time STA moved: candidate -> adapted, rules used."""
    lines = []
    first: dict[tuple[float, int], dict] = {}
    for tick in ticks:
        status = tick.get("sta_status")
        if status in (None, "nominal", "disabled", "no_step") or "support_ramp_s" not in tick:
            continue
        step = round(tick["support_ramp_s"][0], 6), tick["support_side"]
        entry = first.setdefault(step, {"from": tick["candidate_next_landing_s"],
                                        "t0": tick["t"], "rules": set()})
        entry["to"] = tick["adapted_next_landing_s"]
        entry["t1"] = tick["t"]
        entry["rules"].add(status)
    for entry in first.values():
        lines.append(
            f"STA t = {entry['t0']:.2f}-{entry['t1']:.2f} s: next landing "
            f"{entry['from']:.3f} -> {entry['to']:.3f} s ({entry['to'] - entry['from']:+.3f} s; "
            f"{', '.join(sorted(entry['rules']))})")
    return lines


DEFAULT_PUSHES = {"hrp4": (97.5, -136.5, 2.7, 0.1), "nao": (12.0, 0.0, 2.7, 0.1)}


def _demo(args: argparse.Namespace) -> int:
    from .graph import GraphRun, demo, format_summary

    load_robot(args.robot)
    if args.no_push and args.push:
        raise ConfigError("push", args.push, "--push and --no-push exclude each other")
    push = None if args.no_push else (tuple(args.push) if args.push
                                      else DEFAULT_PUSHES.get(args.robot))
    if push is not None:
        Push(push[:2], push[2], push[3])
    if not (args.duration > 0.0):
        raise ConfigError("duration", args.duration, "must be a positive number of seconds")
    if not (0.0 <= args.real_time_factor <= 100.0):
        raise ConfigError("real-time-factor", args.real_time_factor,
                          "must be in [0, 100] (0: lock-step as fast as possible)")
    summary = demo(GraphRun(robot=args.robot, duration_s=args.duration, push=push,
                            sta=args.sta == "on", out_dir=Path(args.out),
                            real_time_factor=args.real_time_factor))
    print(format_summary(summary))
    (Path(args.out) / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from .sweep import SweepSpec, sweep

    overrides = parse_overrides(args.set)
    # validate everything before starting processes
    with_footprint(load_robot(args.robot, overrides), args.footprint)
    Push((0.0, 0.0), args.push_time, args.push_duration)
    spec = SweepSpec(args.robot, args.controller, args.axis, args.push_time,
                     args.push_duration, args.footprint, tuple(sorted(overrides.items())))
    result = sweep(spec, workers=max(1, args.workers), scan_step_n=args.scan)
    lo, hi = result["interval_n"]
    print(f"{args.robot} {args.controller} {args.axis}: withstands [{lo:.1f}, {hi:.1f}] N "
          f"(push at {args.push_time:g} s for {args.push_duration:g} s, "
          f"{len(result['runs'])} runs, {result['wall_time_s']:.1f} s)")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result, indent=2))
        print(f"wrote {args.json}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "simulate":
            return _simulate(args)
        if args.command == "sweep":
            return _sweep(args)
        if args.command == "replay":
            from .replay import main as replay_main

            load_robot(args.robot)
            if not Path(args.bag).exists():
                raise ConfigError("bag", args.bag, "no such file or directory")
            return replay_main(args.bag, args.robot, args.report, args.out)
        if args.command == "demo":
            return _demo(args)
        if args.command == "reproduce":
            from .sweep import SECTIONS, format_reproduction, reproduce

            if args.section not in SECTIONS:
                raise ConfigError("section", args.section,
                                  f"must be one of {', '.join(SECTIONS)}")
            overrides = parse_overrides(args.set)
            load_robot(SECTIONS[args.section]["robot"], overrides)
            report = reproduce(args.section, overrides, push_time_s=args.push_time,
                               require_recovery=args.require_recovery, scan_step_n=args.scan,
                               fast_zmp_pass=not args.no_fast_zmp)
            print(format_reproduction(report))
            if args.json:
                Path(args.json).parent.mkdir(parents=True, exist_ok=True)
                Path(args.json).write_text(json.dumps(report, indent=2))
            return 0
        if args.command == "figures":
            from .figures import draw_all

            for path in draw_all(args.out):
                print(f"wrote {path}")
            return 0
        if args.command == "bench":
            from .bench import main as bench_main

            return bench_main(args.ticks, args.json)
    except IsmpcError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 2

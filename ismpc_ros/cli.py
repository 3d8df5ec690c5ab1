"""Command line of ismpc_ros: ``python -m ismpc_ros {simulate,bench}``.

Every error a user can cause (unknown robot, parameter out of range, malformed push) is reported
as one line on stderr with exit code 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .core.errors import IsmpcError
from .core.simulation import Push, simulate
from .robots import load_robot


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
    sim.add_argument("--backend", help="QP backend (default: the robot's qp_backend)")
    sim.add_argument("--out", default="out/simulate", metavar="DIR",
                     help="where run.json and run.png go (default out/simulate)")

    bench = sub.add_parser("bench", help="print per-tick costs of the controllers")
    bench.add_argument("--ticks", type=int, default=1000,
                       help="receding-horizon ticks per row (at least 1000)")
    bench.add_argument("--json", metavar="OUT", help="also write the figures as JSON")
    return parser


def _simulate(args: argparse.Namespace) -> int:
    config = load_robot(args.robot)
    push = Push(tuple(args.push[:2]), args.push[2], args.push[3]) if args.push else None
    settings = {
        "robot": args.robot,
        "duration_s": args.duration,
        "velocity_mps": list(args.velocity or config.walk_velocity_mps),
        "push": list(args.push) if args.push else None,
        "backend": args.backend or config.qp_backend,
    }
    result = simulate(config, args.duration, velocity_mps=tuple(args.velocity)
                      if args.velocity else None, push=push, backend=args.backend,
                      settings=settings)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    document = result.as_json()
    (out / "run.json").write_text(json.dumps(document))
    from .plotting import plot_run

    plot_run(document, out / "run.png", title=f"{args.robot}")
    ticks = result.ticks
    status = (f"FELL at t = {result.failure_time_s:.2f} s: {result.failure_reason}"
              if result.fell else "walked without failure")
    print(f"{args.robot}: {len(ticks)} ticks, {status}")
    print(f"wrote {out / 'run.json'} and {out / 'run.png'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "simulate":
            return _simulate(args)
        if args.command == "bench":
            from .bench import main as bench_main

            return bench_main(args.ticks, args.json)
    except IsmpcError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 2

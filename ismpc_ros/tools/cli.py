"""Command line of ismpc_ros: ``python -m ismpc_ros {simulate,sweep,demo,replay,...}``.

Every error a user can cause (unknown robot, parameter out of range, malformed push, unreadable
bag, unwritable output) is reported as one line ``error: ...`` on stderr with exit code 2, never
as a traceback. Inputs are validated before any work starts, against documented bounds:

- simulated durations (simulate, demo, a sweep's runs): at most MAX_DURATION_S = 600 s;
- push forces: finite, at most MAX_FORCE_N = 10 kN per axis; push start and duration: finite,
  >= 0 and within MAX_DURATION_S;
- walking velocities: finite, of magnitude at most MAX_SPEED_MPS = 5 m/s (the nodes clamp a
  velocity command to the robot's own limits; the command line only refuses nonsense); yaw
  rates: finite, of magnitude at most MAX_YAW_RATE_RAD_S = 10 rad/s (each step turns by at most
  the robot's max_step_yaw_rad);
- bench ticks: MIN_TICKS (1000) to MAX_TICKS (100000); sweep workers: 1 to MAX_WORKERS (64);
  scan steps: 1 N to 1000 N (sweep.RESOLUTION_N to sweep.SEARCH_LIMIT_N);
- the demo's real-time factor: 0 (lock-step) or 0.1 to 100.

Errors are caught at one place, :func:`main`: IsmpcError (ConfigError and the others), BagError,
OSError, YAML errors and argument parsing errors. Anything else is a bug and keeps its
traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import NoReturn

import yaml

from ..core.config import RobotConfig
from ..core.errors import ConfigError, IsmpcError
from ..core.simulation import Push
from ..core.timing import StaStatus
from ..research.bench import MIN_TICKS
from ..research.controllers import CONTROLLERS, run_controller, with_footprint
from ..research.sweep import FAST_ZMP_MPS, RECOVERY_TIME_S, RESOLUTION_N, SEARCH_LIMIT_N
from ..robots import get_robot, known_robots, load_robot
from .bag import BagError

#: longest simulated time of simulate and demo, and of one sweep run [s]
MAX_DURATION_S = 600.0
#: the --robot help: the registered robots (ismpc_ros/robots)
ROBOT_HELP = f"a registered robot: {', '.join(known_robots())} (default hrp4)"
#: largest push force on each axis [N]
MAX_FORCE_N = 10_000.0
#: largest walking speed the command line accepts [m/s]
MAX_SPEED_MPS = 5.0
#: largest yaw rate the command line accepts [rad/s]
MAX_YAW_RATE_RAD_S = 10.0
#: the --yaw-rate help
YAW_RATE_HELP = (
    "yaw rate [rad/s] of the command, positive to the left; with --velocity a twist in the "
    "robot's base frame (default 0: straight; |RAD_S| at most "
    f"{MAX_YAW_RATE_RAD_S:g}, each step turning by at most the robot's max_step_yaw_rad)"
)
#: most receding-horizon ticks per bench row
MAX_TICKS = 100_000
#: most sweep processes
MAX_WORKERS = 64
#: slowest real-time factor of the demo besides 0 (lock-step)
MIN_REAL_TIME_FACTOR = 0.1
MAX_REAL_TIME_FACTOR = 100.0
#: heaviest pendulum bob of the demo [kg]
MAX_PENDULUM_KG = 100.0
#: the campaign's default push: the frontal push of doc/campaign.md's Sect. VII table [N s],
#: a force on the torso for CAMPAIGN_PUSH_DURATION_S [s]
CAMPAIGN_IMPULSE_NS = 2.4
CAMPAIGN_PUSH_DURATION_S = 0.04


class UsageError(ValueError):
    """A command line argparse refuses (unknown option, value of the wrong type...)."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser that raises UsageError instead of printing usage and exiting."""

    def error(self, message: str) -> NoReturn:
        """Raise the refusal, for main to report on one line."""
        raise UsageError(f"{self.prog}: {message}")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="python -m ismpc_ros",
        description="IS-MPC gait generation with feasibility-driven step timing adaptation. "
        "Bad input exits with code 2 and one line on stderr.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("simulate", help="walk the LIP in closed loop, optionally pushed")
    sim.add_argument("--robot", default="hrp4", help=ROBOT_HELP)
    sim.add_argument(
        "--duration",
        type=float,
        default=10.0,
        metavar="S",
        help=f"simulated time [s], in (0, {MAX_DURATION_S:g}] (default 10)",
    )
    sim.add_argument(
        "--velocity",
        type=float,
        nargs=2,
        metavar=("VX", "VY"),
        help="walking velocity [m/s] in the robot's base frame (default: the robot's "
        f"walk_velocity_mps), of magnitude at most {MAX_SPEED_MPS:g} m/s",
    )
    sim.add_argument("--yaw-rate", type=float, metavar="RAD_S", help=YAW_RATE_HELP)
    sim.add_argument(
        "--push",
        type=float,
        nargs=4,
        metavar=("FX", "FY", "T0", "DUR"),
        help=f"force [N] on the CoM from T0 [s] for DUR [s] (|FX|, |FY| <= "
        f"{MAX_FORCE_N:g} N; T0, DUR in [0, {MAX_DURATION_S:g}] s)",
    )
    sim.add_argument(
        "--sta",
        choices=("on", "off"),
        default="on",
        help="step timing adaptation (default on; off still records F_est)",
    )
    sim.add_argument(
        "--controller",
        choices=CONTROLLERS,
        help="controller (ismpc = --sta off, ismpc-sta = --sta on, dcm-sta = the "
        "DCM step timing baseline)",
    )
    sim.add_argument(
        "--footprint",
        type=float,
        metavar="D",
        help="ZMP region size d_z on both axes [m] (default: the params file)",
    )
    sim.add_argument("--backend", help="QP backend (default: the robot's qp_backend)")
    sim.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a parameter of the params file (repeatable)",
    )
    sim.add_argument(
        "--out",
        default="out/simulate",
        metavar="DIR",
        help="where run.json and run.png go (default out/simulate)",
    )

    sw = sub.add_parser("sweep", help="bisect the interval of push forces withstood")
    sw.add_argument("--robot", default="hrp4", help=ROBOT_HELP)
    sw.add_argument("--controller", choices=CONTROLLERS, default="ismpc-sta")
    sw.add_argument("--axis", choices=("x", "y"), required=True)
    sw.add_argument(
        "--push-time",
        type=float,
        default=2.7,
        metavar="T0",
        help="push start [s] (default 2.7: start of a single support); each run "
        f"lasts T0 + DUR + {RECOVERY_TIME_S:g} s, at most {MAX_DURATION_S:g} s",
    )
    sw.add_argument(
        "--push-duration",
        type=float,
        default=0.1,
        metavar="DUR",
        help="push duration [s] (default 0.1)",
    )
    sw.add_argument(
        "--footprint", type=float, metavar="D", help="ZMP region size d_z on both axes [m]"
    )
    sw.add_argument(
        "--workers", type=int, default=2, help=f"processes, 1 to {MAX_WORKERS} (default 2)"
    )
    sw.add_argument(
        "--scan",
        type=float,
        metavar="STEP",
        help=f"scan up from 0 N in STEP newtons ({RESOLUTION_N:g} to "
        f"{SEARCH_LIMIT_N:g}) before bisecting: the interval withstood up to the "
        "first failure the scan meets (holes narrower than STEP can slip through; "
        f"default: bisect [0, {SEARCH_LIMIT_N:g}] N)",
    )
    sw.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a parameter of the params file (repeatable)",
    )
    sw.add_argument("--json", metavar="OUT", help="write the interval and every run as JSON")

    dm = sub.add_parser(
        "demo", help="the node graph on the LIP plant or the MuJoCo body, recorded to MCAP"
    )
    dm.add_argument("--robot", default="hrp4", help=ROBOT_HELP)
    dm.add_argument(
        "--push",
        type=float,
        nargs=4,
        metavar=("FX", "FY", "T0", "DUR"),
        default=None,
        help="push (default: the robot's demo push: the paper's V-A "
        "push for hrp4, a frontal 12 N push at 2.7 s for nao)",
    )
    dm.add_argument("--no-push", action="store_true", help="walk without a push")
    dm.add_argument(
        "--velocity",
        type=float,
        nargs=2,
        metavar=("VX", "VY"),
        help="walking velocity [m/s] in the robot's base frame, published on cmd_vel before "
        "the walk starts (default: the robot's walk_velocity_mps), of magnitude at most "
        f"{MAX_SPEED_MPS:g} m/s",
    )
    dm.add_argument("--yaw-rate", type=float, metavar="RAD_S", help=YAW_RATE_HELP)
    dm.add_argument("--sta", choices=("on", "off"), default="on")
    dm.add_argument(
        "--duration",
        type=float,
        default=8.0,
        metavar="S",
        help=f"simulated time [s], in (0, {MAX_DURATION_S:g}] (default 8)",
    )
    dm.add_argument(
        "--real-time-factor",
        type=float,
        default=1.0,
        metavar="R",
        help="pace the plant's cycles at R times real time like a robot's loop "
        f"(default 1; {MIN_REAL_TIME_FACTOR:g} to {MAX_REAL_TIME_FACTOR:g}); 0 runs "
        "lock-step as fast as the controller answers",
    )
    dm.add_argument(
        "--plant",
        choices=("lip", "mujoco"),
        default="lip",
        help="the plant: the embedded LIP (default) or, for nao, the simulated MuJoCo body "
        "(nao_sim_node, the state from its ground truth)",
    )
    dm.add_argument(
        "--pendulum",
        type=float,
        nargs="+",
        metavar="X",
        help="mujoco plant: a pendulum strikes the torso: MASS [kg] LENGTH [m] ANGLE_DEG T0 "
        f"[s] [DIRECTION_DEG] (mass in (0, {MAX_PENDULUM_KG:g}], length in [0.05, 5], angle "
        "in [0.1, 90], direction of the push in the ground plane, default 0 = +x)",
    )
    dm.add_argument(
        "--urdf", metavar="PATH", help="mujoco plant: the body's URDF (default: the package's)"
    )
    dm.add_argument(
        "--state",
        choices=("estimator", "ground-truth"),
        default="estimator",
        help="mujoco plant: com_state from the robot's sensors (state_estimator_node, the "
        "default) or from the simulator's ground truth (ground_truth_state_node)",
    )
    dm.add_argument(
        "--clock",
        choices=("sim", "wall"),
        default="sim",
        help="mujoco plant: 'sim' (the body's /clock, default) or 'wall': every node on the "
        "wall clock as on a robot, the body stamping in ROS time, the estimator's timer "
        "pacing the cycles (needs --state estimator and a real-time factor of 1)",
    )
    dm.add_argument("--out", default="out/demo", metavar="DIR")

    rp = sub.add_parser("replay", help="replay a bag into the node graph, validate each cycle")
    rp.add_argument("bag", help="an MCAP bag in rosbag2's layout (file or bag directory)")
    rp.add_argument(
        "--robot",
        default=None,
        help="the robot (default: the one the bag was recorded with; another one is refused)",
    )
    rp.add_argument("--report", metavar="OUT.json", help="write the validation report")
    rp.add_argument("--out", default="out/replay", metavar="DIR")

    rep = sub.add_parser("reproduce", help="sweep a section of the paper, table beside its own")
    rep.add_argument("--section", default="V-A", help="V-A (default) or V-B")
    rep.add_argument(
        "--push-time", type=float, metavar="T0", help="push start [s] (default: the section's)"
    )
    rep.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a parameter of the params file (repeatable)",
    )
    rep.add_argument("--json", metavar="OUT", help="also write the table as JSON")
    rep.add_argument(
        "--scan",
        type=float,
        metavar="STEP",
        help="scan up from 0 N in STEP newtons before bisecting (see sweep)",
    )
    rep.add_argument(
        "--require-recovery",
        action="store_true",
        help="a push is withstood only if the walk is back to its commanded "
        "velocity (+-0.05 m/s) over the last second",
    )
    rep.add_argument(
        "--no-fast-zmp",
        action="store_true",
        help=f"skip the second pass of the STA rows with v_z_max = {FAST_ZMP_MPS:g} m/s",
    )

    fig = sub.add_parser("figures", help="draw the paper-like figures (Fig. 4, Fig. 6)")
    fig.add_argument("--out", default="doc/figures", metavar="DIR")

    bench = sub.add_parser("bench", help="print per-tick costs of the controllers")
    bench.add_argument(
        "--ticks",
        type=int,
        default=MIN_TICKS,
        help=f"receding-horizon ticks per row, {MIN_TICKS} to {MAX_TICKS}",
    )
    bench.add_argument("--json", metavar="OUT", help="also write the figures as JSON")

    fl = sub.add_parser(
        "faults",
        help="inject faults into the running graph, one fresh graph "
        "each, and tabulate how it coped",
    )
    fl.add_argument("--robot", default="hrp4", help=ROBOT_HELP)
    fl.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="NAME",
        help="only this fault (repeatable; default: all)",
    )
    fl.add_argument(
        "--out", default="out/faults", metavar="DIR", help="where each fault's bag and logs go"
    )
    fl.add_argument("--json", metavar="OUT", help="also write the results as JSON")

    cp = sub.add_parser(
        "campaign",
        help="push campaign on the simulated NAO: success rate against push size, with and "
        "without STA (doc/campaign.md)",
    )
    cp.add_argument("--robot", default="nao", help="the robot with a body: nao (default)")
    cp.add_argument(
        "--trials", type=int, default=20, help="trials per push size and mode (default 20)"
    )
    cp.add_argument(
        "--direction",
        choices=("front", "back", "left", "right"),
        default="front",
        help="where the push pushes the robot: front = +x, the walking direction (default)",
    )
    size = cp.add_mutually_exclusive_group()
    size.add_argument(
        "--impulse",
        type=float,
        nargs="+",
        metavar="NS",
        help=f"push sizes [N s], a force on the torso for --push-duration (default "
        f"{CAMPAIGN_IMPULSE_NS:g})",
    )
    size.add_argument(
        "--pendulum",
        type=float,
        nargs="+",
        metavar="X",
        help="a pendulum strike instead: MASS [kg] LENGTH [m] ANGLE_DEG [ANGLE_DEG ...], one "
        "push size per release angle",
    )
    cp.add_argument(
        "--push-duration",
        type=float,
        default=CAMPAIGN_PUSH_DURATION_S,
        metavar="S",
        help=f"how long a force push lasts [s] (default {CAMPAIGN_PUSH_DURATION_S:g})",
    )
    cp.add_argument("--sta", choices=("on", "off", "both"), default="both")
    cp.add_argument(
        "--phase-paired",
        action="store_true",
        help="push each trial at its drawn phase of its own gait cycle (found from the same "
        "walk unpushed), not at the drawn time: both modes meet the same phase",
    )
    cp.add_argument(
        "--velocity-fusion",
        type=float,
        default=0.0,
        metavar="S",
        help="the state estimator's CoM velocity fused with the accelerometer, this time "
        "constant [s] (default 0: leg odometry's backward difference alone; doc/campaign.md)",
    )
    cp.add_argument("--seed", type=int, default=0, help="the campaign seed (default 0)")
    cp.add_argument(
        "--engine",
        choices=("graph", "offline", "lip"),
        default="graph",
        help="graph: the whole node graph per trial (default); offline: run_body_walk in "
        "one process, the same loop, about 20x cheaper; lip: the controller's LIP, no body",
    )
    cp.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="parallel trials (default: the machine's cores)",
    )
    cp.add_argument(
        "--no-model-errors",
        action="store_true",
        help="the nominal body: no mass, CoM, friction or sensor errors (the push phase "
        "still drawn)",
    )
    cp.add_argument(
        "--keep-bags", action="store_true", help="graph engine: keep every trial's bag and logs"
    )
    cp.add_argument("--out", default="out/campaign", metavar="DIR")
    cp.add_argument("--json", metavar="OUT", help="also write the report as JSON here")
    return parser


# ------------------------------------------------------------------------------ validation


def _in_range(
    key: str, value: float, low: float, high: float, unit: str, low_open: bool = False
) -> float:
    """Value, when finite and in [low, high] ((low, high] with low_open)."""
    above = value > low if low_open else value >= low
    if not (math.isfinite(value) and above and value <= high):
        bracket = "(" if low_open else "["
        raise ConfigError(
            key, value, f"must be a finite number in {bracket}{low:g}, {high:g}] {unit}".rstrip()
        )
    return value


def check_duration(key: str, value: float) -> float:
    """A simulated duration in (0, MAX_DURATION_S] s."""
    return _in_range(key, value, 0.0, MAX_DURATION_S, "s", low_open=True)


def check_velocity(velocity: list[float] | None) -> tuple[float, float] | None:
    """A walking velocity: finite, of magnitude at most MAX_SPEED_MPS."""
    if velocity is None:
        return None
    vx, vy = velocity
    if not (math.isfinite(vx) and math.isfinite(vy)):
        raise ConfigError("velocity", velocity, "is not finite")
    if math.hypot(vx, vy) > MAX_SPEED_MPS:
        raise ConfigError(
            "velocity",
            velocity,
            f"exceeds {MAX_SPEED_MPS:g} m/s (the nodes "
            "clamp a command to the robot's limits; this is no walking speed)",
        )
    return vx, vy


def check_yaw_rate(yaw_rate: float | None) -> float | None:
    """A yaw rate [rad/s]: finite, of magnitude at most MAX_YAW_RATE_RAD_S (None: not given)."""
    if yaw_rate is None:
        return None
    if not math.isfinite(yaw_rate):
        raise ConfigError("yaw-rate", yaw_rate, "is not finite")
    if abs(yaw_rate) > MAX_YAW_RATE_RAD_S:
        raise ConfigError(
            "yaw-rate",
            yaw_rate,
            f"exceeds {MAX_YAW_RATE_RAD_S:g} rad/s (each step turns by at most the robot's "
            "max_step_yaw_rad; this is no turning rate)",
        )
    return float(yaw_rate)


def check_push(values: list[float] | tuple[float, ...] | None) -> Push | None:
    """A push (FX, FY, T0, DUR): finite, |F| <= MAX_FORCE_N, T0 and DUR in [0, MAX_DURATION_S]."""
    if values is None:
        return None
    fx, fy, t0, duration = values
    if not all(math.isfinite(v) for v in values):
        raise ConfigError("push", list(values), "must be finite numbers")
    if max(abs(fx), abs(fy)) > MAX_FORCE_N:
        raise ConfigError("push", list(values), f"force above {MAX_FORCE_N:g} N")
    if not (0.0 <= t0 <= MAX_DURATION_S and 0.0 <= duration <= MAX_DURATION_S):
        raise ConfigError(
            "push", list(values), f"start and duration must be in [0, {MAX_DURATION_S:g}] s"
        )
    return Push((fx, fy), t0, duration)


def check_scan(step: float | None) -> float | None:
    """A sweep's scan step in [RESOLUTION_N, SEARCH_LIMIT_N], or None."""
    if step is None:
        return None
    return _in_range("scan", step, RESOLUTION_N, SEARCH_LIMIT_N, "N")


def check_count(key: str, value: int, low: int, high: int) -> int:
    """An integer count in [low, high]."""
    if not low <= value <= high:
        raise ConfigError(key, value, f"must be an integer in [{low}, {high}]")
    return value


def check_sweep_push(push_time_s: float, push_duration_s: float) -> None:
    """A sweep's push timing: valid, and its runs within MAX_DURATION_S."""
    _in_range("push-time", push_time_s, 0.0, MAX_DURATION_S, "s")
    _in_range("push-duration", push_duration_s, 0.0, MAX_DURATION_S, "s")
    if push_time_s + push_duration_s + RECOVERY_TIME_S > MAX_DURATION_S:
        raise ConfigError(
            "push-time",
            push_time_s,
            f"a run would last past {MAX_DURATION_S:g} s (push end + {RECOVERY_TIME_S:g} s)",
        )


def check_footprint(footprint_m: float | None) -> float | None:
    """A ZMP region size: finite and positive (its range is the params file's)."""
    if footprint_m is not None and not (math.isfinite(footprint_m) and footprint_m > 0.0):
        raise ConfigError("footprint", footprint_m, "must be a positive number of meters")
    return footprint_m


def check_backend(backend: str | None) -> str | None:
    """A QP backend installed here, or None."""
    if backend is None:
        return None
    from ..core.qp_backends import installed_backends

    installed = installed_backends()
    if backend not in installed:
        raise ConfigError(
            "backend", backend, f"not installed (installed: {', '.join(installed) or 'none'})"
        )
    return backend


def output_directory(path: str) -> Path:
    """The directory, created, refused when it cannot be written.

    Raises:
        ConfigError: not writable.
        OSError: cannot be created (a file in the way, no such parent...).

    """
    directory = Path(path)
    directory.mkdir(parents=True, exist_ok=True)
    if not os.access(directory, os.W_OK | os.X_OK):
        raise ConfigError("out", path, "is not a writable directory")
    return directory


def output_file(key: str, path: str | None) -> Path | None:
    """A file to write later: its directory created and writable, itself not a directory."""
    if path is None:
        return None
    target = Path(path)
    if target.is_dir():
        raise ConfigError(key, path, "is a directory")
    target.parent.mkdir(parents=True, exist_ok=True)
    if not os.access(target.parent, os.W_OK | os.X_OK) or (
        target.exists() and not os.access(target, os.W_OK)
    ):
        raise ConfigError(key, path, "cannot be written")
    return target


def parse_overrides(items: list[str]) -> dict[str, object]:
    """KEY=VALUE pairs (values read as YAML scalars) for RobotConfig.replace.

    Raises:
        ConfigError: not KEY=VALUE, or a VALUE that is not YAML.

    """
    out: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError("set", item, "must read KEY=VALUE")
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            problem = getattr(exc, "problem", None) or "malformed"
            raise ConfigError(key.strip(), value, f"is not a YAML value ({problem})") from None
    return out


def _controller(args: argparse.Namespace) -> str:
    from_sta = "ismpc-sta" if args.sta == "on" else "ismpc"
    if args.controller is None:
        return from_sta
    if args.sta == "off" and args.controller != "ismpc":
        raise ConfigError("sta", args.sta, f"contradicts --controller {args.controller}")
    return args.controller


# -------------------------------------------------------------------------------- commands


def _simulate(args: argparse.Namespace) -> int:
    duration = check_duration("duration", args.duration)
    velocity = check_velocity(args.velocity)
    yaw_rate = check_yaw_rate(args.yaw_rate)
    push = check_push(args.push)
    config: RobotConfig = with_footprint(
        load_robot(args.robot, parse_overrides(args.set)), check_footprint(args.footprint)
    )
    backend = check_backend(args.backend)
    controller = _controller(args)
    out = output_directory(args.out)
    settings = {
        "controller": controller,
        "robot": args.robot,
        "duration_s": duration,
        "velocity_mps": list(velocity or config.walk_velocity_mps),
        "yaw_rate_rad_s": yaw_rate or 0.0,
        "push": list(args.push) if args.push else None,
        "backend": backend or config.qp_backend,
    }
    if yaw_rate:
        result = _simulate_turning(
            controller, config, duration, velocity, yaw_rate, push, backend, settings
        )
    else:
        result = run_controller(
            controller,
            config,
            duration,
            velocity_mps=velocity,
            push=push,
            backend=backend,
            settings=settings,
        )
    document = result.as_json()
    (out / "run.json").write_text(json.dumps(document))
    from .plotting import plot_run

    plot_run(document, out / "run.png", title=f"{args.robot}, {controller}")
    ticks = result.ticks
    status = (
        f"FELL at t = {result.failure_time_s:.2f} s: {result.failure_reason}"
        if result.fell
        else "walked without failure"
    )
    print(f"{args.robot} ({controller}): {len(ticks)} ticks, {status}")
    turned = turning_summary(ticks)
    if turned is not None:
        print("  " + turned)
    for line in timing_summary(ticks):
        print("  " + line)
    print(f"wrote {out / 'run.json'} and {out / 'run.png'}")
    return 0


def _simulate_turning(
    controller: str,
    config: RobotConfig,
    duration: float,
    velocity: tuple[float, float] | None,
    yaw_rate: float,
    push: Push | None,
    backend: str | None,
    settings: dict,
):
    """The closed loop of an IS-MPC controller on a twist command (core.simulation.simulate).

    Raises:
        ConfigError: the DCM baseline, which walks straight only.

    """
    from ..core.simulation import simulate
    from ..research.controllers import timing_adapter_for

    if controller == "dcm-sta":
        raise ConfigError(
            "yaw-rate",
            yaw_rate,
            "the DCM baseline (dcm-sta) walks straight: use ismpc or ismpc-sta",
        )
    return simulate(
        config,
        duration,
        velocity_mps=velocity,
        push=push,
        timing_adapter=timing_adapter_for(controller, config),
        backend=backend,
        settings=settings,
        yaw_rate_rad_s=yaw_rate,
    )


def turning_summary(ticks: list[dict]) -> str | None:
    """How far the walk turned: the support footstep's yaw at the end [rad, deg] (None: none)."""
    yaws = [tick["footstep_yaws"][1] for tick in ticks if "footstep_yaws" in tick]
    if not yaws or not any(yaws):
        return None
    return f"turned by {yaws[-1]:.3f} rad ({math.degrees(yaws[-1]):.1f} deg, support footstep)"


def timing_summary(ticks: list[dict]) -> list[str]:
    """One line per step whose landing time STA moved: candidate -> adapted, rules used."""
    lines = []
    first: dict[tuple[float, int], dict] = {}
    for tick in ticks:
        status = tick.get("sta_status")
        if status is None or StaStatus(status).keeps_candidate or "support_ramp_s" not in tick:
            continue
        step = round(tick["support_ramp_s"][0], 6), tick["support_side"]
        entry = first.setdefault(
            step, {"from": tick["candidate_next_landing_s"], "t0": tick["t"], "rules": set()}
        )
        entry["to"] = tick["adapted_next_landing_s"]
        entry["t1"] = tick["t"]
        entry["rules"].add(status)
    for entry in first.values():
        lines.append(
            f"STA t = {entry['t0']:.2f}-{entry['t1']:.2f} s: next landing "
            f"{entry['from']:.3f} -> {entry['to']:.3f} s ({entry['to'] - entry['from']:+.3f} s; "
            f"{', '.join(sorted(entry['rules']))})"
        )
    return lines


def demo_timeout_s(duration_s: float, real_time_factor: float) -> float:
    """How long the demo's graph may run [s]: start-up, then twice the paced walk."""
    pace = 1.0 / real_time_factor if real_time_factor > 0.0 else 5.0
    return 120.0 + 2.0 * duration_s * pace


def check_body_options(
    args: argparse.Namespace,
) -> tuple[tuple[float, float, float, float, float] | None, str | None]:
    """The demo's pendulum (mass, length, angle, t0, direction) and body URDF, validated.

    Raises:
        ConfigError: a body option without the mujoco plant, the mujoco plant for a robot
            without a body, a pendulum out of bounds, a URDF that is not a readable file.

    """
    if args.plant != "mujoco":
        for name, value in (("pendulum", args.pendulum), ("urdf", args.urdf)):
            if value is not None:
                raise ConfigError(name, value, "needs --plant mujoco")
        return None, None
    if args.robot != "nao":
        raise ConfigError("plant", "mujoco", f"has a body for nao only, not {args.robot}")
    pendulum = None
    if args.pendulum is not None:
        values = list(args.pendulum)
        if len(values) not in (4, 5):
            raise ConfigError(
                "pendulum", values, "MASS LENGTH ANGLE_DEG T0 [DIRECTION_DEG] expected"
            )
        if len(values) == 4:
            values.append(0.0)
        bounds = (
            ("mass", 1e-3, MAX_PENDULUM_KG),
            ("length", 0.05, 5.0),
            ("angle", 0.1, 90.0),
            ("t0", 0.0, MAX_DURATION_S),
            ("direction", -360.0, 360.0),
        )
        for value, (name, low, high) in zip(values, bounds):
            if not (math.isfinite(value) and low <= value <= high):
                raise ConfigError(f"pendulum {name}", value, f"must be in [{low:g}, {high:g}]")
        pendulum = tuple(float(v) for v in values)
    urdf = None
    if args.urdf is not None:
        path = Path(args.urdf)
        if not path.is_file() or not os.access(path, os.R_OK):
            raise ConfigError("urdf", args.urdf, "is not a readable file")
        urdf = str(path.resolve())
    return pendulum, urdf


def _demo(args: argparse.Namespace) -> int:
    from .graph import GraphRun, demo, format_summary

    load_robot(args.robot)
    if args.no_push and args.push:
        raise ConfigError("push", args.push, "--push and --no-push exclude each other")
    pendulum, urdf = check_body_options(args)
    push = (
        None
        if args.no_push or (pendulum is not None and not args.push)
        else (tuple(args.push) if args.push else get_robot(args.robot).demo_push)
    )
    check_push(push)
    duration = check_duration("duration", args.duration)
    velocity = check_velocity(args.velocity)
    yaw_rate = check_yaw_rate(args.yaw_rate)
    cmd_vel = None
    if velocity is not None or yaw_rate is not None:
        vx, vy = velocity or load_robot(args.robot).walk_velocity_mps
        cmd_vel = (vx, vy, yaw_rate or 0.0)
    rtf = args.real_time_factor
    if not (rtf == 0.0 or MIN_REAL_TIME_FACTOR <= rtf <= MAX_REAL_TIME_FACTOR):
        raise ConfigError(
            "real-time-factor",
            rtf,
            f"must be 0 (lock-step as fast as possible) or in "
            f"[{MIN_REAL_TIME_FACTOR:g}, {MAX_REAL_TIME_FACTOR:g}]",
        )
    if args.clock == "wall" and (
        args.plant != "mujoco" or args.state != "estimator" or rtf != 1.0
    ):
        raise ConfigError(
            "clock",
            "wall",
            "the wall clock is a robot's: --plant mujoco --state estimator --real-time-factor 1",
        )
    out = output_directory(args.out)
    summary = demo(
        GraphRun(
            robot=args.robot,
            duration_s=duration,
            push=push,
            sta=args.sta == "on",
            out_dir=out,
            real_time_factor=rtf,
            timeout_s=demo_timeout_s(duration, rtf),
            plant=args.plant,
            urdf_path=urdf,
            pendulum=pendulum,
            state_source="estimator" if args.state == "estimator" else "ground_truth",
            clock=args.clock,
            cmd_vel=cmd_vel,
        )
    )
    print(format_summary(summary))
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from ..research.sweep import SweepSpec, sweep

    overrides = parse_overrides(args.set)
    # validate everything before starting processes
    with_footprint(load_robot(args.robot, overrides), check_footprint(args.footprint))
    check_sweep_push(args.push_time, args.push_duration)
    workers = check_count("workers", args.workers, 1, MAX_WORKERS)
    scan = check_scan(args.scan)
    json_out = output_file("json", args.json)
    spec = SweepSpec(
        args.robot,
        args.controller,
        args.axis,
        args.push_time,
        args.push_duration,
        args.footprint,
        tuple(sorted(overrides.items())),
    )
    result = sweep(spec, workers=workers, scan_step_n=scan)
    lo, hi = result["interval_n"]
    print(
        f"{args.robot} {args.controller} {args.axis}: withstands [{lo:.1f}, {hi:.1f}] N "
        f"(push at {args.push_time:g} s for {args.push_duration:g} s, "
        f"{len(result['runs'])} runs, {result['wall_time_s']:.1f} s)"
    )
    if json_out is not None:
        json_out.write_text(json.dumps(result, indent=2))
        print(f"wrote {json_out}")
    return 0


def _replay(args: argparse.Namespace) -> int:
    from .replay import main as replay_main

    if args.robot is not None:
        load_robot(args.robot)
    if not Path(args.bag).exists():
        raise ConfigError("bag", args.bag, "no such file or directory")
    output_directory(args.out)
    report = output_file("report", args.report)
    return replay_main(args.bag, args.robot, None if report is None else str(report), args.out)


def _reproduce(args: argparse.Namespace) -> int:
    from ..research.sweep import SECTIONS, format_reproduction, reproduce

    if args.section not in SECTIONS:
        raise ConfigError("section", args.section, f"must be one of {', '.join(SECTIONS)}")
    overrides = parse_overrides(args.set)
    load_robot(SECTIONS[args.section]["robot"], overrides)
    if args.push_time is not None:
        check_sweep_push(args.push_time, 0.1)
    scan = check_scan(args.scan)
    json_out = output_file("json", args.json)
    report = reproduce(
        args.section,
        overrides,
        push_time_s=args.push_time,
        require_recovery=args.require_recovery,
        scan_step_n=scan,
        fast_zmp_pass=not args.no_fast_zmp,
    )
    print(format_reproduction(report))
    if json_out is not None:
        json_out.write_text(json.dumps(report, indent=2))
    return 0


def _figures(args: argparse.Namespace) -> int:
    from ..research.figures import draw_all

    for path in draw_all(output_directory(args.out)):
        print(f"wrote {path}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from ..research.bench import main as bench_main

    ticks = check_count("ticks", args.ticks, MIN_TICKS, MAX_TICKS)
    json_out = output_file("json", args.json)
    return bench_main(ticks, None if json_out is None else str(json_out))


def _faults(args: argparse.Namespace) -> int:
    from .faults import main as faults_main

    load_robot(args.robot)
    json_out = output_file("json", args.json)
    return faults_main(
        args.robot,
        args.fault,
        str(output_directory(args.out)),
        None if json_out is None else str(json_out),
    )


def _campaign(args: argparse.Namespace) -> int:
    from ..research.campaign import (
        NO_MODEL_ERRORS,
        CampaignSpec,
        ModelErrorRanges,
        format_summary,
        run_campaign,
        write_outputs,
    )

    load_robot(args.robot)
    pendulum = None
    angles: tuple[float, ...] = ()
    if args.pendulum is not None:
        if len(args.pendulum) < 3:
            raise ConfigError(
                "pendulum", args.pendulum, "MASS LENGTH ANGLE_DEG [ANGLE_DEG ...] expected"
            )
        pendulum = (float(args.pendulum[0]), float(args.pendulum[1]))
        angles = tuple(float(a) for a in args.pendulum[2:])
    impulses = tuple(args.impulse) if args.impulse else (CAMPAIGN_IMPULSE_NS,)
    spec = CampaignSpec(
        robot=args.robot,
        direction=args.direction,
        impulses_ns=impulses,
        push_duration_s=args.push_duration,
        pendulum=pendulum,
        pendulum_angles_deg=angles,
        sta_modes={"on": (True,), "off": (False,), "both": (True, False)}[args.sta],
        trials=args.trials,
        seed=check_count("seed", args.seed, 0, 2**31 - 1),
        engine=args.engine,
        workers=check_count("workers", args.workers, 1, MAX_WORKERS),
        model_errors=NO_MODEL_ERRORS if args.no_model_errors else ModelErrorRanges(),
        keep_bags=args.keep_bags,
        out_dir=str(output_directory(args.out)),
        phase_paired=args.phase_paired,
        velocity_fusion_s=args.velocity_fusion,
    )
    json_out = output_file("json", args.json)
    report = run_campaign(spec)
    paths = write_outputs(report, spec.out_dir, json_out)
    print(format_summary(report))
    print(f"wrote {', '.join(paths.values())}")
    return 0


COMMANDS = {
    "simulate": _simulate,
    "sweep": _sweep,
    "demo": _demo,
    "replay": _replay,
    "reproduce": _reproduce,
    "figures": _figures,
    "bench": _bench,
    "faults": _faults,
    "campaign": _campaign,
}


def one_line(error: BaseException) -> str:
    """An error's message on one line (YAML and OS errors may span several)."""
    return " ".join(str(error).split()) or type(error).__name__


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 and one stderr line on bad input)."""
    try:
        args = _parser().parse_args(argv)
        return COMMANDS[args.command](args)
    except (IsmpcError, BagError, OSError, yaml.YAMLError, UsageError) as exc:
        print(f"error: {one_line(exc)}", file=sys.stderr)
        return 2

"""IS-MPC's tick replayed: the same closed-loop ticks timed many times, the minimum kept.

``make bench`` times each tick once, in the closed loop, where the plant runs between ticks
(the QP's data are cold) and a loaded machine's preemptions land in the p99. This benchmark
captures the ticks of each of the bench's walks (``bench.bench_walks``: forward and turning;
time, plan and LIP state at every ``IsMpc.solve`` of a closed loop),
then replays them through fresh ``IsMpc`` objects for several rounds, each tick prepared
(``IsMpc.prepare(plan, t_s)``) before it as the gait generator node does when the candidate
timing comes, and keeps per tick the minimum over the rounds of the wall time of
``IsMpc.solve``: the work the state's arrival costs, without the preemptions. It prints per
walk the median and p99 of those minima and their ratios to the forward walk's.

With ``--state-noise S`` the captured walks are closed on a noisy measurement: each tick's CoM
position and velocity reach IS-MPC with Gaussian noise of S [m] and S [m/s] (seeded; the ZMP,
IS-MPC's own state, is exact), as an estimator's would; the warm starts then meet the active-set
changes a robot's ticks meet, which the noise-free LIP loop spares them.

With ``--baseline FILE`` (a copy of ``core/ismpc.py``, e.g. from ``git show REV:...``) it
compares two implementations on the same ticks, solved alternately tick by tick (the order
swapped every tick and round, so that a drift of the host's speed falls on both), and prints the
median over the ticks of the per-tick ratio (this tree over the baseline): the figure to quote
for an optimization on a machine whose speed drifts.

``python -m ismpc_ros.research.tick_replay [--robot ROBOT ...] [--ticks N] [--rounds R]
[--state-noise S] [--baseline FILE]``. No ROS.
"""

from __future__ import annotations

import argparse
import importlib.util
import inspect
import math
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from ..core import ismpc
from ..core.config import RobotConfig
from ..core.footsteps import FootstepPlan
from ..core.simulation import ClosedLoop
from ..robots import known_robots, load_robot
from .bench import bench_walks

#: one tick as IsMpc.solve received it: time [s], plan, LIP state (2, 3)
Tick = tuple[float, FootstepPlan, np.ndarray]


def capture(
    config: RobotConfig,
    velocity_mps: tuple[float, float] | None,
    yaw_rate_rad_s: float,
    num_ticks: int,
    state_noise: float = 0.0,
    seed: int = 0,
) -> tuple[list[Tick], list[np.ndarray | None]]:
    """The ticks of a closed-loop walk and the ZMP velocities IS-MPC gave at each.

    With state_noise, IS-MPC sees each tick's CoM position and velocity with Gaussian noise
    of that standard deviation ([m], [m/s]) and the walk is closed on what it computed.
    """
    loop = ClosedLoop(config, velocity_mps, yaw_rate_rad_s=yaw_rate_rad_s)
    mpc = loop.gait.mpc
    solve = mpc.solve
    ticks: list[Tick] = []
    answers: list[np.ndarray | None] = []
    rng = np.random.default_rng(seed)
    noise_scale = np.array([state_noise, state_noise, 0.0])  # the ZMP is IS-MPC's own

    def recording(t_s: float, plan: FootstepPlan, state: np.ndarray) -> ismpc.MpcSolution:
        state = np.array(state, dtype=float)
        if state_noise > 0.0:
            state += rng.standard_normal(state.shape) * noise_scale
        ticks.append((t_s, plan, state))
        solution = solve(t_s, plan, state)
        answers.append(solution.zmp_velocities_mps.copy() if solution.found else None)
        return solution

    mpc.solve = recording  # this loop's IsMpc only
    for _ in range(num_ticks):
        record = loop.step()
        if "fell" in record:
            raise RuntimeError(f"the walk fell: {record['fell']}")
    return ticks, answers


def load_baseline(path: str | Path) -> ModuleType:
    """A copy of core/ismpc.py as a module of the package (its relative imports resolve)."""
    spec = importlib.util.spec_from_file_location("ismpc_ros.core._baseline_ismpc", path)
    if spec is None or spec.loader is None:
        raise ValueError(f"cannot load {path}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def replay(
    config: RobotConfig, ticks: list[Tick], rounds: int, modules: tuple[ModuleType, ...]
) -> tuple[np.ndarray, list[list[np.ndarray | None]]]:
    """Per module and tick, the minimum over the rounds of IsMpc.solve's wall time [s].

    Each round builds a fresh IsMpc per module; a tick is prepared before it is timed (a
    baseline whose prepare has no t_s prepares the tick's plan only).
    The modules take turns within each tick, in an order that alternates with the tick and
    the round. Also returns each module's ZMP velocities of the first round.
    """
    times = np.full((len(modules), len(ticks)), np.inf)
    answers: list[list[np.ndarray | None]] = [[] for _ in modules]
    clock = time.perf_counter
    # a baseline older than IsMpc.prepare(plan, t_s) prepares the plan only
    timed = ["t_s" in inspect.signature(module.IsMpc.prepare).parameters for module in modules]
    for r in range(rounds):
        mpcs = [module.IsMpc(config) for module in modules]
        for k, (t_s, plan, state) in enumerate(ticks):
            order = range(len(modules)) if (k + r) % 2 == 0 else reversed(range(len(modules)))
            for i in order:
                mpc = mpcs[i]
                if timed[i]:
                    mpc.prepare(plan, t_s)
                else:
                    mpc.prepare(plan)
                started = clock()
                solution = mpc.solve(t_s, plan, state)
                elapsed = clock() - started
                if elapsed < times[i, k]:
                    times[i, k] = elapsed
                if r == 0:
                    found = solution.found
                    answers[i].append(solution.zmp_velocities_mps.copy() if found else None)
    return times, answers


def run(
    robots: list[str],
    num_ticks: int,
    rounds: int,
    baseline: str | None = None,
    state_noise: float = 0.0,
) -> dict[str, Any]:
    """Capture and replay every walk of every robot; the figures of format_report."""
    modules: tuple[ModuleType, ...] = (ismpc,)
    if baseline is not None:
        modules = (ismpc, load_baseline(baseline))
    report: dict[str, Any] = {
        "ticks": num_ticks,
        "rounds": rounds,
        "baseline": baseline,
        "state_noise": state_noise,
    }
    for robot in robots:
        config = load_robot(robot)
        rows = {}
        for name, (velocity, omega) in bench_walks(config).items():
            ticks, captured = capture(config, velocity, omega, num_ticks, state_noise)
            times, answers = replay(config, ticks, rounds, modules)
            us = times * 1e6
            row: dict[str, Any] = {
                "median_us": float(np.median(us[0])),
                "p99_us": float(np.percentile(us[0], 99)),
                "replay_matches_capture": _same(answers[0], captured),
            }
            if baseline is not None:
                row["baseline_median_us"] = float(np.median(us[1]))
                row["baseline_p99_us"] = float(np.percentile(us[1], 99))
                row["ratio_median"] = float(np.median(us[0] / us[1]))
                row["baseline_max_dzdot_mps"] = _largest_difference(answers[0], answers[1])
            rows[name] = row
        report[robot] = rows
    return report


def _same(a: list[np.ndarray | None], b: list[np.ndarray | None]) -> bool:
    """Whether two runs gave the same ZMP velocities at every tick, to the bit."""
    return len(a) == len(b) and all(
        (x is None and y is None) or (x is not None and y is not None and np.array_equal(x, y))
        for x, y in zip(a, b)
    )


def _largest_difference(a: list[np.ndarray | None], b: list[np.ndarray | None]) -> float:
    """The largest ZMP velocity difference between two runs [m/s] (inf: one failed alone)."""
    largest = 0.0
    for x, y in zip(a, b):
        if (x is None) != (y is None):
            return float("inf")
        if x is not None:
            largest = max(largest, float(np.max(np.abs(x - y))))
    return largest


def format_report(report: dict[str, Any]) -> str:
    """The report as a table per robot."""
    lines = [
        f"IS-MPC ticks replayed: {report['ticks']} closed-loop ticks per walk, the minimum of "
        f"{report['rounds']} rounds per tick (wall time of IsMpc.solve, each tick prepared "
        "before it)"
        + (f"; CoM measured with noise {report['state_noise']:g}" if report["state_noise"] else "")
    ]
    paired = report["baseline"] is not None
    for robot, rows in report.items():
        if not isinstance(rows, dict):
            continue
        forward = rows["forward"]
        header = f"  {robot:6} walk              median      p99   med x   p99 x"
        if paired:
            header += "   baseline med / p99   this / baseline (per tick)   max |dzdot|"
        lines.append(header)
        for name, row in rows.items():
            line = (
                f"  {'':6} {name:17} {row['median_us']:6.0f}us {row['p99_us']:6.0f}us "
                f"{row['median_us'] / forward['median_us']:6.2f}x "
                f"{row['p99_us'] / forward['p99_us']:6.2f}x"
            )
            if paired:
                line += (
                    f"   {row['baseline_median_us']:6.0f} / {row['baseline_p99_us']:6.0f}us"
                    f"   {row['ratio_median']:26.3f}   {row['baseline_max_dzdot_mps']:.1e}"
                )
            if not row["replay_matches_capture"]:
                line += "   (replay differs from the closed loop!)"
            lines.append(line)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line: capture, replay, print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", nargs="+", choices=known_robots(), default=known_robots())
    parser.add_argument("--ticks", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=9)
    parser.add_argument("--baseline", default=None, help="a copy of core/ismpc.py to compare")
    parser.add_argument(
        "--state-noise", type=float, default=0.0, help="CoM measurement noise [m], [m/s]"
    )
    args = parser.parse_args(argv)
    if args.ticks < 10 or args.rounds < 1:
        parser.error("--ticks must be at least 10 and --rounds at least 1")
    if not (math.isfinite(args.state_noise) and 0.0 <= args.state_noise <= 0.01):
        parser.error("--state-noise must be in [0, 0.01]")
    report = run(args.robot, args.ticks, args.rounds, args.baseline, args.state_noise)
    print(format_report(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

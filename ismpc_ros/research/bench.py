"""Benchmarks printed by ``python -m ismpc_ros bench``: per-tick cost of the controllers.

Each figure comes from a receding-horizon closed loop walking the LIP plant, so the QPs are the
ones the controller really meets (warm starts, footstep changes, landings). Machines are noisy:
read the medians and the ratios between rows measured in the same run.
"""

from __future__ import annotations

import json
import platform
from pathlib import Path
from typing import Any

import numpy as np

from ..core.config import RobotConfig
from ..core.dcm_sta import bench_dcm
from ..core.errors import ConfigError
from ..core.qp_backends import installed_backends
from ..core.simulation import ClosedLoop, Push
from ..core.sta import StepTimingAdapter
from ..core.timing import StaStatus
from ..robots import get_robot, known_robots, load_robot
from .controllers import with_footprint

MIN_TICKS = 1000


def _stats_us(samples_s: list[float]) -> dict[str, float]:
    values = np.asarray(samples_s) * 1e6
    return {
        "median_us": float(np.median(values)),
        "p99_us": float(np.percentile(values, 99)),
        "max_us": float(np.max(values)),
    }


def turning_walks(config: RobotConfig) -> dict[str, tuple[tuple[float, float], float]]:
    """The bench's turning walks: name -> (velocity (vx, vy) in the base frame [m/s], omega).

    Turning in place at the per-step rotation limit, and circles of 1 m and 1/3 m radius at
    0.1 m/s (omega = v / r = 0.1 and 0.3 rad/s): every window then holds footsteps of different
    yaws, so every tick solves the coupled QP (ismpc.py).
    """
    return {
        "turn in place": ((0.0, 0.0), config.max_step_yaw_rad / config.step_duration_s),
        "circle r = 1 m": ((0.1, 0.0), 0.1),
        "circle r = 0.33 m": ((0.1, 0.0), 0.3),
    }


def bench_walks(config: RobotConfig) -> dict[str, tuple[tuple[float, float] | None, float]]:
    """The forward walk (None: the config's velocity, no turn), then the turning walks."""
    return {"forward": (None, 0.0), **turning_walks(config)}


def bench_ismpc(
    config: RobotConfig,
    backend: str,
    num_ticks: int,
    velocity_mps: tuple[float, float] | None = None,
    yaw_rate_rad_s: float = 0.0,
    walk: str = "forward",
) -> dict[str, Any]:
    """Per-tick build and solve cost of IS-MPC (both axes) over a walk (default: forward).

    Wall times, and the thread's CPU time of build and solve together ("cpu"): on a loaded
    machine the wall p99 measures the preemption, the CPU p99 the work. The tick is what the
    state's arrival costs; the plan's data, and the tick's QPs up to the state, are prepared
    before it ("prepare", as the gait generator node does when the candidate timing comes,
    while STA works): "with_prepare" is the sum, what one thread doing both in turn would pay.
    """

    def new_loop() -> ClosedLoop:
        return ClosedLoop(config, velocity_mps, backend=backend, yaw_rate_rad_s=yaw_rate_rad_s)

    loop = new_loop()
    build: list[float] = []
    solve: list[float] = []
    total: list[float] = []
    cpu: list[float] = []
    prepare: list[float] = []
    with_prepare: list[float] = []
    failures = 0
    for _ in range(num_ticks):
        record = loop.step()
        build.append(record["qp_build_time_s"])
        solve.append(record["qp_solve_time_s"])
        total.append(record["qp_build_time_s"] + record["qp_solve_time_s"])
        prepare.append(record["prepare_time_s"])
        with_prepare.append(total[-1] + prepare[-1])
        solution = loop.last_solution
        if solution is not None:
            cpu.append(solution.cpu_time_s)
        if "fell" in record:
            failures += 1
            loop = new_loop()
    return {
        "walk": walk,
        "backend": backend,
        "ticks": num_ticks,
        "failures": failures,
        "build": _stats_us(build),
        "solve": _stats_us(solve),
        "total": _stats_us(total),
        "cpu": _stats_us(cpu) if cpu else None,
        "prepare": _stats_us(prepare),
        "with_prepare": _stats_us(with_prepare),
    }


def bench_sta(config: RobotConfig, num_ticks: int) -> dict[str, Any]:
    """QP-STA per tick: the exact 1-D solve alone, and set-up (F_est, timing) plus solve.

    Ticks where QP-STA was infeasible and the Sect. V-C search ran count in the solve figures
    but not in set-up + solve; the search has its own benchmark (bench_next_step_rule).

    The walk is given the robot's demo push (RobotSpec.demo_push: Sect. V-A's (97.5, -136.5) N
    at 2.7 s for 0.1 s on HRP-4), so that the adaptation acts on some ticks; a fresh walk starts
    whenever one ends.
    """
    fx, fy, start_s, duration_s = get_robot(config.robot_name).demo_push
    push = Push((fx, fy), start_s, duration_s)
    solve: list[float] = []
    total: list[float] = []
    adapted = searched = 0
    loop = ClosedLoop(config, timing_adapter=StepTimingAdapter(config))
    while len(solve) < num_ticks:
        record = loop.step(push)
        if "sta_solve_time_s" in record:
            solve.append(record["sta_solve_time_s"])
            if "sta_following_step_time_s" in record:
                searched += 1  # timed on its own: bench_next_step_rule
            else:
                total.append(record["sta_time_s"])
            adapted += not StaStatus(record["sta_status"]).keeps_candidate
        if "fell" in record or loop.time_s > 8.0:
            loop = ClosedLoop(config, timing_adapter=StepTimingAdapter(config))
    return {
        "ticks": len(solve),
        "adapted_ticks": adapted,
        "searched_ticks": searched,
        "solve": _stats_us(solve),
        "setup_and_solve": _stats_us(total),
    }


def bench_next_step_rule(config: RobotConfig, walks: int = 12) -> dict[str, Any]:
    """The Sect. V-C search over the next step's duration, on the ticks where it runs."""
    # the push after which QP-STA has no feasible timing, so the next-step rule of Sect. V-C
    # runs, and the foot half-size it needs (the robot's RobotSpec.rule_push)
    rule = get_robot(config.robot_name).rule_push
    if rule is None:
        raise ConfigError("robot", config.robot_name, "has no rule_push in its RobotSpec")
    footprint, push = rule
    config = with_footprint(config, footprint)
    samples: list[float] = []
    for _ in range(walks):
        loop = ClosedLoop(config, timing_adapter=StepTimingAdapter(config))
        while loop.time_s < push.end_s + 1.0:
            record = loop.step(push)
            if "sta_following_step_time_s" in record:
                samples.append(record["sta_following_step_time_s"])
            if "fell" in record:
                break
    return {
        "push": [*push.force_n, push.start_s, push.duration_s],
        "footprint_m": footprint,
        "runs": len(samples),
        "search": _stats_us(samples) if samples else None,
    }


def run_bench(
    ticks: int = MIN_TICKS,
    robots: tuple[str, ...] | None = None,
    backends: list[str] | None = None,
) -> dict[str, Any]:
    """Run every benchmark and return the figures as a JSON-able document."""
    ticks = max(int(ticks), MIN_TICKS)
    names = backends or installed_backends()
    report: dict[str, Any] = {
        "machine": {"python": platform.python_version(), "processor": platform.machine()},
        "ismpc": {},
    }
    for robot in robots or known_robots():
        config = load_robot(robot)
        rows = [bench_ismpc(config, name, ticks) for name in names]
        # the turning walks beside a forward walk measured just before them, so that their
        # ratios to it compare figures of the same minute on a machine whose load changes
        turning = [
            bench_ismpc(config, config.qp_backend, ticks, velocity, yaw_rate, walk)
            for walk, (velocity, yaw_rate) in bench_walks(config).items()
        ]
        report["ismpc"][robot] = {
            "sampling_time_s": config.sampling_time_s,
            "horizon_steps": config.horizon_steps,
            "package_backend": config.qp_backend,
            "rows": rows,
            "turning_rows": turning,
        }
        report.setdefault("sta", {})[robot] = bench_sta(config, ticks)
        spec = get_robot(robot)
        if spec.rule_push is not None:
            report["sta"][robot]["next_step_rule"] = bench_next_step_rule(config)
        report.setdefault("dcm", {})[robot] = bench_dcm(config, ticks)
        if spec.extra_benchmarks is not None:
            report.update(spec.extra_benchmarks(config, ticks))
    return report


def format_report(report: dict[str, Any]) -> str:
    """Human-readable tables of a bench report."""
    lines = []
    for robot, entry in report["ismpc"].items():
        lines.append(
            f"IS-MPC per tick, both axes, {robot} (delta {entry['sampling_time_s']:g} s, "
            f"C = {entry['horizon_steps']}); package backend: {entry['package_backend']}"
        )
        lines.append(
            f"  {'backend':<16}{'build med':>11}{'build p99':>11}{'solve med':>11}"
            f"{'solve p99':>11}{'total med':>11}{'total p99':>11}{'ratio':>8}"
        )
        base = next(
            (r for r in entry["rows"] if r["backend"] == entry["package_backend"]),
            entry["rows"][0],
        )
        for row in entry["rows"]:
            ratio = row["total"]["median_us"] / base["total"]["median_us"]
            mark = " *" if row["backend"] == entry["package_backend"] else ""
            lines.append(
                f"  {row['backend'] + mark:<16}"
                f"{row['build']['median_us']:>9.1f}us{row['build']['p99_us']:>9.1f}us"
                f"{row['solve']['median_us']:>9.1f}us{row['solve']['p99_us']:>9.1f}us"
                f"{row['total']['median_us']:>9.1f}us{row['total']['p99_us']:>9.1f}us"
                f"{ratio:>7.1f}x" + (f"  ({row['failures']} failures)" if row["failures"] else "")
            )
        walks = entry.get("turning_rows", [])
        if walks:
            lines.append(
                f"  {'walk':<20}{'build med':>11}{'solve med':>11}{'total med':>11}"
                f"{'total p99':>11}{'cpu med':>11}{'cpu p99':>11}{'ratio':>8}{'p99 x':>8}"
                f"{'cpu p99 x':>10}{'prep p99':>11}{'+prep p99':>11}"
            )
            straight = walks[0]
        for row in walks:
            ratio = row["total"]["median_us"] / straight["total"]["median_us"]
            ratio_p99 = row["total"]["p99_us"] / straight["total"]["p99_us"]
            cpu, cpu_straight = row.get("cpu"), straight.get("cpu")
            cpu_text = (
                f"{cpu['median_us']:>9.1f}us{cpu['p99_us']:>9.1f}us" if cpu else f"{'-':>22}"
            )
            cpu_ratio = (
                f"{cpu['p99_us'] / cpu_straight['p99_us']:>9.2f}x"
                if cpu and cpu_straight
                else f"{'-':>10}"
            )
            lines.append(
                f"  {row['walk']:<20}"
                f"{row['build']['median_us']:>9.1f}us{row['solve']['median_us']:>9.1f}us"
                f"{row['total']['median_us']:>9.1f}us{row['total']['p99_us']:>9.1f}us"
                f"{cpu_text}{ratio:>7.2f}x{ratio_p99:>7.2f}x{cpu_ratio}"
                + f"{row['prepare']['p99_us']:>9.1f}us{row['with_prepare']['p99_us']:>9.1f}us"
                + (f"  ({row['failures']} failures)" if row["failures"] else "")
            )
        lines.append(
            f"  ({base['ticks']} receding-horizon ticks per row; backends: ratio = total median "
            f"over the package backend's forward walk, * = package backend; walks: the package "
            f"backend, wall build, solve and total, the thread's CPU time of the tick (cpu), "
            f"ratio, p99 x and cpu p99 x over the forward walk measured just before them; "
            f"prep: the plan's data built when the candidate timing comes, before the tick; "
            f"+prep: the tick and its preparation together)"
        )
        lines.append("")
    for robot, entry in report.get("sta", {}).items():
        lines.append(
            f"QP-STA per tick, {robot} ({entry['ticks']} ticks, {entry['adapted_ticks']} "
            f"adapted, {entry.get('searched_ticks', 0)} with the next-step search, not in "
            f"set-up + solve): solve med {entry['solve']['median_us']:.1f} us, p99 "
            f"{entry['solve']['p99_us']:.1f} us; set-up + solve med "
            f"{entry['setup_and_solve']['median_us']:.1f} us, p99 "
            f"{entry['setup_and_solve']['p99_us']:.1f} us"
        )
        rule = entry.get("next_step_rule")
        if rule and rule["search"]:
            fx, fy, t0, _ = rule["push"]
            lines.append(
                f"  Sect. V-C next-step search, {robot} ({rule['runs']} runs after a ({fx:g}, "
                f"{fy:g}) N push at {t0:g} s): med {rule['search']['median_us']:.1f} us, p99 "
                f"{rule['search']['p99_us']:.1f} us"
            )
    for robot, entry in report.get("dcm", {}).items():
        lines.append(
            f"DCM step timing QP per solve, {robot} ({entry['num_qps']} QPs over "
            f"{entry['num_ticks']} ticks): "
            + ", ".join(
                f"{part} med {entry[part + '_median_us']:.1f} us, "
                f"p99 {entry[part + '_p99_us']:.1f} us"
                for part in ("build", "solve", "total")
            )
        )
    ik = report.get("nao_ik")
    if ik:
        lines.append(
            f"NAO leg IK per command ({ik['cycles']} commands every {ik['cycle_s'] * 1e3:g} ms "
            f"of a walk, warm-started): wall med {ik['median_us']:.1f} us, p99 "
            f"{ik['p99_us']:.1f} us, max {ik['max_us']:.1f} us; CPU med "
            f"{ik['cpu_median_us']:.1f} us, p99 {ik['cpu_p99_us']:.1f} us; "
            f"{ik['mean_iterations']:.2f} iterations on average; largest residuals: sole "
            f"{ik['max_sole_error_m'] * 1e3:.4f} mm, CoM {ik['max_com_error_m'] * 1e3:.4f} mm"
        )
    return "\n".join(lines)


def main(ticks: int, json_out: str | None) -> int:
    """Entry point of ``python -m ismpc_ros bench``."""
    report = run_bench(ticks)
    print(format_report(report))
    if json_out:
        Path(json_out).parent.mkdir(parents=True, exist_ok=True)
        Path(json_out).write_text(json.dumps(report, indent=2))
        print(f"wrote {json_out}")
    return 0

"""Turning on the simulated NAO body (issue 19): a full turn in place and a 1 m circle.

The offline body loop (``sim/body_loop.py``: IS-MPC + STA, the NAO bridge with yawed soles,
the MuJoCo body) walks, for each state source (``ground_truth``: the body's CoM from the
support sole; ``estimator``: leg odometry from the body's sensors):

- a turn in place by yaw rate (velocity 0, ``--turn-rate``, default 0.4 rad/s) until the plan
  has turned by a full turn and a step more;
- a circle of 1 m radius at 0.1 m/s and 0.1 rad/s, once round and a quarter more.

It prints, per walk: fell or not; the final yaw of the plan (the support footstep's) and of
the body's soles; the CoM's distance from the circle (the controller's CoM, read in the plan's
frame, and the body's world CoM); per step, the sole yaw error NAO's shared HipYawPitch leaves
in the IK (the forward kinematics of the commanded angles against the commanded yaw, both
feet) and the body's sole yaw against the plan's (servo tracking and slip). It draws
doc/figures/turning_body.png (matplotlib, Agg).

``python -m ismpc_ros.research.turning_body [--out PNG] [--turn-rate W] [--sources ...]``.
No ROS.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..core.footsteps import wrap_angles
from ..robots import load_robot
from ..sim.body_loop import BodyWalkSettings, run_body_walk

#: the circle's radius [m], speed [m/s] (the core's LIP walk, test_turning_walks)
CIRCLE_RADIUS_M = 1.0
CIRCLE_SPEED_MPS = 0.1
#: the start from rest, left out of the circle's distance [s]
START_S = 2.0
DEFAULT_TURN_RATE_RAD_S = 0.4
#: a step in the figures has at least this many commands (the walk's last, cut short, not)
MIN_COMMANDS = 5
SOURCES = ("ground_truth", "estimator")


def step_intervals(series: dict[str, np.ndarray]) -> list[tuple[float, float]]:
    """The walk's steps as [start, end) intervals [s]: from one landing to the next.

    A landing is a tick whose support side differs from the tick before; the first step
    starts at t = 0 and the last ends at the walk's last tick.
    """
    t = series["t"]
    if len(t) == 0:
        return []
    landings = t[1:][np.diff(series["support_side"]) != 0]
    edges = [0.0, *landings.tolist(), float(t[-1]) + 1e-9]
    return [(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def per_step_yaw_errors(series: dict[str, np.ndarray]) -> list[dict[str, float]]:
    """Per step: the largest sole yaw errors [rad] of the IK and of the body, both feet.

    - ``ik_left``, ``ik_right``: over the step's commands, the largest |yaw the IK's forward
      kinematics reaches - the commanded yaw| (what the shared HipYawPitch leaves);
    - ``body_left``, ``body_right``: over the step's ticks, the largest |the body's sole yaw -
      the plan's| (the servos' tracking and the feet's slip in yaw, accumulated);
    - ``body_gain_left``, ``body_gain_right``: how much that body error grew over the step
      (its last tick minus its first, signed: the slip of the step);
    - ``start_s``, ``end_s``, ``commands``: the step's interval and its number of commands.
    """
    errors = series["ik_sole_yaw_error"]
    t_ik = errors[:, 0] * 1e-9 if len(errors) else np.zeros(0)
    t = series["t"]
    body = {
        side: wrap_angles(series[f"{side}_yaw_body"] - series[f"{side}_yaw_ref"])
        for side in ("left", "right")
    }
    out = []
    for start, end in step_intervals(series):
        ik = (t_ik >= start) & (t_ik < end)
        ticks = (t >= start) & (t < end)
        row: dict[str, float] = {"start_s": start, "end_s": end, "commands": int(ik.sum())}
        for column, side in ((1, "left"), (2, "right")):
            row[f"ik_{side}"] = float(np.abs(errors[ik, column]).max()) if ik.any() else 0.0
            values = body[side][ticks]
            row[f"body_{side}"] = float(np.abs(values).max()) if len(values) else 0.0
            row[f"body_gain_{side}"] = float(values[-1] - values[0]) if len(values) else 0.0
        out.append(row)
    return out


def circle_distance(com_xy: np.ndarray, t: np.ndarray) -> np.ndarray:
    """|distance from the circle's centre (0, R) - R| of each CoM after the start [m]."""
    walking = t >= START_S
    com = np.asarray(com_xy, dtype=float)[walking]
    return np.abs(np.hypot(com[:, 0], com[:, 1] - CIRCLE_RADIUS_M) - CIRCLE_RADIUS_M)


def travelled_deg(com_xy: np.ndarray) -> float:
    """How far round the circle's centre (0, R) the CoM went, unwrapped [deg]."""
    com = np.asarray(com_xy, dtype=float)
    angle = np.unwrap(np.arctan2(com[:, 0], CIRCLE_RADIUS_M - com[:, 1]))
    return float(np.degrees(angle[-1] - angle[0]))


def planned_heading(series: dict[str, np.ndarray]) -> float:
    """The plan's heading at the end [rad]: the mean of the two soles' planned yaws."""
    return float(0.5 * (series["left_yaw_ref"][-1] + series["right_yaw_ref"][-1]))


def body_heading(series: dict[str, np.ndarray]) -> float:
    """The body's heading at the end [rad]: the mean of its soles' yaws, unwrapped."""
    left = np.unwrap(series["left_yaw_body"])
    right = np.unwrap(series["right_yaw_body"])
    return float(0.5 * (left[-1] + right[-1]))


def turn_duration_s(turn_rate_rad_s: float, robot: str = "nao") -> float:
    """How long the turn in place walks: a full turn of the plan and two steps more [s].

    The steps take up to about 1.3 T_s on the body (STA lengthens some), so the walk is
    long enough for the plan to reach 2 pi at the nominal step's yaw.
    """
    config = load_robot(robot)
    steps = math.ceil(2.0 * math.pi / (abs(turn_rate_rad_s) * config.step_duration_s)) + 2
    return round(1.3 * steps * config.step_duration_s + 1.0, 1)


def summarize(name: str, result: dict[str, Any]) -> dict[str, Any]:
    """The figures of one walk (the module docstring's list)."""
    series = result["series"]
    steps = [r for r in per_step_yaw_errors(series) if r["commands"] >= MIN_COMMANDS]
    ik = np.array([max(r["ik_left"], r["ik_right"]) for r in steps]) if steps else np.zeros(1)
    body = np.array([max(r["body_left"], r["body_right"]) for r in steps]) if steps else ik
    gains = np.array([[r["body_gain_left"], r["body_gain_right"]] for r in steps])
    out: dict[str, Any] = {
        "walk": name,
        "fell": result["fell"],
        "failure": result["failure"],
        "walked_s": round(result["walked_s"], 2),
        "steps": len(steps),
        "sta_adapted_ticks": int(np.sum(series["sta_status"] == "adapted")),
        "planned_yaw_deg": round(math.degrees(planned_heading(series)), 2),
        "body_yaw_deg": round(math.degrees(body_heading(series)), 2),
        "ik_yaw_error_per_step_deg": {
            "median": float(np.degrees(np.median(ik))),
            "max": float(np.degrees(ik.max())),
        },
        "body_yaw_error_per_step_deg": {
            "median": round(float(np.degrees(np.median(body))), 3),
            "max": round(float(np.degrees(body.max())), 3),
        },
        "body_yaw_slip_per_step_deg": round(float(np.degrees(np.median(gains))), 3)
        if len(gains)
        else 0.0,
        "com_error_mm": result.get("com_error_mm", {}),
    }
    return out


def run_walks(
    sources: tuple[str, ...] = SOURCES,
    turn_rate_rad_s: float = DEFAULT_TURN_RATE_RAD_S,
    circle: bool = True,
) -> dict[str, dict[str, Any]]:
    """Run the turn in place (and the circle) for each state source: name -> result."""
    results: dict[str, dict[str, Any]] = {}
    for source in sources:
        results[f"turn {source}"] = run_body_walk(
            BodyWalkSettings(
                duration_s=turn_duration_s(turn_rate_rad_s),
                velocity_mps=(0.0, 0.0),
                yaw_rate_rad_s=turn_rate_rad_s,
                state_source=source,
            )
        )
        if circle:
            rate = CIRCLE_SPEED_MPS / CIRCLE_RADIUS_M
            results[f"circle {source}"] = run_body_walk(
                BodyWalkSettings(
                    duration_s=round(1.25 * 2.0 * math.pi / rate + START_S, 1),
                    velocity_mps=(CIRCLE_SPEED_MPS, 0.0),
                    yaw_rate_rad_s=rate,
                    state_source=source,
                )
            )
    return results


def plot(results: dict[str, dict[str, Any]], out_png: str | Path) -> Path:
    """Headings over time, the circle's paths, per-step yaw errors (IK and body)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 9), constrained_layout=True)
    ax = axes[0, 0]
    for name, result in results.items():
        s = result["series"]
        if not name.startswith("turn"):
            continue
        planned = 0.5 * (s["left_yaw_ref"] + s["right_yaw_ref"])
        actual = 0.5 * (np.unwrap(s["left_yaw_body"]) + np.unwrap(s["right_yaw_body"]))
        ax.plot(s["t"], np.degrees(planned), lw=1.2, label=f"{name}: plan")
        ax.plot(s["t"], np.degrees(actual), lw=1.0, ls="--", label=f"{name}: body")
    ax.axhline(360.0, color="grey", lw=0.6)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("heading (mean sole yaw) [deg]")
    ax.set_title("turn in place", fontsize=10)
    ax.legend(fontsize=7)

    ax = axes[0, 1]
    angles = np.linspace(0.0, 2.0 * math.pi, 400)
    ax.plot(
        CIRCLE_RADIUS_M * np.sin(angles),
        CIRCLE_RADIUS_M * (1.0 - np.cos(angles)),
        color="grey",
        lw=0.8,
        label="circle r = 1 m",
    )
    for name, result in results.items():
        s = result["series"]
        if not name.startswith("circle"):
            continue
        ax.plot(s["com"][:, 0], s["com"][:, 1], lw=1.0, label=f"{name}: CoM, plan frame")
        ax.plot(
            s["com_world"][:, 0],
            s["com_world"][:, 1],
            lw=0.8,
            ls=":",
            label=f"{name}: body CoM, world",
        )
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("1 m circle, 0.1 m/s, 0.1 rad/s", fontsize=10)
    ax.legend(fontsize=7)

    ax = axes[1, 0]
    for name, result in results.items():
        rows = [r for r in per_step_yaw_errors(result["series"]) if r["commands"] >= MIN_COMMANDS]
        worst = [max(r["ik_left"], r["ik_right"]) for r in rows]
        ax.plot(np.degrees(worst), lw=0.9, marker=".", ms=3, label=name)
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("largest |yaw error| in the step, both feet [deg]")
    ax.set_title("IK: reached - commanded sole yaw (one HipYawPitch for both legs)", fontsize=10)
    ax.legend(fontsize=7)
    ax = axes[1, 1]
    for name, result in results.items():
        rows = [r for r in per_step_yaw_errors(result["series"]) if r["commands"] >= MIN_COMMANDS]
        gain = [0.5 * (r["body_gain_left"] + r["body_gain_right"]) for r in rows]
        ax.plot(np.degrees(gain), lw=0.9, marker=".", ms=3, label=name)
    ax.axhline(0.0, color="grey", lw=0.6)
    ax.set_xlabel("step")
    ax.set_ylabel("change of (body - plan) sole yaw over the step, mean of feet [deg]")
    ax.set_title("body: heading lost (or gained) per step", fontsize=10)
    ax.legend(fontsize=7)
    fig.suptitle("NAO on the MuJoCo body turning: IS-MPC + STA, yawed soles", fontsize=11)
    path = Path(out_png)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """Run the walks, print their figures, draw the plot."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="doc/figures/turning_body.png")
    parser.add_argument("--turn-rate", type=float, default=DEFAULT_TURN_RATE_RAD_S)
    parser.add_argument("--sources", nargs="+", choices=SOURCES, default=list(SOURCES))
    parser.add_argument("--no-circle", action="store_true")
    args = parser.parse_args(argv)
    if not 0.0 < abs(args.turn_rate) <= 0.7:
        parser.error("--turn-rate must be in (0, 0.7] rad/s in magnitude")
    results = run_walks(tuple(args.sources), args.turn_rate, not args.no_circle)
    for name, result in results.items():
        figures = summarize(name, result)
        series = result["series"]
        if name.startswith("circle"):
            for label, key in (("plan frame", "com"), ("world", "com_world")):
                d = circle_distance(series[key], series["t"]) * 1e3
                figures[f"circle_distance_mm_{label.replace(' ', '_')}"] = {
                    "median": round(float(np.median(d)), 2),
                    "max": round(float(d.max()), 2),
                }
                figures[f"circle_travelled_deg_{label.replace(' ', '_')}"] = round(
                    travelled_deg(series[key]), 1
                )
        print(figures)
    print("plot:", plot(results, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Check that a graph bag's joint commands put the soles and the CoM on the references.

For every ``joint_commands`` message the forward kinematics of the commanded leg angles is
compared with the gait reference interpolated at the command's stamp, exactly as the bridge
samples it (the reference of t_k for t_k <= t < t_{k+1}, cubic Hermite, the bridge's CoM height
offset). The joint angles fix the robot up to its floating base, so the model is anchored by
one sole on its target and the other sole and the CoM are compared (both anchorings, the worse
one kept): what the robot does with its support foot on the ground.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .bridge import BridgeSettings, GaitReference, gait_reference_of
from .joints import LEG_JOINT_NAMES, VELOCITY_LIMITS
from .model import NaoModel, load_nao_model


def bag_references_and_commands(
    bag_path: str,
) -> tuple[dict[int, GaitReference], list[tuple[int, dict[str, float], dict[str, float]]]]:
    """Gait references (by t_k [ns]), joint commands (stamp [ns], angles, velocities)."""
    from msg_adapters.references import msg_to_reference
    from msg_adapters.stamps import time_to_ns

    from ...tools.bag import BagReader

    references: dict[int, GaitReference] = {}
    commands: list[tuple[int, dict[str, float], dict[str, float]]] = []
    with BagReader(bag_path) as reader:
        for message in reader.messages(["/reference", "/joint_commands"]):
            msg = message.message
            if message.topic == "/reference":
                sample = msg_to_reference(msg)
                references[sample.t_ns] = gait_reference_of(sample)
            else:
                stamp = time_to_ns(msg.header.stamp)
                commands.append(
                    (stamp, dict(zip(msg.name, msg.position)), dict(zip(msg.name, msg.velocity)))
                )
    return references, commands


def joint_command_fidelity(
    bag_path: str,
    settings: BridgeSettings | None = None,
    model: NaoModel | None = None,
    series: bool = False,
) -> dict[str, Any]:
    """Largest sole and CoM errors of a bag's commanded angles, command timing and speed."""
    references, commands = bag_references_and_commands(bag_path)
    return fidelity(references, commands, settings, model, series)


def fidelity(
    references: dict[int, GaitReference],
    commands: list[tuple[int, dict[str, float], dict[str, float]]],
    settings: BridgeSettings | None = None,
    model: NaoModel | None = None,
    series: bool = False,
) -> dict[str, Any]:
    """Largest sole and CoM errors of commanded angles against the references they sample.

    With yawed soles (references with yaws), the anchored sole takes its target's yaw and the
    other sole's yaw is compared too (``max_sole_yaw_error_deg``).

    With ``series`` the result also holds, per checked command, its time, errors, whether a
    velocity limit held it back and the leg joint angles (``series``), for plots.
    """
    import pinocchio as pin

    settings = settings or BridgeSettings()
    model = model or load_nao_model()
    starts = np.array(sorted(references))
    sole_errors: list[float] = []
    com_errors: list[float] = []
    free_sole: list[float] = []  # the commands no velocity limit held back
    free_com: list[float] = []
    rows: dict[str, list] = {
        "t_s": [],
        "sole_error_mm": [],
        "com_error_mm": [],
        "limited": [],
        **{name: [] for name in LEG_JOINT_NAMES},
    }
    previous = None
    max_speed_ratio = 0.0
    max_yaw_error = 0.0  # the soles' yaw, when the references have yaws [rad]
    for stamp, angles, velocities in commands:
        i = int(np.searchsorted(starts, stamp, side="right")) - 1
        if i < 0:
            continue
        reference = references[int(starts[i])]
        if not reference.covers(stamp):
            continue
        com, left, right = reference.sample(stamp)
        com = com + np.array([0.0, 0.0, settings.com_height_offset_m])
        kinematics = model.forward(model.leg_vector(angles))
        worst_sole = worst_com = 0.0
        yaws = reference.sample_yaws(stamp) if reference.sole_yaws_rad is not None else None
        rotations = (
            (np.eye(3), np.eye(3))
            if yaws is None
            else tuple(pin.rpy.rpyToMatrix(0.0, 0.0, yaw) for yaw in yaws)
        )
        for anchor, anchor_target, anchor_rotation, other, other_target, other_rotation in (
            (kinematics.right_sole, right, rotations[1], kinematics.left_sole, left, rotations[0]),
            (kinematics.left_sole, left, rotations[0], kinematics.right_sole, right, rotations[1]),
        ):
            world = pin.SE3(anchor_rotation, anchor_target) * anchor.inverse()
            reached = world * other
            worst_sole = max(worst_sole, float(np.linalg.norm(reached.translation - other_target)))
            worst_com = max(worst_com, float(np.linalg.norm(world.act(kinematics.com) - com)))
            if yaws is not None:  # the other sole's yaw error, about the world z axis
                turn = other_rotation.T @ reached.rotation
                max_yaw_error = max(max_yaw_error, abs(float(np.arctan2(turn[1, 0], turn[0, 0]))))
        sole_errors.append(worst_sole)
        com_errors.append(worst_com)
        # a joint commanded at its velocity limit: the bridge held it back (reported)
        held_back = any(
            abs(velocities.get(n, 0.0)) >= VELOCITY_LIMITS[n] * (1.0 - 1e-6)
            for n in LEG_JOINT_NAMES
        )
        if not held_back:
            free_sole.append(worst_sole)
            free_com.append(worst_com)
        if series:
            rows["t_s"].append(stamp * 1e-9)
            rows["sole_error_mm"].append(worst_sole * 1e3)
            rows["com_error_mm"].append(worst_com * 1e3)
            rows["limited"].append(held_back)
            for name in LEG_JOINT_NAMES:
                rows[name].append(angles[name])
        if previous is not None and stamp > previous[0]:
            dt = (stamp - previous[0]) * 1e-9
            for name in LEG_JOINT_NAMES:
                speed = abs(angles[name] - previous[1][name]) / dt
                max_speed_ratio = max(max_speed_ratio, speed / VELOCITY_LIMITS[name])
        previous = (stamp, angles)
    stamps = np.array([c[0] for c in commands], dtype=np.int64)
    periods_ms = np.diff(stamps) * 1e-6 if len(stamps) > 1 else np.zeros(0)
    out: dict[str, Any] = {
        "commands": len(commands),
        "checked": len(sole_errors),
        "max_sole_error_mm": float(max(sole_errors, default=0.0) * 1e3),
        "max_com_error_mm": float(max(com_errors, default=0.0) * 1e3),
        "velocity_limited": len(sole_errors) - len(free_sole),
        "max_sole_error_mm_unlimited": float(max(free_sole, default=0.0) * 1e3),
        "max_com_error_mm_unlimited": float(max(free_com, default=0.0) * 1e3),
        "stamp_period_ms": sorted(set(np.round(periods_ms, 3).tolist())),
        "joint_names": list(commands[0][1]) if commands else [],
        "max_speed_over_limit": max_speed_ratio,
        "max_sole_yaw_error_deg": float(np.degrees(max_yaw_error)),
    }
    if series:
        out["series"] = rows
    return out


def plot_joint_commands(result: dict[str, Any], out_png: str | Path, title: str = "") -> Path:
    """Leg joint commands over time, and the FK error of each command against its reference.

    Commands held back by a velocity limit are marked; the error axis is logarithmic.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["series"]
    t = np.asarray(rows["t_s"])
    limited = np.asarray(rows["limited"], dtype=bool)
    fig, axes = plt.subplots(3, 1, figsize=(11, 8.5), sharex=True, constrained_layout=True)
    for ax, side in zip(axes[:2], ("L", "R")):
        for name in LEG_JOINT_NAMES:
            if name.startswith(side):
                ax.plot(t, rows[name], lw=1.0, label=name)
        ax.set_ylabel(f"{'left' if side == 'L' else 'right'} leg [rad]")
        ax.legend(fontsize=7, ncol=6, loc="upper right")
    err = axes[2]
    floor = 1e-6
    err.semilogy(t, np.maximum(rows["sole_error_mm"], floor), lw=1.0, label="soles")
    err.semilogy(t, np.maximum(rows["com_error_mm"], floor), lw=1.0, label="CoM")
    if limited.any():
        err.semilogy(
            t[limited],
            np.maximum(np.asarray(rows["sole_error_mm"])[limited], floor),
            "o",
            color="tab:red",
            ms=4,
            label="held back by a velocity limit",
        )
    err.axhline(1.0, color="grey", ls="--", lw=0.8)
    err.axhline(2.0, color="grey", ls=":", lw=0.8)
    err.set_ylabel("FK error [mm]")
    err.set_xlabel("t [s]")
    err.legend(fontsize=8, loc="upper right")
    fig.suptitle(
        title
        or (
            f"{result['commands']} joint commands: FK of the commanded angles "
            "vs the gait references"
        ),
        fontsize=10,
    )
    path = Path(out_png)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def core_walk_fidelity(
    robot: str = "nao",
    duration_s: float = 6.0,
    push: tuple[float, float, float, float] | None = (12.0, 0.0, 2.7, 0.1),
) -> dict[str, Any]:
    """The bridge run offline on a core closed-loop walk (no ROS): its fidelity with series.

    The references are the closed loop's CoM and feet at each tick with finite-difference
    velocities, as the gait generator publishes them.
    """
    from ...core.simulation import Push, simulate
    from ...core.sta import StepTimingAdapter
    from .. import load_robot
    from .bridge import NaoBridge, gait_reference, reference_tables

    config = load_robot(robot)
    run = simulate(
        config,
        duration_s,
        push=Push(push[:2], push[2], push[3]) if push else None,
        timing_adapter=StepTimingAdapter(config),
    )
    delta_ns = int(round(config.sampling_time_s * 1e9))
    tables, velocities = reference_tables(config.com_height_m, run.ticks)
    bridge = NaoBridge()
    references: dict[int, GaitReference] = {}
    commands = []
    for k in range(len(tables) - 1):
        reference = gait_reference(
            k * delta_ns, delta_ns, tables[k], velocities[k], tables[k + 1], velocities[k + 1]
        )
        references[reference.t_ns] = reference
        bridge.add_reference(reference, wall_time_s=0.0)
        for command in bridge.due_commands((k + 1) * delta_ns, wall_time_s=0.0):
            commands.append((command.t_ns, command.positions, command.velocities))
    return fidelity(references, commands, series=True)


def summarize_bridge(bag_path: str | Path, out_dir: str | Path, title: str) -> dict[str, Any]:
    """The demo's bridge entry: the FK check of a graph bag's commands, plotted when any."""
    bridge = joint_command_fidelity(str(bag_path), series=True)
    if bridge["checked"]:
        png = Path(out_dir) / "demo_joints.png"
        plot_joint_commands(
            bridge, png, title=f"{title}: joint commands of nao_bridge_node and their FK error"
        )
        bridge["joints_png"] = str(png)
    bridge.pop("series")
    return bridge


def bridge_summary_lines(bridge: dict[str, Any], node_values: dict[str, Any]) -> list[str]:
    """The demo's text about the joint commands (node_values: the bridge's diagnostics)."""
    lines = [
        f"  nao_bridge_node: {bridge['commands']} joint commands every "
        f"{'/'.join(f'{p:g}' for p in bridge['stamp_period_ms'][:3])} ms, FK of the "
        f"commanded angles vs the references: soles {bridge['max_sole_error_mm']:.3f}"
        f" mm, CoM {bridge['max_com_error_mm']:.3f} mm (without the "
        f"{bridge['velocity_limited']} commands held back by velocity limits: "
        f"{bridge['max_sole_error_mm_unlimited']:.3f} / "
        f"{bridge['max_com_error_mm_unlimited']:.3f} mm"
        + (
            f", sole yaw {bridge['max_sole_yaw_error_deg']:.4f} deg"
            if bridge.get("max_sole_yaw_error_deg")
            else ""
        )
        + "); IK "
        f"{node_values.get('ik_ms_median', '?')} ms median, "
        f"{node_values.get('ik_ms_p99', '?')} ms p99; "
        f"{node_values.get('unreachable', '?')} unreachable, "
        f"{node_values.get('limited_commands', '?')} limited"
    ]
    if bridge.get("joints_png"):
        lines.append(f"  wrote {bridge['joints_png']} (joint commands, FK error)")
    return lines

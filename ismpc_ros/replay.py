"""Bag replay: feed a recorded walk's inputs to the real node graph and validate every cycle.

``python -m ismpc_ros replay BAG [--robot nao] [--report OUT.json] [--out DIR]`` starts the
controller nodes (footstep plan, STA, gait generator: everything but the plant) under sim time,
and replays the bag's inputs in lock-step: ``footstep_plan`` and ``cmd_vel`` as recorded, then,
cycle by cycle, ``/clock`` and the measured state ``com_state`` of t_k, waiting for the graph's
``reference`` of t_k before the next cycle (``external_wrench`` is reported, not replayed: the
measured states already carry the pushes). The graph's outputs go to ``DIR/replay.mcap``.

Each control cycle is checked: it produced exactly one adapted timing and one reference (no gap,
no duplicate); its compute time (state published -> reference received, wall clock) fits the
period; the ZMP of the reference lies in the sliding region of the adapted plan with the chosen
footsteps, the chosen footsteps meet the kinematic constraints, and the adapted step duration
lies in [T_s_min, T_s_max]; and, where the bag holds outputs, the new ones match them. Any
violation makes the exit code 1; the report names the cycle, the check and the values.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .core.footsteps import FootstepPlan
from .graph import GraphRun, default_domain_id, settle, start_nodes, stop_graph
from .nodes.common import TimedPlanDecoder, make_executor
from .robots import load_robot

CONTROLLERS = ("footstep_plan_node", "sta_node", "gait_generator_node")
#: the outputs replayed and checked (the per-cycle chain: plan node -> STA -> gait generator)
OUTPUTS = ("/adapted_timing", "/reference", "/footsteps")


@dataclass(frozen=True)
class Tolerances:
    """How close replayed outputs must be to recorded ones, and constraint slack."""

    position_m: float = 1e-6
    time_s: float = 1e-6
    constraint_m: float = 1e-6
    timing_s: float = 1e-6


def read_inputs(bag: str | Path) -> dict[str, Any]:
    """The replayable inputs and the recorded outputs of a bag, by cycle stamp [ns]."""
    from .bag import BagReader

    states: dict[int, Any] = {}
    recorded: dict[str, dict[int, Any]] = {t: {} for t in OUTPUTS}
    plans, cmd_vels, wrenches = [], [], []
    with BagReader(bag) as reader:
        for topic, _type, _log_ns, msg in reader.messages():
            if isinstance(msg, (bytes, bytearray, memoryview)):
                continue  # a topic this package does not know
            if topic == "/com_state":
                stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
                states.setdefault(stamp, msg)
            elif topic == "/footstep_plan":
                plans.append(msg)
            elif topic == "/cmd_vel":
                cmd_vels.append((len(states), msg))
            elif topic == "/external_wrench":
                wrenches.append(msg)
            elif topic in recorded:
                stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
                recorded[topic].setdefault(stamp, msg)
        custom = dict((reader.metadata or {}).get("custom_data") or {})
    return {"states": dict(sorted(states.items())), "plans": plans, "cmd_vels": cmd_vels,
            "wrenches": wrenches, "recorded": recorded, "settings": custom}


def _progress(done: int, total: int, started: float) -> None:
    width = 30
    filled = int(width * done / max(total, 1))
    sys.stderr.write(f"\rreplay [{'#' * filled}{'.' * (width - filled)}] {done}/{total} cycles, "
                     f"{time.perf_counter() - started:5.1f} s")
    sys.stderr.flush()


def replay_bag(bag: str | Path, robot: str, out_dir: str | Path, progress: bool = True,
               domain_id: int | None = None, cycle_timeout_s: float = 5.0) -> dict[str, Any]:
    """Replay into the graph; returns what the graph answered, cycle by cycle."""
    import rclpy
    from nav_msgs.msg import Path as PathMsg
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from .bag import BagWriter, message_class
    from .nodes.common import CYCLE_QOS, LATCHED_QOS

    config = load_robot(robot)
    inputs = read_inputs(bag)
    states = inputs["states"]
    if not states:
        raise ValueError(f"{bag} holds no com_state message to replay")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    bag_out = out / "replay.mcap"
    if bag_out.exists():
        bag_out.unlink()
    domain = domain_id if domain_id is not None else default_domain_id()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    # the controller as it was recorded (the demo writes it in the bag's custom_data)
    sta = inputs["settings"].get("ismpc_ros.sta_enabled", "true") != "false"
    run = GraphRun(robot=robot, out_dir=out, domain_id=domain, sta=sta)
    procs: dict = {}
    answers: dict[str, dict[int, list[Any]]] = {t: {} for t in OUTPUTS}
    compute_s: dict[int, float] = {}
    published_at: dict[int, float] = {}
    started = time.perf_counter()
    try:
        node = rclpy.create_node("ismpc_replay", context=context)
        executor = make_executor(context)
        executor.add_node(node)
        with BagWriter(bag_out) as writer:
            types = {"/reference": "trajectory_msgs/msg/MultiDOFJointTrajectory"}
            for topic in OUTPUTS:
                type_name = types.get(topic, "nav_msgs/msg/Path")
                writer.add_topic(topic, type_name)

                # outputs arrive serialized: stored and written as they are, decoded later
                def on_output(data: bytes, topic=topic):
                    stamp = TimedPlanDecoder.stamp_ns(data)
                    answers[topic].setdefault(stamp, []).append(data)
                    writer.write(topic, data, time.time_ns())
                    if topic == "/reference" and stamp in published_at and stamp not in compute_s:
                        compute_s[stamp] = time.perf_counter() - published_at[stamp]

                node.create_subscription(message_class(type_name), topic, on_output, CYCLE_QOS,
                                         raw=True)
            pub_clock = node.create_publisher(Clock, "/clock", CYCLE_QOS)
            from geometry_msgs.msg import Twist
            from nav_msgs.msg import Odometry

            pub_state = node.create_publisher(Odometry, "/com_state", CYCLE_QOS)
            pub_plan = node.create_publisher(PathMsg, "/footstep_plan", LATCHED_QOS)
            pub_cmd = node.create_publisher(Twist, "/cmd_vel", 10)
            for plan in inputs["plans"]:
                pub_plan.publish(plan)
                writer.write("/footstep_plan", plan, time.time_ns())
            procs = start_nodes(run, domain, out / "logs", CONTROLLERS)
            # wait for the graph: every controller listens to the state, every output is heard
            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline and (
                    pub_state.get_subscription_count() < 3
                    or any(s.get_publisher_count() < 1 for s in node.subscriptions
                           if s.topic_name in OUTPUTS)):
                executor.spin_once(timeout_sec=0.05)
            settle(executor)  # and every controller's publisher has matched us
            cmd_vels = list(inputs["cmd_vels"])
            stamps = list(states)
            writer.add_topic("/com_state", "nav_msgs/msg/Odometry")
            state_bytes = {k: serialize_message(v) for k, v in states.items()}
            replay_started = time.perf_counter()
            for index, stamp in enumerate(stamps):
                while cmd_vels and cmd_vels[0][0] <= index:
                    msg = cmd_vels.pop(0)[1]
                    pub_cmd.publish(msg)
                    writer.write("/cmd_vel", msg, time.time_ns())
                clock = Clock()
                clock.clock = states[stamp].header.stamp
                pub_clock.publish(clock)
                published_at[stamp] = time.perf_counter()
                pub_state.publish(state_bytes[stamp])
                writer.write("/com_state", state_bytes[stamp], time.time_ns())
                wait_until = time.monotonic() + cycle_timeout_s
                resend = time.monotonic() + 1.0
                while stamp not in answers["/reference"] and time.monotonic() < wait_until:
                    executor.spin_once(timeout_sec=0.01)
                    if time.monotonic() > resend:  # an answer lost at start-up: ask again
                        pub_state.publish(states[stamp])
                        resend = time.monotonic() + 1.0
                if progress and (index % 20 == 0 or index == len(stamps) - 1):
                    _progress(index + 1, len(stamps), started)
            replay_wall = time.perf_counter() - replay_started  # the last cycle answered
            settle(executor, 0.3)  # let the last non-reference outputs in
        node.destroy_node()
    finally:
        if procs:
            stop_graph(procs)
        rclpy.try_shutdown(context=context)
    if progress:
        sys.stderr.write("\n")
    return {"config": config, "inputs": inputs, "answers": answers, "compute_s": compute_s,
            "replay_wall_s": replay_wall, "bag": str(bag_out), "domain_id": domain,
            "stamps": list(states)}


def validate(result: dict[str, Any], tolerances: Tolerances = Tolerances()) -> dict[str, Any]:
    """Check every cycle; the report lists the violations with their evidence."""
    from rclpy.serialization import deserialize_message

    from msg_adapters.plans import path_to_plan
    from msg_adapters.references import msg_to_reference

    from .bag import message_class

    config = result["config"]
    stamps = result["stamps"]
    types = {"/reference": "trajectory_msgs/msg/MultiDOFJointTrajectory"}
    answers = {topic: {stamp: [deserialize_message(d, message_class(types.get(
        topic, "nav_msgs/msg/Path"))) for d in datas] for stamp, datas in by_stamp.items()}
        for topic, by_stamp in result["answers"].items()}
    recorded = result["inputs"]["recorded"]
    period = config.sampling_time_s
    violations: list[dict[str, Any]] = []
    support_key, touchdown = None, 0.0

    def violation(stamp: int, check: str, **values: Any) -> None:
        violations.append({"cycle_s": round(stamp * 1e-9, 9), "check": check, **values})

    for stamp in stamps:
        t = stamp * 1e-9
        for topic in ("/adapted_timing", "/reference"):
            got = answers[topic].get(stamp, [])
            if len(got) == 0:
                violation(stamp, f"missing {topic}")
            elif len(got) > 1:
                violation(stamp, f"duplicate {topic}", count=len(got))
        if (stamp != stamps[0] and stamp in result["compute_s"]
                and result["compute_s"][stamp] > period):
            violation(stamp, "compute time exceeds the period",
                      compute_ms=round(result["compute_s"][stamp] * 1e3, 3),
                      period_ms=period * 1e3)
        if not answers["/adapted_timing"].get(stamp) or not answers["/reference"].get(stamp):
            continue
        plan = path_to_plan(answers["/adapted_timing"][stamp][0])
        reference = msg_to_reference(answers["/reference"][stamp][0])
        key = (tuple(plan.positions_in_world[1].tolist()), int(plan.sides[1]))
        if key != support_key:
            support_key, touchdown = key, float(plan.landing_times_s[1])
        # timing constraints on the adapted step
        duration = plan.next_landing_time_s - touchdown
        if not (config.step_duration_min_s - tolerances.timing_s <= duration
                <= config.step_duration_max_s + tolerances.timing_s):
            violation(stamp, "step duration outside [T_s_min, T_s_max]",
                      duration_s=duration, touchdown_s=touchdown,
                      next_landing_s=plan.next_landing_time_s)
        chosen_msgs = answers["/footsteps"].get(stamp)
        if chosen_msgs:
            chosen = np.array([(p.pose.position.x, p.pose.position.y)
                               for p in chosen_msgs[0].poses[2:]]).reshape(-1, 2)
            if len(chosen) == 0:
                violation(stamp, "no IS-MPC solution (the gait generator held the ZMP)")
            # kinematic constraints of the chosen footsteps
            previous = plan.positions_in_world[1]
            for j, (x, y) in enumerate(chosen.tolist()):
                side = int(plan.sides[2 + j])
                dx, dy = x - previous[0], y - previous[1] - side * config.foot_separation_m
                if (abs(dx) > config.admissible_x_m / 2 + tolerances.constraint_m
                        or abs(dy) > config.admissible_y_m / 2 + tolerances.constraint_m):
                    violation(stamp, "kinematic constraint", footstep=j + 1, dx_m=dx,
                              dy_nominal_m=dy)
                previous = (x, y)
            # ZMP constraint at t_{k+1} in the region of the plan with the chosen footsteps
            positions = plan.positions_in_world.copy()
            positions[2:2 + len(chosen)] = chosen
            region_plan = FootstepPlan(positions, plan.sides, plan.landing_times_s,
                                       plan.ds_end_times_s)
            center = region_plan.sliding_region_center(t + period)
            zmp = reference.joint("zmp", "next")[:2]
            half = np.array([config.footprint_x_m, config.footprint_y_m]) / 2
            excess = np.abs(zmp - center) - half
            if np.any(excess > tolerances.constraint_m):
                violation(stamp, "ZMP outside the support region", zmp=zmp.tolist(),
                          center=center.tolist(), excess_m=float(np.max(excess)))
        # outputs recorded in the bag: the replay must reproduce them
        old_ref = recorded["/reference"].get(stamp)
        if old_ref is not None:
            old = msg_to_reference(old_ref)
            diff = float(np.max(np.abs(old.positions_next - reference.positions_next)))
            if diff > tolerances.position_m:
                violation(stamp, "reference differs from the recorded one", max_diff_m=diff)
        old_plan = recorded["/adapted_timing"].get(stamp)
        if old_plan is not None:
            diff = abs(path_to_plan(old_plan).next_landing_time_s - plan.next_landing_time_s)
            if diff > tolerances.time_s:
                violation(stamp, "adapted timing differs from the recorded one", diff_s=diff)
    first = result["compute_s"].get(stamps[0])
    compute = np.array(sorted(v for k, v in result["compute_s"].items() if k != stamps[0])) * 1e3
    sim_s = len(stamps) * period
    return {
        "bag": result["bag"],
        "robot": config.robot_name,
        "cycles": len(stamps),
        "period_ms": period * 1e3,
        "compute_ms": ({"median": float(np.median(compute)), "p99": float(np.percentile(
            compute, 99)), "max": float(np.max(compute))} if compute.size else None),
        "first_cycle_ms": None if first is None else first * 1e3,  # start-up, not checked
        "speed_x_real_time": sim_s / result["replay_wall_s"] if result["replay_wall_s"] else None,
        "compared_with_recorded": {t: len(v) for t, v in recorded.items() if v},
        "pushes_in_bag": len(result["inputs"]["wrenches"]),
        "violations": violations,
        "ok": not violations,
    }


def main(bag: str, robot: str, report: str | None, out: str) -> int:
    """Entry point of ``python -m ismpc_ros replay``; exit code 1 on any violation."""
    import json

    result = replay_bag(bag, robot, out)
    summary = validate(result)
    if report:
        Path(report).parent.mkdir(parents=True, exist_ok=True)
        Path(report).write_text(json.dumps(summary, indent=2))
    c = summary["compute_ms"] or {}
    print(f"replayed {summary['cycles']} cycles of {bag} ({summary['robot']}): "
          f"{'OK' if summary['ok'] else str(len(summary['violations'])) + ' violations'}; "
          f"compute {c.get('median', float('nan')):.2f} ms median, "
          f"{c.get('p99', float('nan')):.2f} ms p99, {c.get('max', float('nan')):.2f} ms max "
          f"(period {summary['period_ms']:g} ms); {summary['speed_x_real_time']:.1f}x real time")
    for v in summary["violations"][:10]:
        print(f"  t = {v['cycle_s']:.3f} s: {v['check']} "
              + ", ".join(f"{k}={v[k]}" for k in v if k not in ("cycle_s", "check")))
    if len(summary["violations"]) > 10:
        print(f"  ... {len(summary['violations']) - 10} more in the report")
    return 0 if summary["ok"] else 1


#: what a test log keeps: the inputs, and the outputs the replay compares with
LOG_TOPICS = ("/clock", "/com_state", "/footstep_plan", "/cmd_vel", "/external_wrench",
              "/adapted_timing", "/reference")


def trim_bag(source: str | Path, target: str | Path,
             topics: tuple[str, ...] = LOG_TOPICS) -> Path:
    """Copy some topics of a bag into a new, smaller bag (messages unchanged)."""
    from .bag import BagReader, BagWriter

    target = Path(target)
    if target.exists():
        target.unlink()
    with BagReader(source, decode=False) as reader:
        custom = dict((reader.metadata or {}).get("custom_data") or {})
    with BagReader(source, decode=False) as reader, BagWriter(target,
                                                              custom_data=custom) as writer:
        for name in topics:
            info = reader.topics.get(name)
            if info is not None:
                writer.add_topic(name, info.type_name)
        for topic, _type, log_ns, data in reader.messages(topics=list(topics)):
            writer.write(topic, data, log_ns)
    return target

"""Run the whole node graph on a plant: the main job, ``python -m ismpc_ros demo``.

The plant is the embedded LIP (``lip_plant_node``, the default) or, for NAO, the simulated
body (``plant="mujoco"``: ``nao_sim_node``, with ``ground_truth_state_node`` making
``com_state`` from its ground truth; see doc/simulator.md).

Every node runs as its own process, started with the executable ``ros2 run ismpc_ros <node>``
would start (``lib/ismpc_ros/<node>`` of the installed package when the ament index knows it,
otherwise the same entry point from the source tree). This process records every topic to
``DIR/demo.mcap`` in rosbag2's MCAP layout, publishes the push (ahead of time, on
``external_wrench``) and, optionally, a footstep plan or a velocity command (a twist in the
robot's base frame, given to the plan node before the walk starts); when the plant has run its
duration it stops the graph, reads the bag back, draws ``DIR/demo.png`` and summarizes.
"""

from __future__ import annotations

import os
import random
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..core.reference_preview import DEFAULT_PREVIEW_STEPS
from ..robots import get_robot

NODES = ("footstep_plan_node", "sta_node", "gait_generator_node", "lip_plant_node")
#: the plants: the node that publishes /clock (started last), and the nodes it needs besides
#: the controllers and the robot's bridge
PLANTS = {"lip": ("lip_plant_node", ()), "mujoco": ("nao_sim_node", ("ground_truth_state_node",))}
#: the body's state nodes, by GraphRun.state_source, and the topics each listens to
STATE_NODES = {
    "ground_truth": ("ground_truth_state_node", ("/ground_truth/com", "/ground_truth/soles")),
    "estimator": (
        "state_estimator_node",
        ("/joint_states", "/imu", "/l_sole_wrench", "/r_sole_wrench"),
    ),
}
#: the bridge on the MuJoCo body: full stiffness from the start (the body stands before t = 0,
#: servos on), continuous references and the integral CoM target correction of the body loop
#: (0.3 of the measured lag per cycle = 1.0 of the observer's innovation at observer gain 0.3)
BODY_BRIDGE_PARAMETERS = {
    "stiffness_ramp_s": 0.0,
    "continuous_reference": True,
    "com_correction_gain": 1.0,
}
BODY_OBSERVER_GAIN = 0.3
REPO_ROOT = Path(__file__).resolve().parents[2]
#: the watchdog of a lock-step run (no wall-clock rhythm): 100 periods, 1 s for HRP-4
LOCK_STEP_WATCHDOG_PERIODS = 100.0
#: how long a run waits at most for the bridge to catch up after a walk on the LIP [s], and
#: how far behind the plant's last clock its last command may be: one 12 ms command period [s]
BRIDGE_CATCH_UP_S = 60.0
BRIDGE_CATCH_UP_LAG_S = 0.0125


#: the real-time path's SCHED_FIFO priority in paced runs on the body (the body one above,
#: the MPC chain CHAIN_BELOW below)
REALTIME_PRIORITY = 50
CHAIN_BELOW = 10


@dataclass
class GraphRun:
    """What a graph run is asked to do."""

    robot: str = "hrp4"
    duration_s: float = 8.0
    push: tuple[float, float, float, float] | None = None  # fx, fy, t0, duration
    sta: bool = True
    out_dir: Path = Path("out/demo")
    #: (vx, vy) [m/s] or (vx, vy, wz) [m/s, rad/s], a twist in the robot's base frame,
    #: published on cmd_vel before the plant starts, then about once a second
    cmd_vel: tuple[float, ...] | None = None
    #: a command that follows the walk: called with each recorded message (topic, CDR bytes),
    #: it returns the cmd_vel to publish from then on ((vx, vy) or (vx, vy, wz)) or None
    command_policy: Callable[[str, bytes], tuple[float, ...] | None] | None = None
    footstep_plan: Any = None  # a nav_msgs/Path to publish on footstep_plan
    domain_id: int | None = None
    timeout_s: float = 600.0
    #: the plant's wall-clock pacing: 1 paces the cycles like a robot, 0 runs lock-step
    real_time_factor: float = 1.0
    extra_parameters: dict[str, Any] = field(default_factory=dict)
    #: start the robot's bridge too, when it has one (its RobotSpec.bridge_node)
    bridge: bool = True
    #: the plant: "lip" (lip_plant_node) or "mujoco" (nao_sim_node, NAO only)
    plant: str = "lip"
    #: the body's URDF (mujoco plant; None: the package's model)
    urdf_path: str | None = None
    #: a pendulum strike on the body: mass [kg], length [m], angle [deg], release t0 [s],
    #: direction [deg] (mujoco plant)
    pendulum: tuple[float, float, float, float, float] | None = None
    #: what the body's com_state is made from (mujoco plant): "ground_truth" or "estimator"
    state_source: str = "ground_truth"
    #: "sim": sim time from the plant's /clock; "wall": a robot's clock (mujoco plant and
    #: the estimator, paced): every node on the wall clock, the body stamping in ROS time
    #: like nao_lola, the estimator's timer the cycle source
    clock: str = "sim"
    #: SCHED_FIFO priority of the real-time path (the body, the bridge, the state source;
    #: nodes/realtime.py), None: REALTIME_PRIORITY for a paced run on the body, where
    #: permitted, else 0 (normal scheduling, and always in lock-step)
    realtime_priority: int | None = None

    @property
    def paced(self) -> bool:
        """True when the plant keeps a robot's rhythm (paced, or the wall clock): no lock-step."""
        return self.real_time_factor > 0.0 or self.clock == "wall"

    @property
    def realtime_priority_in_effect(self) -> int:
        """The priority asked for the real-time path (0: none)."""
        if self.realtime_priority is not None:
            return self.realtime_priority
        return REALTIME_PRIORITY if self.plant == "mujoco" and self.paced else 0

    @property
    def helper_nodes(self) -> tuple[str, ...]:
        """The nodes the plant needs besides the controllers and the bridge."""
        if self.plant != "mujoco":
            return PLANTS[self.plant][1]
        return (STATE_NODES[self.state_source][0],)

    @property
    def plant_node(self) -> str:
        """The node that integrates the plant and publishes /clock."""
        return PLANTS[self.plant][0]

    @property
    def bridge_node(self) -> str | None:
        """The bridge node this run starts, if any (the robot's, see ismpc_ros.robots)."""
        return get_robot(self.robot).bridge_node if self.bridge else None


def default_domain_id() -> int:
    """ROS_DOMAIN_ID from the environment when set, else a random one (isolated runs)."""
    value = os.environ.get("ROS_DOMAIN_ID", "")
    return int(value) if value.isdigit() else random.randint(1, 200)


def executable_command(name: str) -> list[str]:
    """How ``ros2 run ismpc_ros <name>`` starts a node: the installed executable if any."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix

        try:
            exe = Path(get_package_prefix("ismpc_ros")) / "lib" / "ismpc_ros" / name
            if exe.is_file() and os.access(exe, os.X_OK):
                return [str(exe)]
        except (PackageNotFoundError, OSError, ValueError):
            pass
    except ImportError:  # pragma: no cover - ament_index_python is a requirement
        pass
    return [sys.executable, "-m", f"ismpc_ros.nodes.{name}"]


def graph_environment(domain_id: int) -> dict[str, str]:
    """The children's environment: ours (the rclpy wheels need it), one domain, localhost."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONPATH"] = str(REPO_ROOT) + (
        os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else ""
    )
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def _param_args(values: dict[str, Any]) -> list[str]:
    out = []
    for key, value in values.items():
        text = (
            str(value).lower()
            if isinstance(value, bool)
            else repr(value)
            if isinstance(value, str)
            else str(value)
        )
        out += ["-p", f"{key}:={text}"]
    return out


def start_nodes(
    run: GraphRun,
    domain_id: int,
    log_dir: Path,
    names: tuple[str, ...] = NODES,
    remaps: dict[str, dict[str, str]] | None = None,
) -> dict[str, subprocess.Popen]:
    """Start nodes of the graph as separate processes (remaps: node -> {from: to})."""
    params = get_robot(run.robot).params_file
    env = graph_environment(domain_id)
    common: dict[str, Any] = {"use_sim_time": run.clock == "sim"}
    if run.real_time_factor <= 0.0:
        # lock-step runs as fast as the graph answers: a slow cycle there is no stall, only
        # paced runs (a robot's rhythm) judge inputs missing for two periods
        common["watchdog_periods"] = LOCK_STEP_WATCHDOG_PERIODS
    common.update({k: v for k, v in run.extra_parameters.items() if k != "min_subscribers"})
    per_node: dict[str, dict[str, Any]] = {
        "sta_node": {"sta_enabled": run.sta},
        "lip_plant_node": {
            "duration_s": float(run.duration_s),
            "real_time_factor": float(run.real_time_factor),
            # plan, STA, gait generator, recorder (unless the run says)
            "min_subscribers": int(run.extra_parameters.get("min_subscribers", 4)),
        },
        "nao_sim_node": {
            "duration_s": float(run.duration_s),
            "real_time_factor": float(run.real_time_factor),
            # the state node and the recorder (the estimator listens to the sensors instead)
            "min_subscribers": int(
                run.extra_parameters.get(
                    "min_subscribers", 2 if run.state_source == "ground_truth" else 1
                )
            ),
            "min_sensor_subscribers": 0 if run.state_source == "ground_truth" else 2,
            "urdf_path": run.urdf_path or "",
            "stamp_clock": run.clock,
        },
        "ground_truth_state_node": {"observer_gain": BODY_OBSERVER_GAIN},
        # the package's model, whatever the body's URDF (the model a robot's estimator has)
        "state_estimator_node": {"observer_gain": BODY_OBSERVER_GAIN},
    }
    if run.plant == "mujoco":
        per_node["nao_bridge_node"] = dict(BODY_BRIDGE_PARAMETERS)
        if run.real_time_factor == 0.0:
            # lock-step: the body applies each command at its stamp, so the bridge sends a
            # cycle's commands at once and the body waits once per control period
            per_node["nao_bridge_node"]["send_ahead"] = True
        if run.paced:
            # a robot's rhythm: the reference of t_k comes after t_k, now and then several
            # periods late; the body cannot wait: the bridge follows the latest reference's
            # preview (the controller's plan) until the next one comes
            from ..robots import load_robot

            per_node["nao_bridge_node"]["extrapolate_s"] = bridge_extrapolate_s(
                load_robot(run.robot).sampling_time_s
            )
        if run.pendulum is not None:
            mass, length, angle, t0, direction = run.pendulum
            per_node["nao_sim_node"].update(
                {
                    "pendulum_mass_kg": float(mass),
                    "pendulum_length_m": float(length),
                    "pendulum_angle_deg": float(angle),
                    "pendulum_time_s": float(t0),
                    "pendulum_direction_deg": float(direction),
                }
            )
        priority = run.realtime_priority_in_effect
        if priority:
            # the sensors -> state and reference -> joints path, and below it the MPC chain
            # (whose lateness the reference's preview covers): above other work on the PC
            for name in ("nao_bridge_node", *STATE_NODES[run.state_source][:1]):
                per_node.setdefault(name, {})["realtime_priority"] = priority
            for name in ("footstep_plan_node", "sta_node", "gait_generator_node"):
                per_node.setdefault(name, {})["realtime_priority"] = priority - CHAIN_BELOW
        for values in per_node.values():  # the run's own parameters win
            values.update({k: v for k, v in run.extra_parameters.items() if k in values})
    procs = {}
    log_dir.mkdir(parents=True, exist_ok=True)
    for name in names:
        values = dict(common)
        values.update(per_node.get(name, {}))
        cmd = executable_command(name) + [
            "--ros-args",
            "--params-file",
            str(params),
            *_param_args(values),
        ]
        for source, target in ((remaps or {}).get(name) or {}).items():
            cmd += ["-r", f"{source}:={target}"]
        log = open(log_dir / f"{name}.log", "w")  # noqa: SIM115 - closed with the process
        procs[name] = subprocess.Popen(
            cmd, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=str(REPO_ROOT)
        )
    return procs


def bridge_extrapolate_s(delta_s: float, preview_steps: int = DEFAULT_PREVIEW_STEPS) -> float:
    """How far past a reference's t_{k+1} a paced bridge commands from it [s].

    Along the reference's preview (preview_steps periods), then one period more carried on at
    its last velocity (research/latency_study.py measured it against holding and against one
    period of extrapolation without a preview).
    """
    return (preview_steps + 1) * delta_s


def stop_graph(procs: dict[str, subprocess.Popen]) -> dict[str, int | None]:
    """Interrupt every node still running; returns the exit codes."""
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(2)  # SIGINT: rclpy shuts down cleanly
    deadline = time.monotonic() + 10.0
    codes = {}
    for name, proc in procs.items():
        try:
            codes[name] = proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            codes[name] = proc.wait()
    return codes


#: topics of the graph and their types (anything else discovered is recorded too)
GRAPH_TOPICS = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/com_state": "nav_msgs/msg/Odometry",
    "/candidate_timing": "nav_msgs/msg/Path",
    "/adapted_timing": "nav_msgs/msg/Path",
    "/feasibility_region": "geometry_msgs/msg/PolygonStamped",
    "/reference": "trajectory_msgs/msg/MultiDOFJointTrajectory",
    "/footsteps": "nav_msgs/msg/Path",
    "/planned_zmp": "nav_msgs/msg/Path",
    "/markers": "visualization_msgs/msg/MarkerArray",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/joint_commands": "sensor_msgs/msg/JointState",
    "/external_wrench": "geometry_msgs/msg/WrenchStamped",
    "/footstep_plan": "nav_msgs/msg/Path",
    "/walk_start": "std_msgs/msg/Header",
    "/walk_stop": "std_msgs/msg/String",
    "/cmd_vel": "geometry_msgs/msg/Twist",
}


#: what the simulated body and its state node add (recorded typed from the start)
SIM_TOPICS = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/joint_stiffnesses": "sensor_msgs/msg/JointState",
    "/imu": "sensor_msgs/msg/Imu",
    "/l_sole_wrench": "geometry_msgs/msg/WrenchStamped",
    "/r_sole_wrench": "geometry_msgs/msg/WrenchStamped",
    "/ground_truth/com": "nav_msgs/msg/Odometry",
    "/ground_truth/torso": "geometry_msgs/msg/PoseStamped",
    "/ground_truth/soles": "geometry_msgs/msg/PoseArray",
}


CONTROLLER_OUTPUTS = (
    "/candidate_timing",
    "/adapted_timing",
    "/feasibility_region",
    "/reference",
    "/footsteps",
)


class Recorder:
    """An rclpy node that writes every topic it sees to a rosbag2-layout MCAP bag.

    Each channel carries the QoS its publishers offer, as rosbag2 records it: the profiles
    ``get_publishers_info_by_topic`` reports, so that a player offers transient-local topics
    (``footstep_plan``, ``external_wrench``) as transient-local again. A topic's channel is
    added at its first message, when its publishers are discovered; a topic that had a
    publisher but no message gets its channel when the bag closes, with the profiles last seen
    by :meth:`discover` if its publishers are gone by then. Should the graph not know the
    publisher of a first message yet, the channel takes the QoS of our subscription. Close the
    bag before destroying the node (the last channels are added then).

    Args:
        node: the recording node.
        writer: the :class:`~ismpc_ros.tools.bag.BagWriter`, open.
        topics: topic -> type name to record from the start (default: GRAPH_TOPICS).
        on_message: called as ``on_message(topic, data, log_time_ns)`` after each message
            heard is written (not for those given to :meth:`record`).

    """

    def __init__(
        self, node, writer, topics: dict[str, str] | None = None, on_message: Any = None
    ) -> None:
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        from ..nodes.common import LATCHED_QOS
        from .bag import message_class

        self.node = node
        self.writer = writer
        self.subscribed: set[str] = set()
        self.subscriptions: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        #: the first and the last message of each topic, as recorded (CDR bytes for the
        #: topics heard)
        self.first: dict[str, Any] = {}
        self.last: dict[str, Any] = {}
        self.types: dict[str, str] = {}
        self.on_message = on_message
        self._message_class = message_class
        self._channels: set[str] = set()
        self._last_offered: dict[str, list[dict[str, Any]]] = {}
        self._qos = {
            topic: LATCHED_QOS
            for topic in ("/footstep_plan", "/external_wrench", "/walk_start", "/walk_stop")
        }
        # keep everything: the recorder must not lose a cycle when it falls behind
        self._default_qos = QoSProfile(
            reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=5000
        )
        for topic, type_name in (GRAPH_TOPICS if topics is None else topics).items():
            self.subscribe(topic, type_name)
        writer.before_close(self.finish)

    def subscribe(self, topic: str, type_name: str) -> None:
        """Record one more topic (raw CDR, decoded later)."""
        if topic in self.subscribed:
            return
        cls = self._message_class(type_name)
        if cls is None:
            return
        self.subscribed.add(topic)
        self.types[topic] = type_name
        qos = self._qos.get(topic, self._default_qos)

        def on_message(data: bytes, topic: str = topic) -> None:
            now = time.time_ns()
            self.record(topic, data, now)
            if self.on_message is not None:
                self.on_message(topic, data, now)

        self.subscriptions[topic] = self.node.create_subscription(
            cls, topic, on_message, qos, raw=True
        )

    def record(
        self,
        topic: str,
        message: Any,
        log_time_ns: int | None = None,
        type_name: str | None = None,
    ) -> None:
        """Write one message (CDR bytes or a ROS message) heard or published on `topic`."""
        now = time.time_ns() if log_time_ns is None else log_time_ns
        if topic not in self._channels:
            if type_name is not None or not isinstance(message, (bytes, bytearray, memoryview)):
                from .bag import type_name_of

                self.types.setdefault(topic, type_name or type_name_of(message))
            self._add_channel(
                topic,
                self.offered_qos(topic)
                or self._last_offered.get(topic)
                or self._subscription_qos(topic),
            )
        self.writer.write(topic, message, now)
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self.first.setdefault(topic, message)
        self.last[topic] = message

    def offered_qos(self, topic: str) -> list[dict[str, Any]]:
        """The QoS profiles the topic's publishers offer, normalized; [] when none is known."""
        from .bag import qos_profiles_list

        infos = sorted(
            self.node.get_publishers_info_by_topic(topic),
            key=lambda info: (info.node_namespace, info.node_name),
        )
        return qos_profiles_list([info.qos_profile for info in infos]) if infos else []

    def _subscription_qos(self, topic: str) -> list[dict[str, Any]]:
        from .bag import qos_profiles_list

        return qos_profiles_list(self._qos.get(topic, self._default_qos))

    def _add_channel(self, topic: str, profiles: list[dict[str, Any]]) -> None:
        self.writer.add_topic(topic, self.types[topic], profiles)
        self._channels.add(topic)

    def finish(self) -> None:
        """Add the channels of topics that had a publisher but no message (bag closing)."""
        for topic in sorted(self.subscribed - self._channels):
            profiles = self.offered_qos(topic) or self._last_offered.get(topic)
            if profiles:
                self._add_channel(topic, profiles)

    def connected(self, extra_outputs: tuple[str, ...] = ()) -> bool:
        """True when every controller output topic has its publisher matched to us."""
        return all(
            self.subscriptions[t].get_publisher_count() >= 1
            for t in CONTROLLER_OUTPUTS + extra_outputs
        )

    def discover(self) -> None:
        """Subscribe to topics that appeared since the last call; note the QoS offered."""
        for topic, types in self.node.get_topic_names_and_types():
            if types and topic not in self.subscribed and not topic.startswith("/rosout"):
                self.subscribe(topic, types[0])
        for topic in self.subscribed:
            profiles = self.offered_qos(topic)
            if profiles:
                self._last_offered[topic] = profiles


#: how long to keep spinning once our side has matched every publisher [s]: a match seen by
#: our subscription does not mean the publisher has matched us yet, and until it has, what it
#: publishes (volatile durability) is not delivered to us. Discovery is mutual and completes
#: within milliseconds on one host; this covers the other side's half.
DISCOVERY_SETTLE_S = 0.5


def stamp_ns(recorder: Any, topic: str) -> int | None:
    """The stamp of a heard topic's last message [ns], None before the first.

    A header's stamp, or a Clock's clock: both messages start with the time.
    """
    from msg_adapters.stamps import serialized_stamp_ns

    message = recorder.last.get(topic)
    return None if message is None else serialized_stamp_ns(bytes(message))


def wait_for_catch_up(
    executor: Any, recorder: Any, follower: str, leader: str, lag_s: float, timeout_s: float
) -> bool:
    """Spin until the follower topic's last stamp is within lag_s of the leader's (or timeout).

    A lock-step LIP walk does not wait for the NAO bridge: on a loaded machine the walk can
    end while the bridge still works through its references. Its commands are stamped on
    their grid instant, so it has caught up when its last command is within one command
    period of the plant's last clock time. (Waiting for the commands to go quiet does not
    work: a bridge whose references stopped holds its last command every period.)
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        lead, follow = stamp_ns(recorder, leader), stamp_ns(recorder, follower)
        if lead is not None and follow is not None and follow >= lead - lag_s * 1e9:
            return True
        executor.spin_once(timeout_sec=0.05)
    return False


#: how long the recorder takes in the last messages of a paced run before the nodes stop [s]
PACED_DRAIN_S = 1.5


def settle(executor: Any, seconds: float = DISCOVERY_SETTLE_S) -> None:
    """Spin the executor for `seconds`, so that discovery completes on the other side too."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)


def listening(node: Any, node_name: str, topics: tuple[str, ...]) -> bool:
    """True when the graph knows node_name's subscription to each of the topics."""
    return all(
        any(info.node_name == node_name for info in node.get_subscriptions_info_by_topic(topic))
        for topic in topics
    )


def twist_of(command: tuple[float, ...]) -> Any:
    """The geometry_msgs/Twist of a command (vx, vy) [m/s] or (vx, vy, wz) [m/s, rad/s]."""
    from geometry_msgs.msg import Twist

    msg = Twist()
    msg.linear.x, msg.linear.y = float(command[0]), float(command[1])
    if len(command) > 2:
        msg.angular.z = float(command[2])
    return msg


def run_graph(run: GraphRun) -> dict[str, Any]:
    """Start the graph, record it, stop it; returns paths, counts and exit codes."""
    import rclpy

    from msg_adapters.stamps import serialized_stamp_ns
    from msg_adapters.state import force_to_wrench

    from ..nodes.common import LATCHED_QOS, make_executor
    from ..nodes.realtime import set_realtime_priority
    from .bag import BagWriter

    domain_id = run.domain_id if run.domain_id is not None else default_domain_id()
    out = Path(run.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    bag_path = out / "demo.mcap"
    if bag_path.exists():
        bag_path.unlink()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    started = time.monotonic()
    procs: dict[str, subprocess.Popen] = {}
    try:
        node = rclpy.create_node("ismpc_demo_recorder", context=context)
        executor = make_executor(context)
        executor.add_node(node)
        from geometry_msgs.msg import Twist, WrenchStamped
        from nav_msgs.msg import Path as PathMsg

        custom = {"ismpc_ros.robot": run.robot, "ismpc_ros.sta_enabled": str(run.sta).lower()}
        custom["ismpc_ros.plant"] = run.plant
        plant_node = run.plant_node
        topics = {**GRAPH_TOPICS, **SIM_TOPICS} if run.plant == "mujoco" else None
        with BagWriter(bag_path, custom_data=custom) as writer:
            command = [run.cmd_vel]  # the command published, changed by the run's policy
            pub_vel = node.create_publisher(Twist, "/cmd_vel", 10)

            def follow(topic: str, data: bytes, _log_time_ns: int) -> None:
                wanted = run.command_policy(topic, bytes(data))
                if wanted is not None and tuple(wanted) != command[0]:
                    command[0] = tuple(wanted)
                    pub_vel.publish(twist_of(command[0]))

            recorder = Recorder(
                node, writer, topics, on_message=None if run.command_policy is None else follow
            )
            pub_wrench = node.create_publisher(WrenchStamped, "/external_wrench", LATCHED_QOS)
            pub_plan = node.create_publisher(PathMsg, "/footstep_plan", LATCHED_QOS)
            push = run.push

            def publish_push(origin_s: float) -> None:
                fx, fy, t0, dur = push
                pub_wrench.publish(force_to_wrench((fx, fy), origin_s + t0))
                pub_wrench.publish(force_to_wrench((0.0, 0.0), origin_s + t0 + dur))

            if push is not None and run.clock == "sim":
                publish_push(0.0)
                push = None
            if run.footstep_plan is not None:
                pub_plan.publish(run.footstep_plan)
            controllers = tuple(n for n in NODES if n != "lip_plant_node")
            extra: tuple[str, ...] = ()
            if run.bridge_node is not None:
                controllers += (run.bridge_node,)
                extra = ("/joint_commands",)
            helpers = run.helper_nodes
            controllers += helpers
            if helpers:
                extra += ("/com_state", "/joint_stiffnesses")
            procs = start_nodes(run, domain_id, out / "logs", controllers)
            # the plant starts once the recorder hears every controller output and the bridge
            # listens to the references and the clock (its publisher comes up before its
            # subscriptions, and a lock-step walk can be over before they match)
            wait_until = time.monotonic() + 60.0
            while time.monotonic() < wait_until and not (
                recorder.connected(extra)
                and (
                    run.bridge_node is None
                    or listening(node, run.bridge_node, ("/reference", "/clock"))
                )
                and all(
                    listening(node, name, (*STATE_NODES[run.state_source][1], "/reference"))
                    for name in helpers
                )
            ):
                executor.spin_once(timeout_sec=0.05)
            settle(executor)
            if command[0] is not None:
                # the walk follows the command from its start: the plan node has it before
                # the plant's first state (reliable, delivered once both sides have matched)
                while time.monotonic() < wait_until and not (
                    pub_vel.get_subscription_count() >= 1
                    and listening(node, "footstep_plan_node", ("/cmd_vel",))
                ):
                    executor.spin_once(timeout_sec=0.05)
                settle(executor)
                pub_vel.publish(twist_of(command[0]))
                settle(executor)
            procs.update(start_nodes(run, domain_id, out / "logs", (plant_node,)))
            plant = procs[plant_node]
            last_discovery = 0.0
            body_priority = run.realtime_priority_in_effect
            body_priority_set = False
            while plant.poll() is None:
                executor.spin_once(timeout_sec=0.05)
                if (
                    body_priority
                    and not body_priority_set
                    and "/ground_truth/com" in recorder.first
                ):
                    # the body is the world: it must not wait behind the controllers (its
                    # threads exist once it publishes; the priority above the bridge's)
                    body_priority_set = True
                    refused = set_realtime_priority(body_priority + 1, plant.pid)
                    if refused is not None:
                        print(f"warning: the body at normal priority: {refused}", flush=True)
                if time.monotonic() - last_discovery > 1.0:
                    recorder.discover()
                    if command[0] is not None:
                        pub_vel.publish(twist_of(command[0]))
                    last_discovery = time.monotonic()
                if push is not None and "/ground_truth/com" in recorder.first:
                    # the wall clock: the push's times count from the body's t = 0, whose
                    # ROS time is the stamp of its first output
                    publish_push(
                        serialized_stamp_ns(bytes(recorder.first["/ground_truth/com"])) * 1e-9
                    )
                    push = None
                if time.monotonic() - started > run.timeout_s:
                    break
            # let the last messages in (paced, the real-time nodes may have run ahead of the
            # recorder, which works at normal priority)
            settle(executor, PACED_DRAIN_S if run.paced else DISCOVERY_SETTLE_S)
            if run.bridge_node is not None and run.plant == "lip":
                # the LIP plant does not wait for the bridge: on a loaded machine a lock-step
                # walk can end while the bridge still works through its references
                wait_for_catch_up(
                    executor,
                    recorder,
                    "/joint_commands",
                    "/clock",
                    BRIDGE_CATCH_UP_LAG_S,
                    BRIDGE_CATCH_UP_S,
                )
            codes = stop_graph(procs)
            counts = dict(recorder.counts)
        node.destroy_node()
    finally:
        if procs:
            stop_graph(procs)
        rclpy.try_shutdown(context=context)
    return {
        "bag": str(bag_path),
        "domain_id": domain_id,
        "exit_codes": codes,
        "counts": counts,
        "wall_time_s": time.monotonic() - started,
        "logs": str(out / "logs"),
    }


def walk_origin_ns(bag_path: str | Path) -> int:
    """The walk's origin in a bag: its ``walk_start`` stamp (a wall-clock walk), else 0."""
    from .bag import BagReader

    with BagReader(bag_path) as reader:
        if "/walk_start" not in reader.topics:
            return 0
        for _topic, _type, _log_ns, msg in reader.messages(topics=("/walk_start",)):
            return int(msg.stamp.sec) * 1_000_000_000 + int(msg.stamp.nanosec)
    return 0


def body_end_s(bag_path: str | Path) -> float | None:
    """The walk time of the body's last sensor packet (a wall-clock walk), else None.

    On the wall clock the body runs its duration from its own start, which comes before the
    walk's origin (the estimator starts the walk once the sensors are steady): the walk has
    that much less of it.
    """
    from .bag import BagReader

    origin = walk_origin_ns(bag_path)
    if origin == 0:
        return None
    last = None
    with BagReader(bag_path) as reader:
        for _topic, _type, _log_ns, msg in reader.messages(topics=("/joint_states",)):
            last = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    return None if last is None else (last - origin) * 1e-9


def analyze_bag(bag_path: str | Path, eta: float, until_s: float | None = None) -> dict[str, Any]:
    """Per-cycle records and node diagnostics read back from a graph bag.

    Times are the walk's: stamps less the walk's origin (0 on sim time, see walk_origin_ns).
    until_s: diagnostics stamped later in the walk are left out (on the wall clock the
    controllers run on after a body that has done its duration stops sending).
    """
    from msg_adapters.outputs import polygon_to_region
    from msg_adapters.plans import path_to_plan, quaternion_yaw
    from msg_adapters.references import msg_to_reference

    from .bag import BagReader

    by_stamp: dict[int, dict[str, Any]] = {}
    diagnostics: dict[str, dict[str, str]] = {}
    chosen: dict[int, Any] = {}
    chosen_yaws: dict[int, Any] = {}
    wrenches = []
    origin = walk_origin_ns(bag_path)
    origin_s = origin * 1e-9
    with BagReader(bag_path) as reader:
        for topic, _type, _log_ns, msg in reader.messages():
            if isinstance(msg, (bytes, bytearray, memoryview)):
                continue
            if topic == "/diagnostics":
                stamp_s = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 - origin_s
                if until_s is not None and origin and stamp_s > until_s:
                    continue
                for status in msg.status:  # the latest value of every key a node reported
                    values = diagnostics.setdefault(status.name, {})
                    values.update({kv.key: kv.value for kv in status.values})
                    values["message"] = status.message
                continue
            if topic == "/external_wrench":
                wrenches.append(msg)
                continue
            if not hasattr(msg, "header"):
                continue
            stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
            stamp -= origin
            entry = by_stamp.setdefault(stamp, {"t": stamp * 1e-9})
            if topic == "/com_state":
                p, v = msg.pose.pose.position, msg.twist.twist.linear
                entry["com"] = [p.x, p.y]
                entry["com_velocity"] = [v.x, v.y]
            elif topic == "/reference":
                sample = msg_to_reference(msg)
                entry["zmp"] = sample.joint("zmp")[:2].tolist()
                entry["l_sole"] = sample.joint("l_sole").tolist()
                entry["r_sole"] = sample.joint("r_sole").tolist()
                # (l_sole, r_sole) yaws at t_k [rad], modulo 2 pi (quaternions)
                entry["sole_yaws"] = sample.sole_yaws(0).tolist()
            elif topic in ("/candidate_timing", "/adapted_timing"):
                plan = path_to_plan(msg)
                key = "candidate" if topic == "/candidate_timing" else "adapted"
                entry[f"{key}_next_landing_s"] = plan.next_landing_time_s - origin_s
                if key == "adapted":
                    # theta_j of j = -1, 0 and the candidates [rad], unwrapped along the plan
                    entry["footstep_yaws"] = plan.yaws_rad.tolist()
                    entry["support_footstep"] = plan.positions_in_world[1].tolist()
                    entry["support_side"] = int(plan.sides[1])
                    entry["previous_footstep"] = plan.positions_in_world[0].tolist()
                    entry["support_ramp_s"] = [
                        float(plan.landing_times_s[1]) - origin_s,
                        float(plan.ds_end_times_s[1]) - origin_s,
                    ]
            elif topic == "/feasibility_region":
                region = polygon_to_region(msg)
                entry.update(dict(zip(("xu_min", "xu_max", "yu_min", "yu_max"), region)))
            elif topic == "/footsteps":
                chosen[stamp] = [(p.pose.position.x, p.pose.position.y) for p in msg.poses]
                chosen_yaws[stamp] = [
                    quaternion_yaw(
                        (
                            p.pose.orientation.x,
                            p.pose.orientation.y,
                            p.pose.orientation.z,
                            p.pose.orientation.w,
                        )
                    )[0]
                    for p in msg.poses
                ]
    ticks = []
    for stamp in sorted(by_stamp):
        entry = by_stamp[stamp]
        if not {"com", "zmp", "support_footstep"} <= set(entry):
            continue
        com, vel = entry["com"], entry["com_velocity"]
        entry["x_u"] = com[0] + vel[0] / eta
        entry["y_u"] = com[1] + vel[1] / eta
        if stamp in chosen:
            entry["chosen_footsteps"] = chosen[stamp][2:]
            entry["chosen_footstep_yaws"] = chosen_yaws[stamp][2:]
        ticks.append(entry)
    return {"ticks": ticks, "diagnostics": diagnostics, "wrenches": len(wrenches)}


def adaptations(ticks: list[dict[str, Any]]) -> list[dict[str, float]]:
    """Steps whose landing time the STA node moved: candidate and adapted t_s^1."""
    out: list[dict[str, float]] = []
    for tick in ticks:
        cand, adapted = tick.get("candidate_next_landing_s"), tick.get("adapted_next_landing_s")
        if cand is None or adapted is None or abs(adapted - cand) < 1e-9:
            continue
        support = tuple(round(v, 6) for v in tick["support_footstep"])
        if out and out[-1]["support"] == support:
            out[-1]["adapted_s"] = adapted
            out[-1]["until_s"] = tick["t"]
        else:
            out.append(
                {
                    "support": support,
                    "from_s": tick["t"],
                    "until_s": tick["t"],
                    "candidate_s": cand,
                    "adapted_s": adapted,
                }
            )
    return out


def demo(run: GraphRun) -> dict[str, Any]:
    """The main job: run the graph, write demo.mcap and demo.png, return the summary."""
    from ..robots import load_robot
    from .plotting import plot_run

    config = load_robot(run.robot)
    result = run_graph(run)
    body_end = None
    expected = int(round(run.duration_s / config.sampling_time_s))
    if run.plant == "mujoco":
        body_end = body_end_s(result["bag"]) if run.clock == "wall" else None
        if body_end is not None:  # the walk started after the body: it has less of it
            expected = min(expected, int(body_end / config.sampling_time_s))
        body_end = (run.duration_s if body_end is None else body_end) + config.sampling_time_s
    analysis = analyze_bag(result["bag"], config.eta, until_s=body_end)
    ticks = analysis["ticks"]
    plant = analysis["diagnostics"].get(f"ismpc_ros: {run.plant_node}", {})
    fell = plant.get("fell", "no")
    gait = analysis["diagnostics"].get("ismpc_ros: gait_generator_node", {})
    qp_failures = int(gait.get("qp_failures", "0"))
    summary = {
        "robot": run.robot,
        "sta": run.sta,
        "push": list(run.push) if run.push else None,
        # the twist given on cmd_vel (vx, vy, wz) [m/s, rad/s], base frame; None: the default
        "cmd_vel": list(run.cmd_vel) if run.cmd_vel else None,
        "cycles_recorded": len(ticks),
        "cycles_expected": expected,
        "recovered": fell == "no" and qp_failures == 0 and len(ticks) >= expected,
        "fell": None if fell == "no" else fell,
        "qp_failures": qp_failures,
        "timing_adaptations": adaptations(ticks),
        "nodes": {
            name.split(": ", 1)[-1]: values for name, values in analysis["diagnostics"].items()
        },
        "bag": result["bag"],
        "wall_time_s": result["wall_time_s"],
        "exit_codes": result["exit_codes"],
    }
    document = {
        "parameters": config.as_dict(),
        "settings": {
            "robot": run.robot,
            "push": summary["push"],
            "sta": run.sta,
            "cmd_vel": summary["cmd_vel"],
        },
        "fell": not summary["recovered"],
        "failure": None
        if summary["recovered"]
        else {
            "reason": summary["fell"] or f"{qp_failures} IS-MPC failures",
            "time_s": ticks[-1]["t"] if ticks else 0.0,
        },
        "ticks": ticks,
    }
    spec = get_robot(run.robot)
    if run.bridge_node is not None and spec.bridge_summary is not None:
        bridge = spec.bridge_summary(
            Path(result["bag"]), Path(run.out_dir), f"{run.robot} node graph"
        )
        if bridge.get("joints_png"):
            summary["joints_png"] = bridge["joints_png"]
        summary["bridge"] = bridge
    if ticks:
        plot_run(
            document,
            Path(run.out_dir) / "demo.png",
            title=f"{run.robot} node graph, STA {'on' if run.sta else 'off'}",
        )
    summary["png"] = str(Path(run.out_dir) / "demo.png")
    summary["plant"] = run.plant
    if run.plant == "mujoco":
        body = analyze_body(result["bag"], run.robot)
        state_node = STATE_NODES[run.state_source][0]
        state = analysis["diagnostics"].get(f"ismpc_ros: {state_node}", {})
        summary["walked"] = fell == "no" and qp_failures == 0 and len(ticks) >= expected
        summary["body"] = {
            "urdf": run.urdf_path or "package model",
            "pendulum": list(run.pendulum) if run.pendulum else None,
            "state": f"{state_node}: " + state.get("state_source", "?"),
            **{k: v for k, v in body.items() if k != "series"},
            "physics_real_time_factor": plant.get("physics_real_time_factor"),
            "missed_commands": plant.get("missed_commands"),
            "refused_commands": plant.get("refused_commands"),
        }
        if "pendulum_impulse_Ns" in plant:
            summary["body"]["pendulum_strike"] = {
                "contact_s": float(plant["pendulum_contact_s"]),
                "bob_speed_mps": float(plant["pendulum_bob_speed_mps"]),
                "impulse_Ns": float(plant["pendulum_impulse_Ns"]),
            }
        body_png = Path(run.out_dir) / "demo_body.png"
        plot_body(
            body,
            body_png,
            title=f"{run.robot} on the MuJoCo body, node graph, STA {'on' if run.sta else 'off'}",
        )
        summary["body_png"] = str(body_png)
    return summary


def format_summary(summary: dict[str, Any]) -> str:
    """The short text the demo prints."""
    lines = [
        f"{summary['robot']} node graph (STA {'on' if summary['sta'] else 'off'}), "
        f"{summary['cycles_recorded']}/{summary['cycles_expected']} cycles recorded, "
        + (f"push {summary['push']}: " if summary["push"] else "")
        + (
            "RECOVERED"
            if summary["recovered"]
            else f"FAILED ({summary['fell'] or str(summary['qp_failures']) + ' QP failures'})"
        )
    ]
    for a in summary["timing_adaptations"]:
        lines.append(
            f"  STA {a['from_s']:.2f}-{a['until_s']:.2f} s: next landing "
            f"{a['candidate_s']:.3f} -> {a['adapted_s']:.3f} s "
            f"({a['adapted_s'] - a['candidate_s']:+.3f} s)"
        )
    plant = summary["nodes"].get("lip_plant_node") or summary["nodes"].get("nao_sim_node", {})
    if "latency_cycle_ms_median" in plant:
        lines.append(
            f"  state -> reference latency across processes (at the plant): median "
            f"{plant['latency_cycle_ms_median']} ms, p99 {plant['latency_cycle_ms_p99']} "
            f"ms, max {plant['latency_cycle_ms_max']} ms over {plant['latency_cycles']} "
            f"cycles, {plant['latency_deadline_misses']} longer than the period"
        )
    for name, values in sorted(summary["nodes"].items()):
        if "cycle_ms_median" in values:
            lines.append(
                f"  {name}: cycle {values['cycle_ms_median']} ms median, "
                f"{values['cycle_ms_p99']} ms p99, "
                f"{values.get('deadline_misses', 0)} deadline misses"
            )
    body = summary.get("body")
    if body:
        lines.insert(
            1,
            f"  MuJoCo body ({body['urdf']}): {'WALKED' if summary['walked'] else 'FELL'}"
            + (f" ({summary['fell']})" if summary["fell"] else "")
            + f", mean speed {body.get('mean_speed_mps')} m/s, CoM error vs the bridge target "
            f"{body.get('com_error_mm')} mm; physics {body['physics_real_time_factor']}x real "
            f"time; state used by the gait generator: {body['state']}",
        )
        strike = body.get("pendulum_strike")
        if body.get("pendulum"):
            mass, length, angle, t0 = body["pendulum"][:4]
            lines.insert(
                2,
                f"  pendulum {mass:g} kg, {length:g} m, from {angle:g} deg at {t0:g} s: "
                + (
                    f"struck at {strike['contact_s']:.3f} s, bob {strike['bob_speed_mps']:.3f}"
                    f" m/s, impulse {strike['impulse_Ns']:.3f} N s"
                    if strike
                    else "no strike recorded"
                ),
            )
    bridge = summary.get("bridge")
    spec = get_robot(summary["robot"])
    if bridge and spec.bridge_node and spec.bridge_summary_lines is not None:
        lines += spec.bridge_summary_lines(bridge, summary["nodes"].get(spec.bridge_node, {}))
    lines.append(
        f"  wrote {summary['bag']} and {summary['png']} ({summary['wall_time_s']:.1f} s wall)"
    )
    return "\n".join(lines)


def _quaternion_matrix(q: Any) -> Any:
    """Rotation matrix of a geometry_msgs Quaternion."""
    import numpy as np

    w, x, y, z = q.w, q.x, q.y, q.z
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def analyze_body(bag_path: str | Path, robot: str = "nao") -> dict[str, Any]:
    """The body's walk read back from a graph bag (mujoco plant): tracking, speed, ZMP, feet.

    - ``com_error_mm``: at each command instant, the ground-truth CoM measured from the
      support sole (as the state node does) against the bridge's CoM target there (the
      references conditioned as the bridge on the body conditions them: continuous, the
      integral correction), median / p99 / max: the figure of the offline body loop;
    - ``mean_speed_mps``: forward speed of the ground-truth CoM from t = 2 s to the end;
    - the series for :func:`plot_body`: reference and ground-truth CoM, planned and sole-wrench
      ZMP, reference and ground-truth soles.
    """
    import numpy as np

    from msg_adapters.plans import path_to_plan
    from msg_adapters.references import msg_to_reference

    from ..core.footsteps import LEFT
    from ..robots import load_robot
    from ..robots.nao.bridge import BridgeSettings, NaoBridge, gait_reference_of
    from .bag import BagReader

    config = load_robot(robot)
    delta_ns = int(round(config.sampling_time_s * 1e9))
    origin = walk_origin_ns(bag_path)  # the body's stamps and the walk's share ROS time
    truths: dict[int, dict[str, Any]] = {}
    references: dict[int, Any] = {}
    sides: dict[int, int] = {}
    with BagReader(bag_path) as reader:
        for topic, _type, _log, msg in reader.messages():
            if isinstance(msg, (bytes, bytearray, memoryview)) or not hasattr(msg, "header"):
                continue
            stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
            if topic == "/ground_truth/com":
                p = msg.pose.pose.position
                truths.setdefault(stamp, {})["com"] = np.array([p.x, p.y, p.z])
            elif topic == "/ground_truth/soles":
                truths.setdefault(stamp, {})["soles"] = [
                    (
                        np.array([s.position.x, s.position.y, s.position.z]),
                        _quaternion_matrix(s.orientation),
                    )
                    for s in msg.poses
                ]
            elif topic in ("/l_sole_wrench", "/r_sole_wrench"):
                f, m = msg.wrench.force, msg.wrench.torque
                truths.setdefault(stamp, {})[topic[1:2]] = (
                    np.array([f.x, f.y, f.z]),
                    np.array([m.x, m.y, m.z]),
                )
            elif topic == "/reference":
                references[stamp] = msg_to_reference(msg)
            elif topic == "/adapted_timing":
                sides[stamp] = int(path_to_plan(msg).sides[1])
    settings = BridgeSettings(
        continuous_reference=bool(BODY_BRIDGE_PARAMETERS["continuous_reference"]),
        com_correction_gain=float(BODY_BRIDGE_PARAMETERS["com_correction_gain"]),
    )
    conditioner = NaoBridge(settings)
    conditioned = {}
    for stamp in sorted(references):
        conditioner.add_reference(gait_reference_of(references[stamp]), wall_time_s=0.0)
        conditioned[stamp] = conditioner.reference_at(stamp)
    series: dict[str, list] = {
        k: []
        for k in ("t", "com_ref", "com_body", "zmp_plan", "left_ref", "right_ref", "left_body")
    }
    series.update({"right_body": [], "command_t": [], "com_error": [], "zmp_body": []})
    sampled: set[int] = set()  # control instants with their ground truth in the series
    for stamp in sorted(truths):
        entry = truths[stamp]
        if "com" not in entry or "soles" not in entry:
            continue
        k_ns = origin + (stamp - origin) // delta_ns * delta_ns  # the cycle it falls in
        t_s = (stamp - origin) * 1e-9
        soles = entry["soles"]
        if {"l", "r"} <= set(entry):  # a grid instant: the ZMP of the sole wrenches
            total_f, total_m = np.zeros(3), np.zeros(3)
            for (position, rotation), key in zip(soles, "lr"):
                force = rotation @ entry[key][0]
                total_f += force
                total_m += rotation @ entry[key][1] + np.cross(position, force)
            zmp = (
                np.array([-total_m[1] / total_f[2], total_m[0] / total_f[2]])
                if total_f[2] > 1.0
                else np.full(2, np.nan)
            )
            series["zmp_body"].append((t_s, *zmp))
            if k_ns in conditioned and k_ns in sides:
                side = sides[k_ns]
                planned = references[k_ns].joint("l_sole" if side == LEFT else "r_sole")
                measured = entry["com"][:2] + planned[:2] - soles[0 if side == LEFT else 1][0][:2]
                target = conditioned[k_ns].sample(stamp)[0]
                series["command_t"].append(t_s)
                series["com_error"].append(float(np.hypot(*(measured - target[:2]))))
        if k_ns in references and k_ns not in sampled:
            # the first ground truth of the cycle: its instant on sim time, within one of the
            # body's 12 ms packets on the wall clock (the body's stamps are on no walk grid)
            sampled.add(k_ns)
            ref = references[k_ns]
            series["t"].append(t_s)
            series["com_ref"].append(ref.joint("com")[:2])
            series["com_body"].append(entry["com"][:2])
            series["zmp_plan"].append(ref.joint("zmp")[:2])
            series["left_ref"].append(ref.joint("l_sole"))
            series["right_ref"].append(ref.joint("r_sole"))
            series["left_body"].append(soles[0][0])
            series["right_body"].append(soles[1][0])
    arrays = {name: np.asarray(values, dtype=float) for name, values in series.items()}
    out: dict[str, Any] = {"series": arrays}
    t, com = arrays["t"], arrays["com_body"]
    if len(t) > 2:
        after = t >= min(2.0, t[-1] / 2)
        span = t[after][-1] - t[after][0]
        if span > 0:
            out["mean_speed_mps"] = round(float((com[after][-1, 0] - com[after][0, 0]) / span), 4)
    errors = arrays["com_error"] * 1e3
    if errors.size:
        out["com_error_mm"] = {
            "median": round(float(np.median(errors)), 3),
            "p99": round(float(np.percentile(errors, 99)), 3),
            "max": round(float(errors.max()), 3),
        }
    return out


def plot_body(body: dict[str, Any], out_png: str | Path, title: str = "") -> Path:
    """Reference vs ground-truth CoM, planned vs sole-wrench ZMP, the foot paths, CoM error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = body["series"]
    fig, axes = plt.subplots(2, 2, figsize=(13, 8), constrained_layout=True)
    zmp = s["zmp_body"]
    for axis, ax in zip((0, 1), axes[0]):
        label = "xy"[axis]
        if len(s["t"]):
            ax.plot(s["t"], s["com_ref"][:, axis], lw=1.2, label=f"CoM {label}, reference")
            ax.plot(s["t"], s["com_body"][:, axis], lw=1.0, label=f"CoM {label}, body (truth)")
            ax.plot(s["t"], s["zmp_plan"][:, axis], lw=1.0, label=f"ZMP {label}, plan")
        if len(zmp):
            ax.plot(zmp[:, 0], zmp[:, 1 + axis], lw=0.6, alpha=0.6, label="ZMP, sole wrenches")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{label} [m]")
        ax.legend(fontsize=7, loc="best")
    ax = axes[1, 0]
    if len(s["t"]):
        for side, colour in (("left", "tab:blue"), ("right", "tab:red")):
            ref, truth = s[f"{side}_ref"], s[f"{side}_body"]
            ax.plot(ref[:, 0], ref[:, 1], color=colour, lw=1.2, label=f"{side} sole, reference")
            ax.plot(truth[:, 0], truth[:, 1], color=colour, lw=0.8, ls="--", label="body")
        ax.plot(s["com_body"][:, 0], s["com_body"][:, 1], color="k", lw=0.8, label="CoM, body")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("foot paths (top view)", fontsize=9)
    ax.legend(fontsize=7)
    ax = axes[1, 1]
    if len(s["command_t"]):
        ax.plot(s["command_t"], s["com_error"] * 1e3, lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("CoM error vs the bridge target [mm]")
    fig.suptitle(title or "NAO on the MuJoCo body: node graph", fontsize=10)
    path = Path(out_png)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path

"""nao_sim_node (the MuJoCo NAO behind NAO's interfaces) and the graph on it, across processes.

Each run in its own ROS_DOMAIN_ID, discovery on localhost. The sim node alone runs lock-step
against a responder in this process (it answers each joint_states of t_n with the command and
stiffness of t_n, standing, some of them bad on purpose); the closed loop runs the whole graph
(plan, STA, gait generator, bridge, ground-truth state node, sim) for a few seconds.
"""

from __future__ import annotations

import itertools
import math
import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from factories import body_graph_run  # noqa: E402

from ismpc_ros.robots import get_robot, load_robot  # noqa: E402
from ismpc_ros.sim.body_loop import standing_posture  # noqa: E402
from ismpc_ros.tools.graph import (  # noqa: E402
    analyze_bag,
    executable_command,
    graph_environment,
    run_graph,
)

pytestmark = [pytest.mark.ros, pytest.mark.slow]

_DOMAINS = itertools.count(40 + (os.getpid() % 25) * 2)
SIM_S = 0.3
#: the responder's bad commands, by grid index: refused (unknown name, NaN) and clamped
UNKNOWN_AT, NAN_AT, CLAMPED_AT = 3, 5, 7

TOPICS = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/imu": "sensor_msgs/msg/Imu",
    "/l_sole_wrench": "geometry_msgs/msg/WrenchStamped",
    "/r_sole_wrench": "geometry_msgs/msg/WrenchStamped",
    "/ground_truth/com": "nav_msgs/msg/Odometry",
    "/ground_truth/torso": "geometry_msgs/msg/PoseStamped",
    "/ground_truth/soles": "geometry_msgs/msg/PoseArray",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


def _decoded(topic: str, msg) -> tuple:
    """The values of a message (never its bytes)."""
    from msg_adapters.stamps import time_to_ns

    if topic == "/clock":
        return (time_to_ns(msg.clock),)
    stamp = time_to_ns(msg.header.stamp)
    if topic == "/joint_states":
        return (stamp, tuple(msg.name), tuple(msg.position), tuple(msg.velocity))
    if topic == "/imu":
        o, g, a = msg.orientation, msg.angular_velocity, msg.linear_acceleration
        return (stamp, o.w, o.x, o.y, o.z, g.x, g.y, g.z, a.x, a.y, a.z)
    if topic.endswith("_wrench"):
        f, m = msg.wrench.force, msg.wrench.torque
        return (stamp, msg.header.frame_id, f.x, f.y, f.z, m.x, m.y, m.z)
    if topic == "/ground_truth/com":
        p, v = msg.pose.pose.position, msg.twist.twist.linear
        return (stamp, p.x, p.y, p.z, v.x, v.y, v.z)
    if topic == "/ground_truth/torso":
        p, q = msg.pose.position, msg.pose.orientation
        return (stamp, p.x, p.y, p.z, q.w, q.x, q.y, q.z)
    if topic == "/ground_truth/soles":
        return (stamp, tuple((p.position.x, p.position.y, p.position.z) for p in msg.poses))
    return (stamp,)


def run_sim_alone(tmp_path: Path) -> dict:
    """The sim node lock-step for SIM_S against a responder; what it published, decoded."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseArray, PoseStamped, WrenchStamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu, JointState

    from ismpc_ros.nodes.common import CYCLE_QOS
    from msg_adapters.sensors import stiffness_to_joint_state
    from msg_adapters.stamps import ns_to_time, time_to_ns

    posture, _ = standing_posture(load_robot("nao"))
    names = list(posture)
    domain = next(_DOMAINS)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    got: dict[str, list] = {topic: [] for topic in TOPICS}
    statuses: list = []
    proc = None
    try:
        node = rclpy.create_node("sim_test_responder", context=context)
        pub_cmd = node.create_publisher(JointState, "joint_commands", CYCLE_QOS)
        pub_stiff = node.create_publisher(JointState, "joint_stiffnesses", CYCLE_QOS)
        period_ns = int(round(1e9 / 83.0))

        def on_joint_states(msg: JointState) -> None:
            got["/joint_states"].append(_decoded("/joint_states", msg))
            stamp = time_to_ns(msg.header.stamp)
            n = int(round(stamp / period_ns))
            command = JointState()
            command.header.stamp = ns_to_time(stamp)
            command.name = list(names)
            command.position = [float(posture[name]) for name in names]
            if n == UNKNOWN_AT:
                command.name.append("Tail")
                command.position.append(0.0)
            elif n == NAN_AT:
                command.position[names.index("LKneePitch")] = math.nan
            elif n == CLAMPED_AT:
                command.position[names.index("LKneePitch")] = 5.0
            pub_cmd.publish(command)
            pub_stiff.publish(stiffness_to_joint_state(stamp, dict.fromkeys(names, 1.0)))

        def keep(topic: str):
            return lambda msg: got[topic].append(_decoded(topic, msg))

        types = {
            "/clock": Clock,
            "/imu": Imu,
            "/l_sole_wrench": WrenchStamped,
            "/r_sole_wrench": WrenchStamped,
            "/ground_truth/com": Odometry,
            "/ground_truth/torso": PoseStamped,
            "/ground_truth/soles": PoseArray,
        }
        for topic, cls in types.items():
            node.create_subscription(cls, topic, keep(topic), CYCLE_QOS)
        node.create_subscription(JointState, "/joint_states", on_joint_states, CYCLE_QOS)
        node.create_subscription(
            DiagnosticArray, "/diagnostics", lambda m: statuses.extend(m.status), 100
        )
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        params = get_robot("nao").params_file
        cmd = executable_command("nao_sim_node") + [
            "--ros-args",
            "--params-file",
            str(params),
            "-p",
            "real_time_factor:=0.0",
            "-p",
            f"duration_s:={SIM_S}",
            "-p",
            "min_subscribers:=1",
            "-p",
            "imu_gyro_noise_radps:=0.01",
            "-p",
            "seed:=7",
        ]
        log = open(tmp_path / "nao_sim_node.log", "w")  # noqa: SIM115 - closed below
        proc = subprocess.Popen(
            cmd, env=graph_environment(domain), stdout=log, stderr=subprocess.STDOUT
        )
        deadline = time.monotonic() + 120.0
        while proc.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
        topics = dict(node.get_topic_names_and_types())
        node.destroy_node()
        log.close()
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        rclpy.try_shutdown(context=context)
    return {"got": got, "statuses": statuses, "topics": topics, "code": proc.returncode}


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    return [run_sim_alone(tmp_path_factory.mktemp(f"sim{i}")) for i in range(2)]


def test_the_sim_publishes_nao_interfaces_on_lolas_grid(two_runs):
    run = two_runs[0]
    assert run["code"] == 0
    got = run["got"]
    period_ns = int(round(1e9 / 83.0))
    grid = [n * period_ns for n in range(int(SIM_S * 1e9) // period_ns + 1)]
    assert [s[0] for s in got["/joint_states"]] == grid
    for topic in ("/imu", "/l_sole_wrench", "/r_sole_wrench"):
        assert [s[0] for s in got[topic]] == grid, topic
    # the ground truth at every grid and every control instant (delta = 50 ms)
    control = list(range(0, int(SIM_S * 1e9) + 1, 50_000_000))
    expected = sorted(set(grid) | set(control))
    assert [s[0] for s in got["/ground_truth/com"]] == expected
    assert [s[0] for s in got["/clock"]] == expected
    for topic, type_name in TOPICS.items():
        assert run["topics"][topic] == [type_name], topic
    names, positions = got["/joint_states"][-1][1], got["/joint_states"][-1][2]
    assert len(names) == 26 and "LHipYawPitch" in names and "RAnkleRoll" in names
    assert positions[names.index("RHipYawPitch")] == pytest.approx(
        positions[names.index("LHipYawPitch")], abs=1e-3
    )
    weight = 5.305 * 9.81
    *_, lz = got["/l_sole_wrench"][-1][2:5]
    *_, rz = got["/r_sole_wrench"][-1][2:5]
    assert got["/l_sole_wrench"][-1][1] == "l_sole"
    assert lz + rz == pytest.approx(weight, rel=0.02)
    com = got["/ground_truth/com"][-1]
    assert com[3] == pytest.approx(0.265, abs=5e-3)  # standing at the bridge's CoM height
    assert got["/imu"][-1][10] == pytest.approx(9.81, abs=0.3)
    sim = [s for s in run["statuses"] if s.name == "ismpc_ros: nao_sim_node"]
    assert {kv.key: kv.value for kv in sim[-1].values}["fell"] == "no"


def test_bad_joint_commands_are_refused_or_clamped_with_a_diagnostic(two_runs):
    from diagnostic_msgs.msg import DiagnosticStatus

    statuses = [s for s in two_runs[0]["statuses"] if s.name == "ismpc_ros: nao_sim_node"]
    levels = {DiagnosticStatus.WARN: 1, DiagnosticStatus.ERROR: 2}
    messages = [(levels.get(s.level, 0), s.message) for s in statuses]
    assert any(level == 2 and "unknown joint" in text for level, text in messages), messages
    assert any(level == 2 and "not finite" in text for level, text in messages), messages
    assert any(
        level == 1 and "clamped" in text and "LKneePitch" in text for level, text in messages
    )
    last = {kv.key: kv.value for kv in statuses[-1].values}
    assert last["refused_commands"] == "2" and last["clamped_commands"] == "1"
    assert last["fell"] == "no"
    # the refused commands were not applied: the knee holds the posture; under the clamped
    # one (its limit, 2.11 rad, for one 12 ms cycle) it is measured moving toward it
    states = two_runs[0]["got"]["/joint_states"]
    knee = states[0][1].index("LKneePitch")
    assert abs(states[NAN_AT + 1][2][knee] - states[NAN_AT][2][knee]) < 0.01
    assert abs(states[NAN_AT + 1][3][knee]) < 0.1
    assert states[CLAMPED_AT + 1][3][knee] > 0.5  # rad/s


def test_lock_step_is_deterministic(two_runs):
    first, second = (run["got"] for run in two_runs)
    for topic in TOPICS:
        if topic == "/diagnostics":
            continue
        assert first[topic] == second[topic], topic  # decoded values, bit for bit


def graph_and_offline(
    tmp_path, state_source: str, duration: float = 3.0, velocity_fusion_s: float = 0.0
):
    """A lock-step graph run on the body and the offline body loop of the same walk.

    Returns the run's analysis, its bag and the per-cycle (2, 2) CoM states of both (the
    graph's com_state messages, the offline loop's observer estimates).
    """
    from ismpc_ros.sim import ground_truth_state
    from ismpc_ros.sim.body_loop import BodyWalkSettings, run_body_walk
    from ismpc_ros.tools.bag import BagReader

    extra = {}
    if velocity_fusion_s:
        extra["state_estimator_node:velocity_fusion_time_constant_s"] = velocity_fusion_s
    run = body_graph_run(
        tmp_path, next(_DOMAINS), duration, state_source=state_source, extra_parameters=extra
    )
    result = run_graph(run)
    analysis = analyze_bag(result["bag"], load_robot("nao").eta)
    sim = analysis["diagnostics"]["ismpc_ros: nao_sim_node"]
    assert sim["fell"] == "no" and sim["refused_commands"] == "0"
    assert analysis["diagnostics"]["ismpc_ros: gait_generator_node"]["qp_failures"] == "0"
    graph_states = []
    with BagReader(result["bag"]) as reader:
        for record in reader.messages(["/com_state"]):
            p, v = record.message.pose.pose.position, record.message.twist.twist.linear
            graph_states.append([[p.x, v.x], [p.y, v.y]])
    offline = []
    # the offline loop measures once per tick, then corrects (estimate = measure + correct)
    original = ground_truth_state.GroundTruthState.correct

    def recording(self, com, velocity):
        state = original(self, com, velocity)
        offline.append(state[:, :2].copy())
        return state

    ground_truth_state.GroundTruthState.correct = recording
    try:
        walk = run_body_walk(
            BodyWalkSettings(
                duration_s=duration,
                state_source=state_source,
                velocity_fusion_time_constant_s=velocity_fusion_s,
            )
        )
    finally:
        ground_truth_state.GroundTruthState.correct = original
    assert not walk["fell"]
    return analysis, result["bag"], np.array(graph_states), np.array(offline)


def test_the_graph_walks_the_body_as_the_offline_body_loop(tmp_path):
    from ismpc_ros.tools.bag import BagReader

    analysis, bag, graph_states, offline = graph_and_offline(tmp_path, "ground_truth")
    assert (
        "ground truth"
        in analysis["diagnostics"]["ismpc_ros: ground_truth_state_node"]["state_source"]
    )
    clock_heard: dict[int, int] = {}  # sim time -> when the recorder heard that /clock
    command_heard: dict[int, int] = {}
    with BagReader(bag) as reader:
        for topic, _type, log_ns, msg in reader.messages(["/clock", "/joint_commands"]):
            if topic == "/clock":
                clock_heard.setdefault(msg.clock.sec * 10**9 + msg.clock.nanosec, log_ns)
            else:
                stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                command_heard.setdefault(stamp, log_ns)
    assert len(graph_states) == int(round(3.0 / 0.05)) + 1
    # send_ahead: a cycle's commands come with its reference, before the body reaches their
    # instants (all but the first instant after each t_k: about 3 in 4); sent per instant,
    # a command follows the clock of its instant
    ahead = [command_heard[t] < clock_heard[t] for t in command_heard if t in clock_heard]
    assert len(ahead) > 200 and sum(ahead) > 0.6 * len(ahead)
    # the same state, cycle by cycle, as the offline loop's (one mechanism)
    np.testing.assert_allclose(graph_states[:-1], offline, atol=1e-6)


def test_the_graph_on_the_state_estimator_walks_the_body_as_the_offline_loop(tmp_path):
    """state_estimator_node (leg odometry from joint_states, imu, sole wrenches) in the graph.

    With its velocity fused with the accelerometer (the imu message's linear_acceleration,
    the body's mean acceleration over each packet), as the offline loop's.
    """
    from ismpc_ros.tools.bag import BagReader

    analysis, bag, graph_states, offline = graph_and_offline(
        tmp_path, "estimator", velocity_fusion_s=0.05
    )
    estimator = analysis["diagnostics"]["ismpc_ros: state_estimator_node"]
    assert "leg odometry" in estimator["state_source"]
    assert int(estimator["support_switches"]) >= 4 and estimator["rejected_packets"] == "0"
    with BagReader(bag) as reader:
        zmps = sum(1 for _ in reader.messages(["/measured_zmp"]))
    # every t_k but the last (no sensor packet after the body's end)
    assert len(graph_states) == int(round(3.0 / 0.05))
    assert zmps > 200  # one measured ZMP per 12 ms packet
    np.testing.assert_allclose(graph_states, offline, atol=1e-6)

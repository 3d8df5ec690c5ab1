"""The walk on the robot's clock: an origin, a timer-paced state source, a safe stop.

The controller nodes are built in this process and wired by an in-process bus (every publish
is delivered to every subscription of the topic at once), so the chain runs deterministically
and without DDS: one walk on sim time (stamps from 0) and the same walk on the wall clock
(stamps from an origin of today's ROS time, said on ``walk_start``) must give the same
references to the bit, only their stamps shifted by the origin.
"""

from __future__ import annotations

import math
import os
from collections import defaultdict, deque

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from factories import robot_config, ros_args, run_node
from nav_msgs.msg import Path as PathMsg
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ismpc_ros.core.simulation import initial_state
from msg_adapters.references import cdr_to_reference
from msg_adapters.stamps import time_to_ns
from msg_adapters.state import com_state_to_cdr

#: an origin in today's ROS time, with nanoseconds (2026-12-17 19:00:00.123456789 UTC)
ORIGIN_NS = 1_797_534_000_123_456_789


def _domain() -> int:
    return 60 + os.getpid() % 20


@pytest.fixture
def ros():
    """rclpy initialised with the NAO params file, in a domain of this test's own."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    rclpy.init(
        # the estimator's walk starts without DDS subscribers (the bus delivers)
        args=["test", *ros_args("nao", min_subscribers=0)],
        domain_id=_domain(),
    )
    yield
    rclpy.try_shutdown()


class Bus:
    """Publishers of the nodes deliver straight to the subscriptions of the same topic."""

    def __init__(self, nodes) -> None:
        self.subscriptions = defaultdict(list)
        self.log: list[tuple[str, object]] = []
        self.queue: deque = deque()
        for node in nodes:
            for sub in node.subscriptions:
                self.subscriptions[sub.topic_name].append(sub)
            for pub in node.publishers:
                pub.publish = lambda msg, topic=pub.topic_name: self.publish(topic, msg)

    def publish(self, topic: str, msg) -> None:
        """Queue the message; delivered in order, after the callback that sent it."""
        self.log.append((topic, msg))
        self.queue.append((topic, msg))
        if len(self.queue) == 1:
            while self.queue:
                self._deliver(*self.queue[0])
                self.queue.popleft()

    def _deliver(self, topic: str, msg) -> None:
        for sub in self.subscriptions.get(topic, ()):
            raw = isinstance(msg, (bytes, bytearray))
            if sub.raw and not raw:
                arg = serialize_message(msg)
            elif raw and not sub.raw:
                arg = deserialize_message(bytes(msg), sub.msg_type)
            else:
                arg = msg
            sub.callback(arg)

    def sent(self, topic: str, msg_type):
        """Every message sent on a topic, decoded."""
        return [
            deserialize_message(bytes(m), msg_type) if isinstance(m, (bytes, bytearray)) else m
            for t, m in self.log
            if t == topic
        ]

    def count(self, topic: str) -> int:
        """How many messages were sent on a topic."""
        return sum(1 for t, _ in self.log if t == topic)

    def last(self, topic: str, msg_type):
        """The last message sent on a topic, decoded."""
        m = next(m for t, m in reversed(self.log) if t == topic)
        return deserialize_message(bytes(m), msg_type) if isinstance(m, (bytes, bytearray)) else m


def controllers():
    from ismpc_ros.nodes.footstep_plan_node import FootstepPlanNode
    from ismpc_ros.nodes.gait_generator_node import GaitGeneratorNode
    from ismpc_ros.nodes.sta_node import StaNode

    return [FootstepPlanNode(), StaNode(), GaitGeneratorNode()]


def walk(origin_ns: int | None, cycles: int, stop_at: int | None = None):
    """Close the chain on the LIP (the state of t_{k+1} is the reference's); the bus."""
    from std_msgs.msg import Header

    from msg_adapters.stamps import ns_to_time

    nodes = controllers()
    bus = Bus(nodes)
    config = nodes[0].config
    delta_ns = round(config.sampling_time_s * 1e9)
    offset = origin_ns or 0
    state = initial_state(config)
    states = []
    try:
        for k in range(cycles):
            if stop_at is not None and k == stop_at:
                bus.publish("/walk_stop", String(data="test"))
            msg = com_state_to_cdr(
                state[:, 0], state[:, 1], config.com_height_m, offset + k * delta_ns
            )
            bus.publish("/com_state", msg)
            if k == 0 and origin_ns is not None:
                # the origin comes after the first state: the state waits for it
                bus.publish("/walk_start", Header(stamp=ns_to_time(origin_ns), frame_id="world"))
            assert bus.count("/reference") == k + 1, f"cycle {k}: no reference"
            last = bus.last("/reference", MultiDOFJointTrajectory)
            sample = cdr_to_reference(serialize_message(last))
            com, velocity = sample.positions_next[0, :2], sample.velocities_next[0, :2]
            zmp = sample.positions_next[1, :2]
            state = np.column_stack([com, velocity, zmp])
            states.append(state)
        return bus, nodes, states
    finally:
        for node in nodes:
            node.destroy_node()


def test_the_walk_on_the_wall_clock_is_the_walk_on_sim_time_shifted_by_its_origin(ros):
    sim_bus, _, sim_states = walk(None, 60)
    wall_bus, nodes, wall_states = walk(ORIGIN_NS, 60)
    # the same walk, to the bit
    assert np.array_equal(np.array(sim_states), np.array(wall_states))
    # stamped in ROS time: every reference at origin + k delta
    delta_ns = round(nodes[0].config.sampling_time_s * 1e9)
    for bus, offset in ((sim_bus, 0), (wall_bus, ORIGIN_NS)):
        stamps = [
            time_to_ns(m.header.stamp) for m in bus.sent("/reference", MultiDOFJointTrajectory)
        ]
        assert stamps == [offset + k * delta_ns for k in range(60)]
    # footstep times too: the adapted timing's landings are the sim walk's plus the origin
    sim_plans = sim_bus.sent("/adapted_timing", PathMsg)
    wall_plans = wall_bus.sent("/adapted_timing", PathMsg)
    assert len(sim_plans) == len(wall_plans) == 60
    for a, b in zip(sim_plans, wall_plans):
        assert [time_to_ns(p.header.stamp) + ORIGIN_NS for p in a.poses] == [
            time_to_ns(p.header.stamp) for p in b.poses
        ]
    # the first state waited for walk_start and was not lost
    assert nodes[0].walk.waited >= 1 and nodes[0].walk.origin_ns == ORIGIN_NS


def test_a_walk_stop_lands_the_swing_foot_closes_and_stands(ros):
    bus, nodes, states = walk(ORIGIN_NS, 140, stop_at=30)
    plan_node = nodes[0]
    assert plan_node.schedule.is_standing
    # the walk went on to the end (no stall), the CoM came to rest over the feet
    final = states[-1]
    feet = [plan_node.schedule.support, plan_node.schedule.previous]
    assert np.allclose(final[:, 0], final[:, 2], atol=2e-3)
    assert abs(final[0, 1]) < 5e-3 and abs(final[1, 1]) < 5e-3
    assert abs(final[0, 0] - feet[0].x_m) < 0.03
    # and it said so, as an ERROR of the footstep plan node
    said = [
        status.message
        for array in bus.sent("/diagnostics", DiagnosticArray)
        for status in array.status
        if status.name.endswith("footstep_plan_node") and status.level == status.ERROR
    ]
    assert any("walk stop" in message for message in said), said


class FakeClock:
    """A node clock that reads what the test sets (ROS time [ns])."""

    def __init__(self, now_ns: int) -> None:
        self.now_ns = now_ns

    def now(self):
        from rclpy.time import Time

        return Time(nanoseconds=self.now_ns)


@pytest.fixture(scope="module")
def standing_packet():
    """The sensor messages of NAO standing in the bridge's posture (a settled MuJoCo body)."""
    from ismpc_ros.robots.nao.body import nao_body_constants, nao_urdf_path
    from ismpc_ros.sim.body_loop import standing_posture
    from ismpc_ros.sim.mujoco_body import MujocoBody

    config = robot_config("nao")
    body = MujocoBody(nao_urdf_path(), nao_body_constants())
    posture, midpoint = standing_posture(config)
    body.reset(posture, sole_midpoint_xy_m=midpoint)
    body.step_to(0.5)
    return body.observe()


def packet_messages(observation, stamp_ns: int):
    """(topic, message) of one sensor packet, as nao_sim_node publishes it."""
    from msg_adapters.sensors import SOLE_FRAMES, imu_message, joint_state, sole_wrench_message

    o = observation
    out = [
        (
            "/joint_states",
            joint_state(stamp_ns, o.joint_names, o.joint_positions_rad, o.joint_velocities_radps),
        ),
        (
            "/imu",
            imu_message(
                stamp_ns,
                o.imu_quaternion_wxyz,
                o.imu_angular_velocity_radps,
                o.imu_linear_acceleration_mps2,
            ),
        ),
    ]
    for topic, wrench, frame in zip(
        ("/l_sole_wrench", "/r_sole_wrench"), (o.left_sole, o.right_sole), SOLE_FRAMES
    ):
        out.append((topic, sole_wrench_message(stamp_ns, wrench.force_n, wrench.torque_nm, frame)))
    return out


def test_the_estimator_ticks_on_its_timer_bridges_late_sensors_and_stops_the_walk(
    ros, standing_packet
):
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Header

    from ismpc_ros.nodes.anchored_state import START_SETTLE_S
    from ismpc_ros.nodes.state_estimator_node import StateEstimatorNode

    node = StateEstimatorNode()
    clock = FakeClock(ORIGIN_NS - 300_000_000)
    node.get_clock = lambda: clock
    bus = Bus([node])
    delta_ns = round(node.config.sampling_time_s * 1e9)
    period_ns = 12_000_000

    def states():
        return bus.sent("/com_state", Odometry)

    try:
        assert node.timer_clocked  # use_sim_time false: the timer paces the cycles
        node.on_tick()
        assert states() == [] and bus.sent("/walk_start", Header) == []  # nothing measured
        # LoLA's packets every 12 ms from a stamp on no grid; the ticks every delta
        # the walk starts START_SETTLE_S after the first tick with a measurement and
        # listeners: the first ticks publish nothing
        settle = math.ceil(round(START_SETTLE_S / node.config.sampling_time_s, 9)) - 1
        tick_ns = ORIGIN_NS - settle * delta_ns
        packet_ns = tick_ns - 100_000_000 + 3_141_593
        for _ in range(settle + 20):
            while packet_ns <= tick_ns:
                for topic, msg in packet_messages(standing_packet, packet_ns):
                    bus.publish(topic, msg)
                packet_ns += period_ns
            clock.now_ns = tick_ns
            node.on_tick()
            tick_ns += delta_ns
        starts = bus.sent("/walk_start", Header)
        assert [time_to_ns(h.stamp) for h in starts] == [ORIGIN_NS]
        stamps = [time_to_ns(m.header.stamp) for m in states()]
        assert stamps == [ORIGIN_NS + k * delta_ns for k in range(20)]
        truth = standing_packet.com_position_m
        for m in states():
            position = np.array([m.pose.pose.position.x, m.pose.pose.position.y])
            velocity = np.array([m.twist.twist.linear.x, m.twist.twist.linear.y])
            assert np.linalg.norm(position - truth[:2]) < 5e-3
            assert np.linalg.norm(velocity) < 0.02
        assert node.bridged_cycles == 0 and bus.sent("/walk_stop", String) == []
        # the covariance: the estimate's x, y variances, the rest not estimated
        fresh = states()[-1]
        pose_cov, twist_cov = np.array(fresh.pose.covariance), np.array(fresh.twist.covariance)
        for cov in (pose_cov, twist_cov):
            assert np.all(np.isfinite(cov)) and 0.0 <= cov[0] < 1.0 and 0.0 <= cov[7] < 1.0
            assert list(cov[[14, 21, 28, 35]]) == [1e6] * 4
        assert pose_cov[0] > 0.0  # the standing body's CoM was taken up from the start's
        # the sensors stop: one period later the prediction bridges them, two later the walk
        # is asked to stop, once; the states go on, finite, on the grid
        for _ in range(6):
            clock.now_ns = tick_ns
            node.on_tick()
            tick_ns += delta_ns
        assert node.bridged_cycles >= 5
        stops = bus.sent("/walk_stop", String)
        assert len(stops) == 1 and "stale" in stops[0].data, stops
        stamps = [time_to_ns(m.header.stamp) for m in states()]
        assert stamps == [ORIGIN_NS + k * delta_ns for k in range(26)]
        for m in states():
            assert np.isfinite([m.pose.pose.position.x, m.twist.twist.linear.x]).all()
        # bridged by the prediction, the estimate is less certain
        assert states()[-1].pose.covariance[0] > pose_cov[0]
        # a tick more than a period late catches up: consecutive stamps, none skipped (a
        # tick publishes every instant due within half a period of it)
        clock.now_ns = tick_ns + delta_ns * 6 // 5
        node.on_tick()
        stamps = [time_to_ns(m.header.stamp) for m in states()]
        assert stamps == [ORIGIN_NS + k * delta_ns for k in range(28)]
    finally:
        node.destroy_node()


@pytest.mark.parametrize(
    "node, parameters, named",
    [
        ("nao_sim_node", {"stamp_clock": "wall", "real_time_factor": 0.0}, "real_time_factor"),
        ("nao_sim_node", {"stamp_clock": "gps"}, "stamp_clock"),
        ("state_estimator_node", {"cycle_clock": "sundial"}, "cycle_clock"),
    ],
)
def test_clock_parameters_are_checked_at_start_up(node, parameters, named):
    done = run_node(node, ros_args("nao", **parameters), _domain())
    assert done.returncode == 2, done.stdout + done.stderr
    assert named in done.stdout + done.stderr
    assert "Traceback" not in done.stdout + done.stderr


@pytest.mark.ros
@pytest.mark.slow
def test_the_graph_runs_on_the_wall_clock_with_only_a_robots_topics(tmp_path):
    """NAO's graph on the wall clock against the body stamping like nao_lola, no /clock.

    What is checked is the clock, not the walk (a paced run on a loaded machine may stumble):
    every node on the wall clock, the estimator's timer the cycle source, its walk_start the
    origin of every controller output, stamps on origin + k delta in today's ROS time.
    """
    from ismpc_ros.tools.bag import BagReader
    from ismpc_ros.tools.graph import GraphRun, run_graph, walk_origin_ns

    run = GraphRun(
        robot="nao",
        plant="mujoco",
        state_source="estimator",
        clock="wall",
        real_time_factor=1.0,
        duration_s=2.0,
        out_dir=tmp_path,
        domain_id=80 + os.getpid() % 20,
        timeout_s=120.0,
    )
    result = run_graph(run)
    origin = walk_origin_ns(result["bag"])
    assert origin > 1_700_000_000 * 10**9  # the PC's ROS time (2023 on), not sim time
    delta_ns = 50_000_000
    with BagReader(result["bag"]) as bag:
        assert "/clock" not in bag.topics or bag.topics["/clock"].message_count == 0
        stamps: dict[str, list[int]] = {}
        for topic, _type, _log, msg in bag.messages(
            topics=("/com_state", "/reference", "/adapted_timing", "/joint_states")
        ):
            stamps.setdefault(topic, []).append(time_to_ns(msg.header.stamp))
    states = stamps["/com_state"]
    assert len(states) >= 10
    assert states == [origin + k * delta_ns for k in range(len(states))]
    # the controllers answered on the same grid, in ROS time
    # (up to the last state recorded: a recorder behind the real-time nodes at the end of the
    # run may not have written the last states it was sent)
    answered = {s for s in stamps["/reference"] if s <= states[-1]}
    assert answered <= set(states) and len(answered) >= 10
    assert {s for s in stamps["/adapted_timing"] if s <= states[-1]} <= set(states)
    # the body's packets are stamped in the same ROS time, around the walk
    packets = stamps["/joint_states"]
    assert abs(packets[0] - origin) < 60 * 10**9


def test_another_nodes_wall_stamped_states_at_20_hz_drive_the_walk(ros):
    """The issue's trial: wall-stamped states at 20 Hz, on no grid, now make a walk."""
    from nav_msgs.msg import Odometry

    from ismpc_ros.nodes.state_relay_node import StateRelayNode
    from msg_adapters.state import com_state_to_cdr

    relay = StateRelayNode()
    nodes = controllers() + [relay]
    clock = FakeClock(ORIGIN_NS)
    for node in nodes:
        node.get_clock = lambda: clock
    bus = Bus(nodes)
    config = relay.config
    delta_ns = round(config.sampling_time_s * 1e9)
    rng = np.random.default_rng(5)
    state = initial_state(config)
    try:
        estimate_ns = ORIGIN_NS - 700_000_000
        tick_ns = ORIGIN_NS - 600_000_000
        for _ in range(80):
            while estimate_ns <= tick_ns:  # another node's estimate, 20 Hz, jittered stamps
                bus.publish(
                    "/measured_com_state",
                    com_state_to_cdr(state[:, 0], state[:, 1], config.com_height_m, estimate_ns),
                )
                estimate_ns += 50_000_000 + int(rng.integers(-3_000_000, 3_000_000))
            clock.now_ns = tick_ns
            relay.on_tick()
            tick_ns += delta_ns
            if bus.count("/reference"):  # the body follows the reference (the LIP closes the loop)
                last = bus.last("/reference", MultiDOFJointTrajectory)
                sample = cdr_to_reference(serialize_message(last))
                state = np.column_stack(
                    [
                        sample.positions_next[0, :2],
                        sample.velocities_next[0, :2],
                        sample.positions_next[1, :2],
                    ]
                )
        states = bus.sent("/com_state", Odometry)
        origin = relay.origin_ns
        assert origin is not None and len(states) >= 60
        stamps = [time_to_ns(m.header.stamp) for m in states]
        assert stamps == [origin + k * delta_ns for k in range(len(states))]
        # every cycle answered: candidates, adapted timing and a reference per state
        for topic, cls in (
            ("/candidate_timing", PathMsg),
            ("/adapted_timing", PathMsg),
            ("/reference", MultiDOFJointTrajectory),
        ):
            answered = {time_to_ns(m.header.stamp) for m in bus.sent(topic, cls)}
            assert set(stamps) <= answered, topic
        # and the walk walks: the CoM moved forward at about the commanded 0.1 m/s
        assert state[0, 0] > 0.05
    finally:
        for node in nodes:
            node.destroy_node()


def test_a_state_received_twice_heals_answers_lost_between_the_controllers(ros):
    """The start-up race: outputs of cycle 0 sent before the plan node had matched them."""
    nodes = controllers()
    plan_node = nodes[0]
    bus = Bus(nodes)
    lost = {"/footsteps", "/adapted_timing"}
    plan_subscriptions = set(map(id, plan_node.subscriptions))

    def deliver(topic, msg, original=bus._deliver):
        if topic in lost:  # the plan node does not hear cycle 0's footsteps and timing
            kept = bus.subscriptions[topic]
            bus.subscriptions[topic] = [s for s in kept if id(s) not in plan_subscriptions]
            original(topic, msg)
            bus.subscriptions[topic] = kept
            lost.discard(topic)
        else:
            original(topic, msg)

    bus._deliver = deliver
    config = plan_node.config
    delta_ns = round(config.sampling_time_s * 1e9)
    state = initial_state(config)
    try:
        for k in range(3):
            msg = com_state_to_cdr(state[:, 0], state[:, 1], config.com_height_m, k * delta_ns)
            bus.publish("/com_state", msg)
            if k == 1:  # the chain is stuck on cycle 1: the state source offers it again
                assert len(bus.sent("/reference", MultiDOFJointTrajectory)) == 1
                bus.publish("/com_state", msg)
        stamps = [
            time_to_ns(m.header.stamp) for m in bus.sent("/reference", MultiDOFJointTrajectory)
        ]
        assert sorted(set(stamps)) == [0, delta_ns, 2 * delta_ns]
        # each answered once per state sent, and the cycle before a resent state once more
        # (the replay's rule), never more
        for topic, cls in (("/reference", MultiDOFJointTrajectory), ("/adapted_timing", PathMsg)):
            got = [time_to_ns(m.header.stamp) for m in bus.sent(topic, cls)]
            assert [got.count(k * delta_ns) for k in range(3)] == [2, 1, 1], topic
    finally:
        for node in nodes:
            node.destroy_node()

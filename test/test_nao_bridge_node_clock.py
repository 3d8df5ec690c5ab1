"""nao_bridge_node on a robot's clock: paced by joint_states, deaf to other clocks, stops soft.

The pacing and the refusal are tested on nodes built in this process (their own domain, what
they publish captured, callbacks called directly, the node's clock replaced by one the test
sets); the stop runs the node as a process and interrupts it (SIGINT) while it commands.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from factories import params_path
from rclpy.time import Time

from msg_adapters.references import ReferenceSample, reference_to_cdr
from msg_adapters.stamps import time_to_ns

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parent.parent
DELTA_NS = 50_000_000
#: NAO standing, feet at +-5 cm: positions of com, zmp, l_sole, r_sole
STANDING = np.array([[0.0, 0.0, 0.245], [0.0, 0.0, 0.0], [0.0, 0.05, 0.0], [0.0, -0.05, 0.0]])
#: a wall-clock time [ns] (2027)
WALL_NS = 1_800_000_000 * 10**9


def _domain(offset: int) -> int:
    return 160 + (os.getpid() + offset) % 60


class SetClock:
    """A node clock that reads what the test sets (the wall clock, or sim time)."""

    def __init__(self, t_ns: int, sim: bool = False) -> None:
        self.t_ns = t_ns
        self.ros_time_is_active = sim

    def now(self) -> Time:
        return Time(nanoseconds=self.t_ns)


def reference(t_ns: int) -> bytes:
    """A standing reference over [t_ns, t_ns + 50 ms], serialized."""
    zeros = np.zeros((4, 3))
    return reference_to_cdr(
        ReferenceSample(t_ns, DELTA_NS * 1e-9, STANDING, zeros, STANDING, zeros)
    )


def packet(stamp_ns: int = 0):
    """One joint_states message stamped stamp_ns, whose angles do not matter here."""
    from sensor_msgs.msg import JointState

    msg = JointState(name=["LKneePitch"], position=[0.5])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    return msg


def moving_reference(t_ns: int) -> bytes:
    """A reference whose CoM moves along x at 0.1 m/s, at 0 at WALL_NS, serialized."""
    now, nxt = STANDING.copy(), STANDING.copy()
    now[0, 0] = (t_ns - WALL_NS) * 1e-10
    nxt[0, 0] = (t_ns + DELTA_NS - WALL_NS) * 1e-10
    velocities = np.zeros((4, 3))
    velocities[0, 0] = 0.1
    return reference_to_cdr(
        ReferenceSample(t_ns, DELTA_NS * 1e-9, now, velocities, nxt, velocities)
    )


@pytest.fixture
def bridge(request):
    """A NaoBridgeNode (NAO params; extra -p arguments from the test's param), captured."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    extra = getattr(request, "param", [])
    rclpy.init(
        args=["test", "--ros-args", "--params-file", str(params_path("nao")), *extra],
        domain_id=_domain(hash(request.node.name) % 53),
    )
    from ismpc_ros.nodes.nao_bridge_node import NaoBridgeNode

    node = NaoBridgeNode()
    node.sent = []
    for pub in list(node.publishers):

        def publish(msg, topic=pub.topic_name):
            node.sent.append((topic, msg))

        pub.publish = publish
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def sent(node, topic: str) -> list:
    out = [msg for name, msg in node.sent if name == topic]
    node.sent[:] = [(name, msg) for name, msg in node.sent if name != topic]
    return out


def statuses(node) -> list:
    return [s for msg in sent(node, "/diagnostics") for s in msg.status]


def test_each_joint_states_packet_is_answered_with_the_targets_of_the_next_cycle(
    bridge, monkeypatch
):
    """On the wall clock: one command per packet, stamped as it, aimed a cycle later.

    The packets' own rhythm, jitter included, times the commands (none skipped, none given
    twice); the timer is the fallback when they stop.
    """
    from ismpc_ros.nodes import nao_bridge_node

    monkeypatch.setattr(nao_bridge_node, "JOINT_STATES_PACE_S", 1e9)  # packets stay fresh
    clock = SetClock(WALL_NS)
    bridge.get_clock = lambda: clock
    period = bridge.bridge.period_ns
    bridge.on_joint_states(packet(WALL_NS))  # the robot is there; nothing to command yet
    assert sent(bridge, "/joint_commands") == []
    start = WALL_NS - 2 * DELTA_NS
    bridge.on_reference(moving_reference(start))
    # the first command goes at once (a body that waits for it sends no packet before)
    first = sent(bridge, "/joint_commands")
    assert first and all(time_to_ns(c.header.stamp) % period == 0 for c in first)
    sent(bridge, "/joint_stiffnesses")
    for k in range(1, 5):  # [now - 100 ms, now + 150 ms]
        bridge.on_reference(moving_reference(start + k * DELTA_NS))
    assert sent(bridge, "/joint_commands") == []  # then references wait for the next packet
    stamps = [WALL_NS + 3_000_000, WALL_NS + 16_000_000, WALL_NS + 25_000_000]  # jittered
    for stamp in stamps:
        clock.t_ns = stamp + 1_000_000
        bridge.on_joint_states(packet(stamp))
        commands = sent(bridge, "/joint_commands")
        assert [time_to_ns(c.header.stamp) for c in commands] == [stamp]
        # the CoM target is the reference's at the packet's stamp plus one LoLA cycle
        target = bridge.bridge.last_command.targets[0]
        assert target[0] == pytest.approx((stamp + period - WALL_NS) * 1e-10, abs=1e-9)
        stiffness = sent(bridge, "/joint_stiffnesses")
        assert [s.header.stamp for s in stiffness] == [commands[0].header.stamp]
    bridge.on_timer()  # the packets pace: the timer stands back
    assert sent(bridge, "/joint_commands") == []
    assert bridge.pacing() == "joint_states"
    # no packet for a while: the timer sends every due grid command again
    bridge.joint_states_s = -float("inf")
    clock.t_ns = WALL_NS + 60_000_000
    bridge.on_timer()
    commands = sent(bridge, "/joint_commands")
    assert commands and all(time_to_ns(c.header.stamp) % period == 0 for c in commands)
    assert bridge.pacing() == "timer"


def _refused(node) -> list:
    return [
        s
        for s in statuses(node)
        if s.level == DiagnosticStatus.ERROR
        and {kv.key: kv.value for kv in s.values}.get("fault") == "reference_clock"
    ]


def test_a_sim_time_reference_on_the_wall_clock_is_refused_with_an_error(bridge):
    """The runaway of issue 17: a sim-stamped reference on a robot is refused, never sampled."""
    assert not bridge.get_clock().ros_time_is_active
    bridge.on_reference(reference(DELTA_NS))  # sim time: 0.05 s
    bridge.on_joint_states(packet())
    bridge.on_timer()
    assert sent(bridge, "/joint_commands") == []
    assert bridge.bridge.latest_reference_end_ns == -1  # not kept
    refused = _refused(bridge)
    assert len(refused) == 1
    assert "stamped 0.050 s" in refused[0].message and "wall clock" in refused[0].message
    values = {kv.key: kv.value for kv in refused[0].values}
    assert values["other_clock_references"] == "1" and values["rejected_inputs"] == "1"
    assert bridge.health.callback_errors == 0
    # a reference of the node's own clock is taken (and sent at once: no packet paces)
    bridge.joint_states_s = -float("inf")
    now = bridge.get_clock().now().nanoseconds
    bridge.on_reference(reference(now - DELTA_NS // 2))
    assert bridge.bridge.latest_reference_end_ns == now + DELTA_NS // 2
    assert sent(bridge, "/joint_commands")


@pytest.mark.parametrize("bridge", [["-p", "use_sim_time:=true"]], indirect=True)
def test_under_sim_time_before_the_first_clock_sim_references_are_taken(bridge):
    """Sim time reads 0 before /clock: a reference at 0 is consistent, one on the wall is not."""
    clock = bridge.get_clock()
    assert clock.ros_time_is_active and clock.now().nanoseconds == 0
    bridge.on_reference(reference(0))
    assert bridge.bridge.latest_reference_end_ns == DELTA_NS
    assert _refused(bridge) == []
    assert [time_to_ns(c.header.stamp) for c in sent(bridge, "/joint_commands")] == [0]
    bridge.on_reference(reference(time.time_ns()))
    refused = _refused(bridge)
    assert len(refused) == 1 and "no /clock yet" in refused[0].message
    assert bridge.bridge.latest_reference_end_ns == DELTA_NS


@pytest.mark.parametrize("bridge", [["-p", "use_sim_time:=true"]], indirect=True)
def test_an_instant_offered_again_resends_its_command_once(bridge):
    """A lock-step body offers its instant anew: that instant's command goes again.

    The command may not be the last one sent (one ahead of the clock followed it): the resend
    neither upsets the list of recent commands it walks nor adds the command to it again.
    """
    from dataclasses import replace

    from rosgraph_msgs.msg import Clock

    bridge.on_reference(reference(0))
    first = sent(bridge, "/joint_commands")
    assert len(first) == 1 and bridge.recent
    command = bridge.recent[-1]
    period = bridge.bridge.period_ns
    bridge.recent.clear()
    bridge.recent.extend([replace(command, t_ns=period), replace(command, t_ns=2 * period)])
    bridge.last_clock_ns = period
    tick = Clock()
    tick.clock.sec, tick.clock.nanosec = divmod(period, 10**9)
    bridge.on_clock(tick)  # raised "deque mutated during iteration" before
    again = [time_to_ns(c.header.stamp) for c in sent(bridge, "/joint_commands")]
    assert period in again  # resent (the bridge's own command of that instant may follow)
    resent = [c for c in bridge.recent if c.t_ns == period]
    assert len({id(c) for c in resent}) == len(resent)  # no command listed twice


def test_the_wall_clock_refuses_what_is_off_by_more_than_the_bound(bridge):
    """max_reference_clock_offset_s (60 s): 59 s off is the same clock, 61 s off is another."""
    clock = SetClock(WALL_NS)
    bridge.get_clock = lambda: clock
    bridge.on_reference(reference(WALL_NS - 59 * 10**9))
    assert _refused(bridge) == []
    bridge.on_reference(reference(WALL_NS + 61 * 10**9))
    assert len(_refused(bridge)) == 1
    assert bridge.bridge.latest_reference_end_ns == WALL_NS - 59 * 10**9 + DELTA_NS


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["sigint", "sigterm"])
def test_a_signal_ramps_the_stiffness_down_before_the_node_leaves(tmp_path, signum):
    """Ctrl-C (or a SIGTERM) on a commanding bridge: joint_stiffnesses down to 0, then exit."""
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from ismpc_ros.nodes.common import CYCLE_QOS

    domain = _domain(71 + int(signum))
    env = dict(
        os.environ,
        PYTHONPATH=str(REPO),
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
    )
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    log = open(tmp_path / "nao_bridge_node.log", "w")  # noqa: SIM115 - closed below
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ismpc_ros.nodes.nao_bridge_node",
            "--ros-args",
            "--params-file",
            str(params_path("nao")),
            "-p",
            "stiffness_ramp_s:=0.3",
        ],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    got: list[tuple[int, float]] = []  # (stamp, the lowest stiffness of the message)
    try:
        node = rclpy.create_node("ramp_down_listener", context=context)
        pub = node.create_publisher(MultiDOFJointTrajectory, "reference", CYCLE_QOS)
        node.create_subscription(
            JointState,
            "joint_stiffnesses",
            lambda m: got.append((time_to_ns(m.header.stamp), min(m.effort))),
            CYCLE_QOS,
        )
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)

        def spin_until(done, timeout_s: float) -> bool:
            deadline = time.monotonic() + timeout_s
            while not done() and time.monotonic() < deadline and proc.poll() is None:
                k = time.time_ns() // DELTA_NS
                if pub.get_subscription_count():
                    for j in (k, k + 1):  # the walk's references, on the wall clock
                        pub.publish(reference(j * DELTA_NS))
                executor.spin_once(timeout_sec=0.01)
            return done()

        # commanding, the stiffness ramped up (generous deadlines: a start, not a speed)
        assert spin_until(lambda: any(level >= 0.99 for _, level in got), 120.0), got[-3:]
        commanded = len(got)
        proc.send_signal(signum)
        code = proc.wait(timeout=60.0)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
        node.destroy_node()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        log.close()
        rclpy.try_shutdown(context=context)
    output = (tmp_path / "nao_bridge_node.log").read_text()
    assert code == 0, output
    assert "not published" not in output and "Traceback" not in output, output
    after = [level for _, level in got[commanded:]]
    assert after and after[-1] == 0.0, (after, output)  # the ramp reached 0
    ramp = after[after.index(max(after)) :]
    assert len(ramp) > 5 and all(b <= a for a, b in zip(ramp, ramp[1:])), after
    stamps = [stamp for stamp, _ in got]
    assert stamps == sorted(stamps)

"""The NAO bridge's managed lifecycle and the lifecycle supervisor, as processes on real DDS.

Each test runs its own ROS_DOMAIN_ID (discovery on localhost; the children inherit the
environment). The bridge is fed standing references on the wall clock; what it publishes is
judged by the messages' stamps and values, never by how long the test waited: every wait is a
generous upper bound for a loaded machine.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from factories import params_path

from msg_adapters.references import ReferenceSample, reference_to_cdr
from msg_adapters.stamps import time_to_ns

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parent.parent
DELTA_NS = 50_000_000
#: NAO standing, feet at +-5 cm: positions of com, zmp, l_sole, r_sole
STANDING = np.array([[0.0, 0.0, 0.245], [0.0, 0.0, 0.0], [0.0, 0.05, 0.0], [0.0, -0.05, 0.0]])
RAMP_S = 0.3
#: the bridge's command period [ns] (83 Hz) and its stop's LoLA cycle [s]
PERIOD_NS = round(1e9 / 83.0)
LOLA_CYCLE_S = 0.012
#: upper bounds only: a process start on a loaded machine, a transition, a ramp's messages
START_S = 120.0
WAIT_S = 60.0


def _domain(offset: int) -> int:
    return 20 + (os.getpid() + offset) % 20


def reference(t_ns: int) -> bytes:
    """A standing reference over [t_ns, t_ns + 50 ms], serialized."""
    zeros = np.zeros((4, 3))
    return reference_to_cdr(
        ReferenceSample(t_ns, DELTA_NS * 1e-9, STANDING, zeros, STANDING, zeros)
    )


@pytest.fixture
def domain(request, monkeypatch):
    """This test's ROS_DOMAIN_ID, in the environment the children inherit."""
    value = _domain(sum(map(ord, request.node.name)) % 17)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(value))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("PYTHONPATH", str(REPO))
    return value


class Bridge:
    """A nao_bridge_node process (NAO params, the test's -p overrides), its log in a file."""

    def __init__(self, tmp_path: Path, *overrides: str) -> None:
        self.log_path = tmp_path / f"nao_bridge_node_{time.monotonic_ns()}.log"
        self._log = open(self.log_path, "w")  # noqa: SIM115 - closed in stop()
        args = [a for o in overrides for a in ("-p", o)]
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "ismpc_ros.nodes.nao_bridge_node",
                "--ros-args",
                "--params-file",
                str(params_path("nao")),
                *args,
            ],
            stdout=self._log,
            stderr=subprocess.STDOUT,
        )

    def output(self) -> str:
        return self.log_path.read_text()

    def interrupt(self) -> int:
        """SIGINT; the exit code."""
        self.proc.send_signal(signal.SIGINT)
        return self.proc.wait(timeout=WAIT_S)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._log.close()


class DrivingNode:
    """A node of the test's own, its executor and a Supervisor of one managed node."""

    def __init__(self, domain: int, name: str, managed: str) -> None:
        from ismpc_ros.tools.supervisor import Supervisor

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.supervisor = Supervisor(
            self.node, [managed], timeout_s=WAIT_S, executor=self.executor
        )

    def spin(self, done=lambda: False, seconds: float = WAIT_S) -> bool:
        """Spin until done() or `seconds` passed (an upper bound); done()."""
        deadline = time.monotonic() + seconds
        while not done() and time.monotonic() < deadline:
            self.each_spin()
            self.executor.spin_once(timeout_sec=0.01)
        return done()

    def each_spin(self) -> None:
        """What the node does before each spin (nothing)."""

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class Listener(DrivingNode):
    """The test's node: feeds references, records the bridge's output, drives its lifecycle."""

    def __init__(self, domain: int) -> None:
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import MultiDOFJointTrajectory

        from ismpc_ros.nodes.common import CYCLE_QOS

        super().__init__(domain, "lifecycle_test", "nao_bridge_node")
        self.feed = True
        self.pub = self.node.create_publisher(MultiDOFJointTrajectory, "reference", CYCLE_QOS)
        #: (stamp [ns], the lowest stiffness of the message), in arrival order
        self.stiffness: list[tuple[int, float]] = []
        #: joint_commands stamps [ns], in arrival order
        self.commands: list[int] = []
        self.node.create_subscription(
            JointState,
            "joint_stiffnesses",
            lambda m: self.stiffness.append((time_to_ns(m.header.stamp), min(m.effort))),
            CYCLE_QOS,
        )
        self.node.create_subscription(
            JointState,
            "joint_commands",
            lambda m: self.commands.append(time_to_ns(m.header.stamp)),
            CYCLE_QOS,
        )

    def spin(self, done=lambda: False, seconds: float = WAIT_S, feed: bool = True) -> bool:
        """Spin (feeding references on the wall clock) until done() or `seconds` passed."""
        self.feed = feed
        return super().spin(done, seconds)

    def each_spin(self) -> None:
        """Feed the references of now and the next instant, once the bridge listens."""
        if self.feed and self.pub.get_subscription_count():
            k = time.time_ns() // DELTA_NS
            for j in (k, k + 1):
                self.pub.publish(reference(j * DELTA_NS))

    def state(self) -> str:
        return self.supervisor.state("nao_bridge_node")

    def wait_for_state(self, label: str, seconds: float = WAIT_S) -> bool:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            if self.state() == label:
                return True
            self.spin(seconds=0.1, feed=False)
        return False

    def ramped_up(self) -> bool:
        return any(level >= 1.0 for _, level in self.stiffness)


@pytest.fixture
def listener(domain):
    node = Listener(domain)
    try:
        yield node
    finally:
        node.close()


def assert_ramp_up(got: list[tuple[int, float]]) -> None:
    """From 0 at the first command to 1, linear in the stamps over RAMP_S (one stamp each)."""
    stamps = [stamp for stamp, _ in got]
    assert stamps == sorted(set(stamps)), "one stiffness per command, in order"
    t0 = stamps[0]
    assert got[0][1] == 0.0
    for stamp, level in got:
        # (the node computes in float seconds since 1970: ~0.4 us of resolution)
        assert level == pytest.approx(min(1.0, (stamp - t0) * 1e-9 / RAMP_S), abs=1e-5)
    first_full = next(stamp for stamp, level in got if level >= 1.0)
    # reached over the ramp's duration of command time (at the first instant at or past it;
    # a loaded bridge far behind may jump instants)
    assert 0.0 <= (first_full - t0) * 1e-9 - RAMP_S < 0.1


def assert_ramp_down(after: list[tuple[int, float]], start: float = 1.0) -> None:
    """start -> 0 in LoLA cycles over RAMP_S, each stamped a command period after the last."""
    cycles = max(1, math.ceil(RAMP_S * start / LOLA_CYCLE_S))
    assert len(after) == cycles, after
    levels = [level for _, level in after]
    assert levels == pytest.approx([start * (1.0 - i / cycles) for i in range(1, cycles + 1)])
    assert levels[-1] == 0.0
    stamps = [stamp for stamp, _ in after]
    assert all(b - a >= PERIOD_NS for a, b in zip(stamps, stamps[1:]))


def ramp_down_part(listener: Listener) -> list[tuple[int, float]]:
    """The stiffness messages stamped after the last command: the ramp down."""
    last_command = max(listener.commands)
    return [(stamp, level) for stamp, level in listener.stiffness if stamp > last_command]


def test_the_bridge_commands_only_while_active_and_ramps_its_stiffness(tmp_path, listener):
    """autostart false: nothing until activated; up from 0 over the ramp; down, then silence.

    Then a configure and activate again (from nothing, the ramp from 0 again), and a SIGINT
    on the active bridge deactivates it first: its ramp down is published before it exits.
    """
    bridge = Bridge(tmp_path, "autostart:=false", f"stiffness_ramp_s:={RAMP_S}")
    try:
        listener.supervisor.timeout_s = START_S
        listener.supervisor.wait_for_services()
        listener.supervisor.timeout_s = WAIT_S
        assert listener.state() == "unconfigured"
        assert listener.pub.get_subscription_count() == 0  # no topics before the configure
        assert listener.supervisor.transition("nao_bridge_node", "configure")
        assert listener.state() == "inactive"
        # inactive: it takes references (subscribed) but commands nothing
        assert listener.spin(lambda: listener.pub.get_subscription_count() > 0, START_S)
        listener.spin(seconds=1.0)
        assert listener.commands == [] and listener.stiffness == []
        # active: commanded from the first reference, the stiffness ramped up from 0
        assert listener.supervisor.transition("nao_bridge_node", "activate")
        assert listener.spin(listener.ramped_up), listener.stiffness[-3:]
        assert_ramp_up(listener.stiffness)
        assert listener.commands[0] == listener.stiffness[0][0]  # with the first command
        # deactivate: the ramp down (acknowledged before the answer), then silence
        assert listener.supervisor.transition("nao_bridge_node", "deactivate")
        assert listener.state() == "inactive"
        listener.spin(seconds=0.2, feed=False)
        heard = (len(listener.commands), len(listener.stiffness))
        assert_ramp_down(ramp_down_part(listener))
        listener.spin(seconds=1.0)  # references keep coming: nothing answers them
        assert (len(listener.commands), len(listener.stiffness)) == heard
        # cleanup: the topics go; configure and activate again start from nothing
        assert listener.supervisor.transition("nao_bridge_node", "cleanup")
        assert listener.state() == "unconfigured"
        assert listener.spin(lambda: listener.pub.get_subscription_count() == 0, WAIT_S, False)
        listener.supervisor.start()
        assert listener.state() == "active"
        before = len(listener.stiffness)
        assert listener.spin(lambda: any(s[1] >= 1.0 for s in listener.stiffness[before:]))
        assert_ramp_up(listener.stiffness[before:])
        # SIGINT on the active bridge: deactivated (the ramp down out) before the context goes
        commanded = len(listener.stiffness)
        assert bridge.interrupt() == 0, bridge.output()
        listener.spin(seconds=0.5, feed=False)
        after = [s for s in listener.stiffness[commanded:] if s[0] > max(listener.commands)]
        assert after and after[-1][1] == 0.0, (after, bridge.output())
        assert_ramp_down(after)
    finally:
        bridge.stop()
    output = bridge.output()
    assert "Traceback" not in output and "not published" not in output, output
    assert "deactivated (was active)" in output and "shut down (was inactive)" in output


def _supervisor(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "ismpc_ros.tools.supervisor", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_the_supervisor_starts_the_bridge_and_stops_it_on_sigint(tmp_path, listener):
    """lifecycle_supervisor: configure + activate; SIGINT: deactivate, cleanup, exit 0."""
    bridge = Bridge(tmp_path, "autostart:=false", f"stiffness_ramp_s:={RAMP_S}")
    supervisor = _supervisor("nao_bridge_node", "--timeout", str(START_S))
    try:
        listener.supervisor.timeout_s = START_S
        listener.supervisor.wait_for_services()
        assert listener.wait_for_state("active", START_S), bridge.output()
        assert listener.spin(listener.ramped_up), listener.stiffness[-3:]
        supervisor.send_signal(signal.SIGINT)
        _, err = supervisor.communicate(timeout=WAIT_S)
        assert supervisor.returncode == 0, err
        assert listener.state() == "unconfigured"
        listener.spin(seconds=0.2, feed=False)
        assert_ramp_down(ramp_down_part(listener))
        assert bridge.interrupt() == 0, bridge.output()
    finally:
        if supervisor.poll() is None:
            supervisor.kill()
            supervisor.communicate()
        bridge.stop()
    output = bridge.output()
    assert "Traceback" not in output and "Traceback" not in err, output + err
    assert "cleaned up (was inactive)" in output


def test_a_bad_parameter_fails_the_configure_naming_it(tmp_path, listener):
    """autostart false, stiffness 2: configure fails (the log names it), the node stays up."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState

    from ismpc_ros.tools.supervisor import TransitionError

    bridge = Bridge(tmp_path, "autostart:=false", "stiffness:=2.0")
    try:
        listener.supervisor.timeout_s = START_S
        listener.supervisor.wait_for_services()
        listener.supervisor.timeout_s = WAIT_S
        with pytest.raises(TransitionError, match="configure failed"):
            listener.supervisor.transition("nao_bridge_node", "configure")
        assert listener.state() == "unconfigured"
        # a transition the state does not have is refused, and the node lives on
        client = listener.node.create_client(ChangeState, "nao_bridge_node/change_state")
        assert listener.spin(client.service_is_ready, WAIT_S, feed=False)  # else: lost
        future = client.call_async(
            ChangeState.Request(transition=Transition(id=Transition.TRANSITION_ACTIVATE))
        )
        assert listener.spin(future.done, WAIT_S, feed=False)
        assert future.result().success is False
        assert listener.state() == "unconfigured"
        # the command line: one error line, exit code 1
        cli = _supervisor("nao_bridge_node", "--timeout", str(WAIT_S))
        _, err = cli.communicate(timeout=START_S)
        assert cli.returncode == 1, err
        errors = [line for line in err.splitlines() if line.startswith("error:")]
        assert errors == [
            "error: nao_bridge_node: configure failed (now unconfigured; the node's log says why)"
        ], err
        assert bridge.interrupt() == 0
    finally:
        bridge.stop()
    output = bridge.output()
    assert "parameter 'stiffness'" in output and "2.0" in output, output
    assert "Traceback" not in output, output


def test_autostart_with_a_bad_parameter_exits_2_with_one_line(domain):
    """autostart true (the default): an invalid parameter is one line and exit code 2."""
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "ismpc_ros.nodes.nao_bridge_node",
            "--ros-args",
            "--params-file",
            str(params_path("nao")),
            "-p",
            "stiffness:=2.0",
        ],
        capture_output=True,
        text=True,
        timeout=START_S,
    )
    assert done.returncode == 2
    lines = [line for line in (done.stdout + done.stderr).splitlines() if line.strip()]
    assert len(lines) == 1 and "parameter 'stiffness'" in lines[0] and "2.0" in lines[0], lines


def test_the_supervisor_without_its_nodes_is_one_error_and_exit_1(domain):
    cli = _supervisor("no_such_node", "--timeout", "1")
    _, err = cli.communicate(timeout=START_S)
    assert cli.returncode == 1
    assert [line for line in err.splitlines() if line.strip()] == [
        "error: no lifecycle services of no_such_node after 1 s (not started, not a managed "
        "node, or another name or domain)"
    ]


# --- the controllers ------------------------------------------------------------------------
class NodeProcess(Bridge):
    """A node process of the package (NAO params, the test's -p overrides), its log in a file."""

    def __init__(self, tmp_path: Path, name: str, *overrides: str) -> None:
        self.log_path = tmp_path / f"{name}_{time.monotonic_ns()}.log"
        self._log = open(self.log_path, "w")  # noqa: SIM115 - closed in stop()
        args = [a for o in overrides for a in ("-p", o)]
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                f"ismpc_ros.nodes.{name}",
                "--ros-args",
                "--params-file",
                str(params_path("nao")),
                *args,
            ],
            stdout=self._log,
            stderr=subprocess.STDOUT,
        )


class PlanDriver(DrivingNode):
    """The test's node around a footstep plan node: com_state of t_0, then IS-MPC's footsteps.

    Each candidate_timing of t_k is answered with the footsteps of t_k (x_f^1 = the plan's
    own j = 1), so the plan node runs cycle k+1: the chain, closed, for as long as it spins.
    """

    def __init__(self, domain: int) -> None:
        from nav_msgs.msg import Odometry
        from nav_msgs.msg import Path as PathMsg
        from std_msgs.msg import String

        from ismpc_ros.nodes.common import CYCLE_QOS
        from ismpc_ros.nodes.lifecycle import WALK_STATE_QOS

        super().__init__(domain, "lifecycle_plan_test", "footstep_plan_node")
        self.pub_state = self.node.create_publisher(Odometry, "com_state", CYCLE_QOS)
        self.pub_footsteps = self.node.create_publisher(PathMsg, "footsteps", CYCLE_QOS)
        #: candidate_timing as received (serialized), and walk_state's values, in order
        self.plans: list[bytes] = []
        self.walk_states: list[str] = []
        self.node.create_subscription(
            PathMsg, "candidate_timing", self.on_plan, CYCLE_QOS, raw=True
        )
        self.node.create_subscription(
            String, "walk_state", lambda m: self.walk_states.append(m.data), WALK_STATE_QOS
        )
        self.answer = True

    def on_plan(self, data: bytes) -> None:
        from msg_adapters.outputs import chosen_footsteps_to_cdr
        from msg_adapters.plans import cdr_to_plan
        from msg_adapters.stamps import serialized_stamp_ns

        self.plans.append(data)
        if self.answer:
            plan = cdr_to_plan(data)
            stamp = serialized_stamp_ns(data)
            chosen = plan.positions_in_world[2:3]
            self.pub_footsteps.publish(chosen_footsteps_to_cdr(plan, chosen, stamp))

    def publish_first_state(self) -> None:
        from msg_adapters.state import com_state_to_cdr

        self.pub_state.publish(com_state_to_cdr(np.zeros(2), np.zeros(2), 0.245, 0))

    def stamps(self) -> list[int]:
        from msg_adapters.stamps import serialized_stamp_ns

        return [serialized_stamp_ns(data) for data in self.plans]


@pytest.fixture
def driver(domain):
    node = PlanDriver(domain)
    try:
        yield node
    finally:
        node.close()


def test_the_plan_node_is_silent_until_active_and_the_supervisors_stop_lands_it(tmp_path, driver):
    """autostart false: nothing while Inactive; Active, it walks; the supervisor's stop.

    The stop: walk_stop, the cycles go on until walk_state says standing (the plan at rest),
    then the deactivate and the cleanup.
    """
    from msg_adapters.plans import cdr_to_plan
    from msg_adapters.stamps import serialized_stamp_ns

    plan_node = NodeProcess(
        tmp_path, "footstep_plan_node", "autostart:=false", "wait_for_adapted_timing:=false"
    )
    supervisor = driver.supervisor
    try:
        supervisor.timeout_s = START_S
        supervisor.wait_for_services()
        supervisor.timeout_s = WAIT_S
        assert supervisor.state("footstep_plan_node") == "unconfigured"
        assert supervisor.transition("footstep_plan_node", "configure")
        # inactive: subscribed, but a com_state of t_0 starts nothing and nothing is said
        assert driver.spin(lambda: driver.pub_state.get_subscription_count() > 0, START_S)
        driver.publish_first_state()
        driver.spin(seconds=1.0)
        assert driver.plans == [] and driver.walk_states == [], plan_node.output()
        # active: ready, then cycle 0 on the next com_state of t_0, and walking from there
        assert supervisor.transition("footstep_plan_node", "activate")
        assert driver.spin(lambda: driver.walk_states[-1:] == ["ready"]), driver.walk_states
        driver.publish_first_state()
        assert driver.spin(lambda: len(driver.plans) >= 30), plan_node.output()
        assert driver.walk_states == ["ready", "walking"]
        # the supervisor's stop: walk_stop, the walk lands and stands, then deactivate, cleanup
        supervisor.stop()
        assert supervisor.state("footstep_plan_node") == "unconfigured"
        assert driver.walk_states[-3:] == ["walking", "stopping", "standing"], driver.walk_states
        stamps = driver.stamps()
        delta = stamps[1] - stamps[0]
        assert stamps == [k * delta for k in range(len(stamps))]  # no cycle missed or doubled
        last = cdr_to_plan(driver.plans[-1])
        assert last.sides[0] == last.sides[1]  # the standing footstep supports: at rest
        # the plan at rest was there before the deactivate: the walk stood on its own cycles
        standing = [serialized_stamp_ns(d) for d in driver.plans if _at_rest(cdr_to_plan(d))]
        assert standing and standing[0] < stamps[-1]
        heard = len(driver.plans)
        driver.spin(seconds=0.5)
        assert len(driver.plans) == heard  # cleaned up: silent
        assert plan_node.interrupt() == 0
    finally:
        plan_node.stop()
    output = plan_node.output()
    assert "Traceback" not in output, output
    assert "standing at" in output and "deactivated (was active)" in output, output
    assert "cleaned up (was inactive)" in output, output


def _at_rest(plan) -> bool:
    return bool(plan.sides[0] == plan.sides[1])


@pytest.mark.parametrize(
    "node, parameter",
    [("footstep_plan_node", "watchdog_periods:=0.5"), ("gait_generator_node", "markers_every:=0")],
)
def test_a_controller_with_autostart_and_a_bad_parameter_exits_2_with_one_line(
    domain, node, parameter
):
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            f"ismpc_ros.nodes.{node}",
            "--ros-args",
            "--params-file",
            str(params_path("nao")),
            "-p",
            parameter,
        ],
        capture_output=True,
        text=True,
        timeout=START_S,
    )
    assert done.returncode == 2
    lines = [line for line in (done.stdout + done.stderr).splitlines() if line.strip()]
    name = parameter.split(":=")[0]
    assert len(lines) == 1 and f"parameter '{name}'" in lines[0], lines


def test_the_state_estimator_does_not_start_the_walk_before_it_is_active(domain):
    """autostart false, configured on the wall clock: its timer and its sensors do nothing."""
    from sensor_msgs.msg import JointState

    from ismpc_ros.nodes.lifecycle import SUCCESS
    from ismpc_ros.nodes.state_estimator_node import StateEstimatorNode
    from msg_adapters.stamps import ns_to_time

    rclpy.init(
        domain_id=domain,
        args=[
            "test",
            "--ros-args",
            "--params-file",
            str(params_path("nao")),
            "-p",
            "autostart:=false",
            "-p",
            "min_subscribers:=0",
        ],
    )
    try:
        node = StateEstimatorNode()
        try:
            assert node.lifecycle_state == "unconfigured" and not list(node.timers)
            assert node.trigger_configure() == SUCCESS
            sent = []
            for pub in node.publishers:
                pub.publish = lambda msg, topic=pub.topic_name: sent.append((topic, msg))
            packet = JointState()
            packet.header.stamp = ns_to_time(time.time_ns())
            joint_states = [s for s in node.subscriptions if s.topic_name == "/joint_states"]
            for _ in range(30):  # ticks and packets while Inactive: ignored
                joint_states[0].callback(packet)
                for timer in node.timers:
                    timer.callback()
            assert node.timer_clocked and node.origin_ns is None and node.next_ns == 0
            assert node.packets == {} and sent == []
            assert node.trigger_activate() == SUCCESS
            joint_states[0].callback(packet)  # Active: the packet's part is taken
            assert list(node.packets) == [time_to_ns(packet.header.stamp)]
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_the_supervisor_stops_the_walk_when_the_plan_node_is_managed():
    from ismpc_ros.tools.supervisor import DEFAULT_STOP_TIMEOUT_S, beside, parse_args

    options = parse_args(["nao_bridge_node", "footstep_plan_node"])
    assert options.stop_walk is None and options.stop_timeout == DEFAULT_STOP_TIMEOUT_S
    assert parse_args(["a", "--no-stop-walk", "--stop-timeout", "3"]).stop_walk is False
    with pytest.raises(SystemExit):
        parse_args(["a", "--stop-timeout", "0"])
    assert beside("/robot/footstep_plan_node", "walk_stop") == "/robot/walk_stop"
    assert beside("footstep_plan_node", "walk_state") == "walk_state"


class DroppingClient:
    """A get_state client whose first `drops` requests are never answered (a lost reply)."""

    srv_name = "/fake/get_state"

    def __init__(self, drops: int) -> None:
        from rclpy.task import Future

        self.future_type = Future
        self.drops = drops
        self.requests = 0
        self.removed = 0

    def service_is_ready(self) -> bool:
        return True

    def call_async(self, request):
        from lifecycle_msgs.msg import State
        from lifecycle_msgs.srv import GetState

        self.requests += 1
        future = self.future_type()
        if self.requests > self.drops:
            future.set_result(GetState.Response(current_state=State(label="inactive")))
        return future

    def remove_pending_request(self, future) -> None:
        self.removed += 1


class IdleExecutor:
    """spin_once that only lets the (monotonic) time pass."""

    def spin_once(self, timeout_sec: float) -> None:
        time.sleep(min(timeout_sec, 0.01))


@pytest.mark.parametrize("drops", [0, 1, 3])
def test_a_state_query_whose_reply_is_lost_is_asked_again(drops, monkeypatch):
    # Fast DDS can take a first request before the client's reply reader is matched and drop
    # the reply: get_state (which changes nothing) is asked again, a transition never is
    from ismpc_ros.tools import supervisor as module

    monkeypatch.setattr(module, "GET_STATE_RESEND_S", 0.02)
    supervisor = module.Supervisor.__new__(module.Supervisor)
    supervisor.timeout_s, supervisor.executor, supervisor.resent = 5.0, IdleExecutor(), 0
    client = DroppingClient(drops)
    supervisor._get = {"plan": client}
    assert supervisor.state("plan") == "inactive"
    assert client.requests == drops + 1 and supervisor.resent == drops == client.removed
    # a request never answered still ends at the timeout, naming it
    supervisor.timeout_s = 0.1
    supervisor._get = {"plan": DroppingClient(10**6)}
    with pytest.raises(module.TransitionError, match="plan: no answer to get_state within 0.1 s"):
        supervisor.state("plan")

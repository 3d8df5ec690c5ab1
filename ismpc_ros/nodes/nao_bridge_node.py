"""nao_bridge_node: the gait generator's CoM and sole references to NAO joint commands.

Subscribes ``reference`` (trajectory_msgs/MultiDOFJointTrajectory of the gait generator: CoM,
ZMP and soles at t_k and t_{k+1}, the soles' rotations their yaws, ReferenceSample.sole_yaws_rad,
which gait_reference_of hands to the bridge: a turning walk's soles are commanded yawed, a
straight walk's exactly as before); on the command grid t = n / ``command_rate_hz`` (default 83
Hz, LoLA's 12 ms cycle) it interpolates the references, solves the leg IK with Pinocchio
(``urdf_path``: the package's own NAO model by default, or the robot's description), enforces
the joint position and velocity limits, and publishes ``joint_commands`` (sensor_msgs/JointState
with the Aldebaran joint names, both HipYawPitch equal) and, with each command, its stiffness
on ``joint_stiffnesses`` (sensor_msgs/JointState, the same stamp and names, ``effort`` = the
motors' stiffness in [0, 1] per joint name, no positions: standard messages, for a simulated
body or any driver). When ``nao_lola_command_msgs`` is
importable it also publishes ``effectors/joint_positions`` and ``effectors/joint_stiffnesses``
in nao_lola's index order (one HipYawPitch), the stiffness ramped up over
``stiffness_ramp_s`` at start and down when the walk stops or falls (a gait generator failure
or a plant that fell, from ``/diagnostics``). Measured ``joint_states`` (nao_lola or
naoqi_driver) are read when present: the tracking error is reported in ``/diagnostics``, with
the IK cost, residuals, unreachable targets and the limits that bound.

When the references stop coming (the gait generator died, or sim time stopped with it), a
steady-clock watchdog reports it within ``watchdog_periods`` gait periods (ERROR), the bridge
holds the last command (resent every command period, on the steady clock) and, after
``stall_hold_s``, ramps the stiffness down over ``stiffness_ramp_s``: a safe stop, final.
No command leaves the node unless every angle is finite.

On a position-servoed body (``nao_sim_node``) two options condition the references before they
are sampled (robots/nao/bridge.py, BridgeSettings): ``continuous_reference`` starts the CoM
reference of each cycle where the previous one ended, and ``com_correction_gain`` adds an
integral correction of the CoM target (the servos' steady sag and lag). Both are off by
default: a real robot's lag must be measured before it is corrected.

Commands are timed by the node's clock (sim time under the LIP plant): each timer tick sends
every grid instant that has come and whose reference has arrived, so a clock that jumps one
control period at a time still gets every 12 ms command, stamped with its own instant. Each
``/clock`` message flushes too, at the time it carries: a lock-step body that stops at every
command instant gets its command without waiting for a timer.

Paced (a robot, or the body paced on either clock; not lock-step, ``send_ahead``) the robot's
``joint_states`` pace the commands: LoLA sends a packet every 12 ms and applies the latest
command it holds at its next cycle, so each packet is answered with one command, stamped as
the packet and holding the targets of one command period later (``NaoBridge.command_at``,
off the grid: the PC's grid and the robot's cycle drift apart); references then wait for the
next packet, but for the first (a body that waits for its first command sends no packet). The
timer is the fallback while no packet has come for ``JOINT_STATES_PACE_S``.

A reference stamped more than ``max_reference_clock_offset_s`` (default 60 s: a lock-step walk
on a loaded machine can leave the bridge seconds of sim time behind, while another clock is
years away) from the node's
clock is refused (ERROR, one log line naming both): it comes from another clock (sim time
against the wall clock, or the reverse; under sim time before the first ``/clock`` the node
reads 0, near which sim stamps are). Its instants would otherwise be 1e17 grid periods apart
from the clock's; the core also jumps over instants far behind (BridgeSettings
catch_up_periods).

A managed (lifecycle) node (nodes/lifecycle.py, doc/lifecycle.md): configure reads and
validates the parameters, loads the model and warms the IK up; activate starts commanding, the
stiffness ramped up over ``stiffness_ramp_s`` from the first command; deactivate ramps it down
(published) and then sends nothing. With ``autostart`` (the default) the node configures and
activates itself at start; with ``autostart:=false`` it waits, Unconfigured, for a supervisor
(``lifecycle_supervisor``). SIGINT and SIGTERM end the spin only, then the node is deactivated
and shut down: the stiffness ramp down is published (on ``joint_stiffnesses``, and nao_lola's
effectors) before rclpy's context is shut down.

``send_ahead`` (off by default, on for the lock-step simulated body): each reference's
commands, of every grid instant in [t_k, t_{k+1}), are sent as soon as the reference has
come, each stamped with its instant. The commands depend on the reference only, so they are
the same commands; a simulator that applies each at its stamp then waits for the controller
once per control period instead of at every 12 ms instant. A robot applies a command when it
arrives (LoLA), so there it must stay off.
"""

from __future__ import annotations

import math
import time
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ismpc_ros.core.errors import IsmpcError
from ismpc_ros.robots.nao.bridge import (
    DEFAULT_COMMAND_RATE_HZ,
    BridgeSettings,
    JointCommand,
    NaoBridge,
    StiffnessRamp,
    gait_reference,
    gait_reference_of,
)
from ismpc_ros.robots.nao.ik import DEFAULT_COM_HEIGHT_OFFSET_M, NaoLegIk
from ismpc_ros.robots.nao.joints import (
    JOINT_STATE_NAMES,
    nao_lola_command,
)
from ismpc_ros.robots.nao.model import load_node_model
from msg_adapters.joints import command_to_joint_state, joint_state_to_angles
from msg_adapters.references import cdr_to_reference
from msg_adapters.sensors import stiffness_to_joint_state
from msg_adapters.stamps import time_to_ns

from .common import (
    CYCLE_QOS,
    NodeConfigError,
    check_unknown_parameters,
    declare_float_parameter,
    declare_parameter,
    declare_realtime_priority,
    declare_robot_config,
    declare_watchdog_periods,
)
from .health import ERROR, OK, WARN, NodeHealth
from .lifecycle import SUCCESS, ManagedNode, run_managed

try:  # nao_lola's command messages, on the robot PC only
    from nao_lola_command_msgs.msg import JointPositions, JointStiffnesses
except ImportError:  # pragma: no cover - depends on the installation
    JointPositions = JointStiffnesses = None


#: LoLA's cycle [s]: the stiffness ramp-down at stop is sent at this rate
LOLA_CYCLE_S = 0.012
#: on the wall clock, joint_states pace the commands while a packet came within this [s] (4
#: LoLA cycles); then the command timer takes over
JOINT_STATES_PACE_S = 4 * LOLA_CYCLE_S
#: how long the stop waits for the ramp down to be acknowledged by its subscribers [s]
RAMP_DOWN_ACK_S = 0.5


class NaoBridgeNode(ManagedNode):
    """CoM and feet in, NAO joint angles out; a managed (lifecycle) node.

    configure: the parameters read and validated, the model loaded, the IK built and warmed up
    (one throwaway command), the topics and timers made. activate: references are taken and
    commanded, the stiffness ramping up from 0 over ``stiffness_ramp_s`` from the first
    command. deactivate: the stiffness ramps down (published), then no command leaves. With
    ``autostart`` (the default) the constructor configures and activates.
    """

    def __init__(self) -> None:
        super().__init__("nao_bridge_node")
        self.autostart_now()

    # --- lifecycle ------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Parameters, model, IK (warmed up), topics and timers; no command yet.

        Raises:
            NodeConfigError: an invalid parameter, after logging which and why (the configure
                fails; at start-up with autostart, exit code 2).

        """
        check_unknown_parameters(self)
        self.config = declare_robot_config(self)
        self.realtime_priority = declare_realtime_priority(self)
        declare = declare_float_parameter
        rate = declare(
            self,
            "command_rate_hz",
            DEFAULT_COMMAND_RATE_HZ,
            1.0,
            1000.0,
            "joint commands per second (LoLA: 83 Hz)",
        )
        offset = declare(
            self,
            "com_height_offset_m",
            DEFAULT_COM_HEIGHT_OFFSET_M,
            -0.1,
            0.1,
            "added to the reference CoM height for the whole-body model [m]",
        )
        stiffness = declare(self, "stiffness", 1.0, 0.0, 1.0, "motor stiffness once ramped up")
        ramp = declare(
            self,
            "stiffness_ramp_s",
            1.0,
            0.0,
            60.0,
            "stiffness ramp duration, up at activation and down at deactivation or a stop [s]",
        )
        urdf = str(
            declare_parameter(
                self, "urdf_path", "", "URDF of the robot ('' = the package's NAO V5 model)"
            )
        )
        self.watchdog_periods = declare_watchdog_periods(self, "a reference", unit="gait")
        self.stall_hold_s = declare(
            self,
            "stall_hold_s",
            0.5,
            0.0,
            60.0,
            "how long the last command is held on a stall before the stiffness ramps down [s]",
        )
        continuous = bool(
            declare_parameter(
                self,
                "continuous_reference",
                False,
                "start each cycle's CoM reference where the previous one ended",
            )
        )
        correction = declare(
            self,
            "com_correction_gain",
            0.0,
            0.0,
            10.0,
            "integral CoM target correction per cycle, fraction of (prediction - estimate)",
        )
        self.max_clock_offset_s = declare(
            self,
            "max_reference_clock_offset_s",
            60.0,
            0.01,
            1e6,
            "a reference stamped further than this from the node's clock is refused: it is "
            "from another clock (sim time against the wall clock, or the reverse) [s]",
        )
        extrapolate = declare(
            self,
            "extrapolate_s",
            0.0,
            0.0,
            1.0,
            "command an instant past the latest reference, by at most this long, from that "
            "reference carried on at its velocity instead of waiting (the wall clock) [s]",
        )
        self.send_ahead = bool(
            declare_parameter(
                self,
                "send_ahead",
                False,
                "send each reference's commands when it comes, stamped at their instants (a "
                "simulator that applies commands at their stamps; never on a robot)",
            )
        )
        try:
            self.settings = BridgeSettings(
                command_rate_hz=rate,
                com_height_offset_m=offset,
                stiffness=stiffness,
                stiffness_ramp_s=ramp,
                continuous_reference=continuous,
                com_correction_gain=correction,
                extrapolate_s=extrapolate,
            )
            model = load_node_model(urdf)
        except IsmpcError as exc:
            self.get_logger().fatal(f"invalid parameters: {exc}")
            raise NodeConfigError(2) from None
        self.ik = NaoLegIk(model)
        self.warm_up()
        self.reset_run()
        self.pub_commands = self.create_lifecycle_publisher(
            JointState, "joint_commands", CYCLE_QOS
        )
        self.pub_stiffness = self.create_lifecycle_publisher(
            JointState, "joint_stiffnesses", CYCLE_QOS
        )
        self.health = NodeHealth(self, self.config.sampling_time_s)
        self.pub_lola_positions = self.pub_lola_stiffness = None
        if JointPositions is not None:
            self.pub_lola_positions = self.create_lifecycle_publisher(
                JointPositions, "effectors/joint_positions", 10
            )
            self.pub_lola_stiffness = self.create_lifecycle_publisher(
                JointStiffnesses, "effectors/joint_stiffnesses", 10
            )
        guard = self.health.guard
        self.create_subscription(
            MultiDOFJointTrajectory, "reference", guard(self.on_reference), CYCLE_QOS, raw=True
        )
        self.create_subscription(JointState, "joint_states", guard(self.on_joint_states), 10)
        self.create_subscription(DiagnosticArray, "/diagnostics", guard(self.on_diagnostics), 10)
        self.create_subscription(ClockMsg, "/clock", guard(self.on_clock), CYCLE_QOS)
        self.create_timer(1.0 / rate, guard(self.on_timer))
        self.health.watch(("reference",), self.watchdog_periods, on_stall=self.on_stall)
        self.create_timer(
            1.0 / rate, guard(self.hold_tick), clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.get_logger().info(
            f"NAO model {model.source} ({model.total_mass_kg:.3f} kg), "
            f"commands at {rate:g} Hz" + ("" if JointPositions is None else ", nao_lola topics on")
        )
        return super().on_configure(state)

    def warm_up(self) -> None:
        """One throwaway command (IK solve, limits, messages) on a standing reference.

        The first solve builds Pinocchio's and numpy's caches; made here, it does not delay
        the first real command. The IK's warm start is then forgotten.
        """
        half = 0.5 * self.config.foot_separation_m
        standing = np.array(
            [
                [0.0, 0.0, self.config.com_height_m],
                [0.0, 0.0, 0.0],
                [0.0, half, 0.0],
                [0.0, -half, 0.0],
            ]
        )
        zeros = np.zeros((4, 3))
        delta_ns = int(round(self.config.sampling_time_s * 1e9))
        scratch = NaoBridge(self.settings, self.ik)
        scratch.add_reference(gait_reference(0, delta_ns, standing, zeros, standing, zeros), 0.0)
        for command in scratch.iter_due_commands(0, 0.0):
            command_to_joint_state(command.t_ns, command.positions, command.velocities)
            stiffness_to_joint_state(command.t_ns, dict.fromkeys(JOINT_STATE_NAMES, 0.0))
            nao_lola_command(command.positions)
        self.ik.reset()

    def reset_run(self) -> None:
        """A fresh command grid, stiffness ramp (at 0) and stop state: a walk from nothing."""
        self.ik.reset()
        self.bridge = NaoBridge(self.settings, self.ik)
        self.ramp = StiffnessRamp(self.settings.stiffness, self.settings.stiffness_ramp_s)
        #: the ramp down of a stall, on the steady clock (sim time may stand still)
        self.stall_ramp: StiffnessRamp | None = None
        self.stalled_since_s: float | None = None
        self.stall_holds = 0
        self.refused_commands = 0
        self.fallen = ""
        self.measured: dict[str, float] = {}
        self.bad_references = 0
        #: references refused for their stamp (another clock), and the last one's stamp [s]
        self.other_clock_references = 0
        self.other_clock_stamp_s = 0.0
        #: due commands solved but not sent: a joint_states packet gets the latest only
        #: when the last joint_states packet came (steady clock) [s]
        self.joint_states_s = -math.inf
        self.reported_limited = self.reported_unreachable = self.reported_skipped = 0
        self.reported_jumped = self.reported_other_clock = 0
        self.last_diag_s = -math.inf
        self.last_clock_ns = -1
        #: the commands sent last, by stamp: a lock-step body offering an instant anew gets its
        #: command again (with send_ahead the last one sent is a later instant's)
        self.recent: deque[JointCommand] = deque(maxlen=16)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Take references and command them; the stiffness ramps up from the first command."""
        result = super().on_activate(state)  # the publishers first
        if result == SUCCESS:
            self.reset_run()
            self.get_logger().info(
                "active: commanding from the first reference, the stiffness ramping up over "
                f"{self.settings.stiffness_ramp_s:g} s"
            )
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Ramp the stiffness down (published, the publishers still on), then command nothing.

        A ramp down that could not be published is logged and is an ERROR.
        """
        try:
            self.ramp_down()
        except Exception as exc:  # noqa: BLE001 - say the ramp did not go out
            self.get_logger().error(f"the stiffness ramp down was not published: {exc}")
            return TransitionCallbackReturn.ERROR
        finally:
            self.stalled_since_s = None
            watchdog = self.health.watchdog
            if watchdog is not None:  # no stall while nothing is expected
                watchdog.armed = False
                watchdog.stalled.clear()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Forget the model and the walk (the topics and timers go with the configure)."""
        jump = getattr(self.health, "_jump_handle", None)
        if jump is not None:  # NodeHealth's clock-jump callback, registered with the clock
            jump.unregister()
        return super().on_cleanup(state)

    # --- inputs ---------------------------------------------------------------------------------
    def on_reference(self, msg: bytes) -> None:
        """A gait reference: kept for the commands of [t_k, t_{k+1}], unless of another clock."""
        if not self.active:
            return
        try:
            reference = gait_reference_of(cdr_to_reference(msg))
        except IsmpcError as exc:
            self.bad_references += 1
            self.health.reject(self.health.now_s(), "reference", exc)
            return
        if self.from_another_clock(reference.t_ns):
            return
        self.bridge.add_reference(reference)
        self.health.arrived("reference")
        self.health.watchdog.arm()
        if self.stall_ramp is None:
            self.stalled_since_s = None  # back before the stiffness went down
        if not self.fallen:
            self.ramp.start()
        now_ns = self.get_clock().now().nanoseconds
        if self.send_ahead:  # every instant this reference covers
            now_ns = max(now_ns, self.bridge.latest_reference_end_ns - 1)
        elif self.paced_by_joint_states() and self.recent:
            return  # the next packet sends the next command (the first goes at once: a body
            # that waits for its first command sends no packet before it)
        self.flush(now_ns)

    def from_another_clock(self, stamp_ns: int) -> bool:
        """True (after an ERROR naming the stamp and the clock) when the stamp is not ours.

        A stamp further than max_reference_clock_offset_s from the node's clock is from
        another clock: sim time (seconds since 0) read on the wall clock, or the reverse.
        Under sim time before the first /clock the node's clock reads 0, and so do sim stamps
        at the start: they are consistent with it.
        """
        clock = self.get_clock()
        now_ns = clock.now().nanoseconds
        offset_s = (stamp_ns - now_ns) * 1e-9
        if abs(offset_s) <= self.max_clock_offset_s:
            return False
        self.other_clock_references += 1
        self.other_clock_stamp_s = stamp_ns * 1e-9
        self.health.rejected += 1
        if not clock.ros_time_is_active:
            name = "the wall clock (use_sim_time false)"
        elif now_ns == 0:
            name = "sim time (use_sim_time true, no /clock yet)"
        else:
            name = "sim time (use_sim_time true)"
        self.health.error(
            now_ns * 1e-9,
            f"reference stamped {stamp_ns * 1e-9:.3f} s refused: the node's clock is {name} at "
            f"{now_ns * 1e-9:.3f} s, {offset_s:+.3f} s away (more than "
            f"max_reference_clock_offset_s = {self.max_clock_offset_s:g} s): another clock",
            {
                "fault": "reference_clock",
                "rejected_topic": "reference",
                "other_clock_references": self.other_clock_references,
                "reference_stamp_s": f"{stamp_ns * 1e-9:.6f}",
                "clock_s": f"{now_ns * 1e-9:.6f}",
            },
            key="reference_clock",
        )
        return True

    def on_clock(self, msg: ClockMsg) -> None:
        """Sim time advanced: send what is due at the time it carries.

        The same time again (a lock-step body offering its instant anew: our command may have
        been lost) sends the last command again when it is that instant's.
        """
        if not self.active:
            return
        t_ns = time_to_ns(msg.clock)
        if t_ns == self.last_clock_ns:
            # a snapshot: publishing appends to recent a command that is not its last
            for command in [c for c in self.recent if c.t_ns == t_ns]:
                self.publish_command(command)
        self.last_clock_ns = t_ns
        if self.paced_by_joint_states() and self.recent:
            return  # the packets pace the commands
        self.flush(max(t_ns, self.get_clock().now().nanoseconds))

    def on_joint_states(self, msg: JointState) -> None:
        """Measured joint angles (nao_lola or naoqi_driver): a robot's packet, answered.

        One command per packet, stamped as the packet and holding the targets of one command
        period later, when the robot applies it (LoLA takes a command at its next 12 ms
        cycle): the commands follow the packets' own rhythm, jitter included, so that none is
        skipped or given twice (the grid of the bridge's clock and the robot's cycle drift
        apart). In a stall, the hold; a packet that cannot be read still paces.
        """
        if not self.active:
            return
        self.joint_states_s = time.monotonic()
        try:
            self.measured = joint_state_to_angles(msg)
        except IsmpcError as exc:
            self.health.reject(self.health.now_s(), "joint_states", exc)
        if self.stalled_since_s is not None:
            if self.paced_by_joint_states():
                self.hold()
            return
        if self.send_ahead:
            return  # lock-step: the references send every instant's command
        stamp_ns = time_to_ns(msg.header.stamp)
        if stamp_ns <= 0 or (self.recent and stamp_ns <= self.recent[-1].t_ns):
            stamp_ns = max(self.get_clock().now().nanoseconds, 1)
        command = self.bridge.command_at(stamp_ns + self.bridge.period_ns, stamp_ns)
        if command is None:
            return
        self.publish_command(command)
        t_s = stamp_ns * 1e-9
        if t_s - self.last_diag_s >= 1.0:
            self.last_diag_s = t_s
            self.publish_diagnostics(t_s)

    def paced_by_joint_states(self) -> bool:
        """True while joint_states packets come, unless lock-step (they pace the commands)."""
        return (
            not self.send_ahead and time.monotonic() - self.joint_states_s <= JOINT_STATES_PACE_S
        )

    def on_timer(self) -> None:
        """The command timer: every due command, unless joint_states packets pace them."""
        if self.active and not self.paced_by_joint_states():
            self.flush()

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        """A fall (the plant fell, or IS-MPC failed) ramps the stiffness down."""
        if not self.active:
            return
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            fell = values.get("fell", "no") not in ("no", "")
            failed = values.get("fault") == "ismpc_infeasible"
            if (fell or failed) and not self.fallen:
                self.fallen = status.message or "fall"
                self.ramp.stop()
                self.get_logger().warn(f"{status.name}: {self.fallen}; stiffness ramps down")

    def on_stall(self, name: str, age_s: float) -> None:
        """The references stopped: hold the last command from now on (see hold_tick)."""
        if not self.active:
            return
        self.stalled_since_s = time.monotonic() - age_s

    def hold_tick(self) -> None:
        """Steady-clock tick: while the references are stalled, hold (see hold).

        Paced by joint_states, the hold goes out with each packet instead.
        """
        if self.active and self.stalled_since_s is not None and not self.paced_by_joint_states():
            self.hold()

    def hold(self) -> None:
        """Send the last command again in a stall; after stall_hold_s, ramp the stiffness down."""
        last = self.bridge.last_command
        now = time.monotonic()
        if self.stall_ramp is None and now - self.stalled_since_s >= self.stall_hold_s:
            level = self.ramp.level
            self.stall_ramp = StiffnessRamp(max(level, 1e-9), self.ramp.ramp_s)
            self.stall_ramp.level = level
            self.stall_ramp.at(now)
            self.stall_ramp.stop()
            self.fallen = self.fallen or "references stalled"
            self.ramp.stop()
            self.health.error(
                self.health.now_s(),
                "references stalled: stiffness ramps down",
                {"fault": "stall_ramp_down"},
            )
        stiffness = self.stall_ramp.at(now) if self.stall_ramp is not None else None
        if last is not None:
            self.stall_holds += 1
            stamp = max(self.get_clock().now().nanoseconds, last.t_ns + self.bridge.period_ns)
            self.publish_command(self.bridge.hold_last(stamp), stiffness)
        if self.stall_holds % 40 == 1:
            self.publish_diagnostics(self.health.now_s())

    # --- outputs --------------------------------------------------------------------------------
    def flush(self, now_ns: int | None = None) -> None:
        """Publish every due command (in order), the nao_lola effectors and diagnostics."""
        if now_ns is None:
            now_ns = self.get_clock().now().nanoseconds
        last = None
        for command in self.bridge.iter_due_commands(now_ns):  # each sent as soon as solved
            self.publish_command(command)
            last = command
        if last is None:
            return
        # every second of commands, and at once when a limit bound or a target was unreachable
        t_s = last.t_ns * 1e-9
        stats = self.bridge.stats
        changed = (
            stats.limited_commands != self.reported_limited
            or stats.unreachable != self.reported_unreachable
            or stats.skipped_instants != self.reported_skipped
            or stats.jumped_instants != self.reported_jumped
            or self.other_clock_references != self.reported_other_clock
        )
        if changed or t_s - self.last_diag_s >= 1.0:
            self.last_diag_s = t_s
            self.publish_diagnostics(t_s)

    def publish_command(self, command: JointCommand, stiffness: float | None = None) -> None:
        """joint_commands, and nao_lola's effectors when available (finite angles only)."""
        if not all(math.isfinite(v) for v in command.positions.values()) or not all(
            math.isfinite(v) for v in command.velocities.values()
        ):
            self.refused_commands += 1
            self.health.error(
                command.t_ns * 1e-9,
                "a joint command with non-finite angles was refused",
                {"fault": "command_refused"},
                key="nonfinite",
            )
            return
        self.pub_commands.publish(
            command_to_joint_state(command.t_ns, command.positions, command.velocities)
        )
        level = self.ramp.at(command.t_ns * 1e-9) if stiffness is None else stiffness
        self.pub_stiffness.publish(
            stiffness_to_joint_state(command.t_ns, dict.fromkeys(JOINT_STATE_NAMES, level))
        )
        if self.pub_lola_positions is not None:
            indexes, positions = nao_lola_command(command.positions)
            self.pub_lola_positions.publish(JointPositions(indexes=indexes, positions=positions))
            self.pub_lola_stiffness.publish(
                JointStiffnesses(indexes=indexes, stiffnesses=[level] * len(indexes))
            )
        if all(sent is not command for sent in self.recent):  # a resend is not new
            self.recent.append(command)

    def publish_diagnostics(self, t_s: float) -> None:
        """IK cost and residuals, unreachable targets, limits, stiffness, tracking."""
        values = self.bridge.stats.summary()
        stiffness = (
            self.stall_ramp.at(time.monotonic())
            if self.stall_ramp is not None
            else self.ramp.at(t_s)
        )
        values.update(
            {
                "stiffness": round(stiffness, 4),
                "bad_references": self.bad_references,
                "stall_holds": self.stall_holds,
                "refused_commands": self.refused_commands,
                "other_clock_references": self.other_clock_references,
                "command_pacing": self.pacing(),
                "fall": self.fallen or "no",
                "nao_lola": "on" if self.pub_lola_positions is not None else "off",
            }
        )
        last = self.bridge.last_command
        if self.measured and last is not None:
            values["tracking_error_rad"] = round(
                max(
                    (
                        abs(last.positions[n] - v)
                        for n, v in self.measured.items()
                        if n in last.positions
                    ),
                    default=0.0,
                ),
                5,
            )
        stats = self.bridge.stats
        newly_limited = stats.limited_commands - self.reported_limited
        newly_unreachable = stats.unreachable - self.reported_unreachable
        newly_skipped = stats.skipped_instants - self.reported_skipped
        newly_jumped = stats.jumped_instants - self.reported_jumped
        newly_other_clock = self.other_clock_references - self.reported_other_clock
        self.reported_skipped = stats.skipped_instants
        self.reported_jumped = stats.jumped_instants
        self.reported_other_clock = self.other_clock_references
        self.reported_limited, self.reported_unreachable = (
            stats.limited_commands,
            stats.unreachable,
        )
        if self.fallen or self.stalled_since_s is not None or newly_other_clock:
            level = ERROR
        elif newly_unreachable or newly_limited or newly_skipped or newly_jumped:
            level = WARN
        else:
            level = OK
        if self.stalled_since_s is not None and not self.fallen:
            message = "references stalled: holding the last command"
        elif self.fallen:
            message = f"fall ({self.fallen}): stiffness down"
        elif newly_other_clock:
            message = (
                f"{newly_other_clock} references from another clock refused (the last stamped "
                f"{self.other_clock_stamp_s:.3f} s, the clock at {t_s:.3f} s)"
            )
        elif newly_skipped:
            message = f"{newly_skipped} command instants skipped: their references were dropped"
        elif newly_jumped:
            message = (
                f"{newly_jumped} command instants jumped over: none had a reference and the "
                "clock was far ahead of them"
            )
        elif newly_unreachable:
            message = f"{newly_unreachable} unreachable targets clamped ({stats.last_reason})"
        elif newly_limited:
            message = (
                f"joint limits bound in {newly_limited} commands "
                f"({values.get('limited_joints', '')})"
            )
        else:
            message = "ok"
        self.health.publish(t_s, level, message, values)

    def pacing(self) -> str:
        """What times the commands now: joint_states packets, /clock (sim time) or the timer."""
        if self.paced_by_joint_states():
            return "joint_states"
        return "clock" if self.get_clock().ros_time_is_active else "timer"

    def ramp_down(self) -> None:
        """On deactivate: bring the stiffness to zero over the ramp, in LoLA cycles.

        On joint_stiffnesses (each stamped a command period after the one before, at least
        the node's clock) and nao_lola's effectors when on, then waited for until its
        subscribers have it (at most RAMP_DOWN_ACK_S): the context must still be up.
        Nothing is sent before the first command (the stiffness never went up).
        """
        last = self.bridge.last_command
        if last is None:
            return
        if self.stall_ramp is not None:
            start = self.stall_ramp.at(time.monotonic())
        else:
            start = self.ramp.level
        maximum = self.ramp.maximum
        seconds = self.ramp.ramp_s * start / maximum if maximum > 0.0 else 0.0
        cycles = max(1, math.ceil(seconds / LOLA_CYCLE_S))
        indexes, _ = nao_lola_command(last.positions)
        stamp = last.t_ns
        for i in range(1, cycles + 1):
            level = start * (1.0 - i / cycles)
            stamp = max(self.get_clock().now().nanoseconds, stamp + self.bridge.period_ns)
            self.pub_stiffness.publish(
                stiffness_to_joint_state(stamp, dict.fromkeys(JOINT_STATE_NAMES, level))
            )
            if self.pub_lola_stiffness is not None:
                self.pub_lola_stiffness.publish(
                    JointStiffnesses(indexes=indexes, stiffnesses=[level] * len(indexes))
                )
            if i < cycles:
                time.sleep(LOLA_CYCLE_S)
        self.ramp.stop()
        self.ramp.level = 0.0
        for pub in (self.pub_stiffness, self.pub_lola_stiffness):
            if pub is not None:
                pub.wait_for_all_acked(Duration(seconds=RAMP_DOWN_ACK_S))


def main(args: list[str] | None = None) -> int:
    """Console script ``nao_bridge_node``; returns the exit code.

    rclpy installs no signal handler here (lifecycle.run_managed, common.run's own_signals):
    its own would shut the context down at once, and the stiffness ramp down of the deactivate
    could no longer be published (the motors stayed stiff on Ctrl-C). SIGINT and SIGTERM only
    end the spin; destroy_node deactivates (the ramp down goes out) and shuts the node down,
    then the context is shut down.
    """
    return run_managed(NaoBridgeNode, args)


if __name__ == "__main__":
    raise SystemExit(main())

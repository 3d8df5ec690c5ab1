"""footstep_plan_node: the receding window of candidate footsteps and their timing.

Each control cycle it lands the swing foot when the next timestamp is reached (on the footstep
IS-MPC chose in the previous cycle, from ``footsteps``), and publishes the window of footsteps
j = -1..N with their timing on ``candidate_timing``. The window of t_k depends on the outputs of
cycle k-1 only, never on the measured state of t_k: cycle k runs as soon as they are in, ahead
of ``com_state`` of t_k, which keeps this node off the state -> reference path (only cycle 0
waits for ``com_state``).
Candidates come from ``footstep_plan`` (nav_msgs/Path from another node, poses in the world
frame, each footstep's yaw its quaternion's) or, when no plan is given, from ``cmd_vel`` through
the core's velocity planner: a geometry_msgs/Twist in the robot's base frame (linear.x/y [m/s],
angular.z [rad/s]; the frame of the footstep each step starts from), orientations planned first
(doc/turning.md). The adapted timing of the previous
cycle (``adapted_timing``) is applied first: the next landing moves and the later timestamps
shift by the same amount.

Inputs are checked at the boundary: a footstep plan is checked against the running walk (no
stamp in the past, no landing before the current double support ends, steps within the
kinematic limits and the per-step rotation limit; core.plan_checks) and refused whole with an
ERROR diagnostic naming the footstep, the field and the value, the last valid plan being kept;
a ``cmd_vel`` beyond the limits the kinematics and max_step_yaw_rad allow is clamped
(plan_checks.clamp_command) with a WARN, once per command asked. A finite plan ends standing,
feet together. When ``adapted_timing`` stalls (the STA node died), the cycle goes on without it
after ``watchdog_periods`` periods. A node restarted into a running walk does not know the walk and
refuses to take over (the graph then stops safely).

A managed (lifecycle) node (nodes/lifecycle.py, doc/lifecycle.md). It says where the walk is on
the latched ``walk_state`` (std_msgs/String: ready, walking, stopping, standing): a supervisor
publishes ``walk_stop`` and waits for ``standing`` before it deactivates the chain. A
deactivate while walking requests the stop itself; the landing needs the chain running.
"""

from __future__ import annotations

from dataclasses import replace

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry, Path
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from std_msgs.msg import String

from ismpc_ros.core.candidate_generator import VelocityFootstepGenerator
from ismpc_ros.core.errors import IsmpcError
from ismpc_ros.core.footsteps import RIGHT, timing_adaptation
from ismpc_ros.core.gait import GaitSchedule
from ismpc_ros.core.plan_checks import check_plan_against_window, clamp_command
from msg_adapters.cdr import restamp
from msg_adapters.errors import check_floats
from msg_adapters.outputs import first_chosen_footstep_cdr
from msg_adapters.plans import path_to_candidates, plan_to_cdr, unwrap_yaw
from msg_adapters.state import twist_to_velocity

from .common import (
    CYCLE_QOS,
    LATCHED_QOS,
    CycleInputs,
    TimedPlanDecoder,
    declare_parameter,
    declare_realtime_priority,
    declare_robot_config,
    declare_watchdog_periods,
    fallback_after_s,
)
from .health import ERROR, OK, WARN, NodeHealth
from .lifecycle import SUCCESS, WALK_STATE_QOS, WALK_STATE_TOPIC, ChainNode, run_managed
from .walk_clock import WALK_STOP_TOPIC, WalkClock


class FootstepPlanNode(ChainNode):
    """Owner of the footstep schedule of the walk; a managed (lifecycle) node.

    configure: parameters, the schedule, topics, the warm-up. activate: cycles run (walk_state
    ``ready``, then ``walking``). deactivate: a walk that runs is asked to stop (the swing foot
    lands, the feet close: that needs the chain running), then the node takes nothing. With
    ``autostart`` (the default) the constructor configures and activates.
    """

    def __init__(self) -> None:
        super().__init__("footstep_plan_node")
        self.autostart_now()

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Parameters, the standing schedule, topics and the warm-up; nothing is published.

        Raises:
            NodeConfigError: an invalid parameter, after logging which and why.

        """
        self.config = declare_robot_config(self)
        self.realtime_priority = declare_realtime_priority(self)
        self.wait_adapted = bool(
            declare_parameter(
                self,
                "wait_for_adapted_timing",
                True,
                "wait for STA's adapted timing of t_{k-1} before cycle k (false without STA)",
            )
        )
        watchdog_periods = declare_watchdog_periods(self)
        self.delta_ns = round(self.config.sampling_time_s * 1e9)
        self.velocity = VelocityFootstepGenerator(self.config)
        self.schedule = GaitSchedule.standing_start(
            self.config, self.velocity, first_support_side=RIGHT
        )
        self.external_plan = False
        self.last_cycle_ns: int | None = None
        self.last_output: bytes | None = None  # serialized candidate_timing
        self._plan_converted = None
        # cycle 0 needs com_state(0); cycle k > 0 footsteps(k-1) and adapted(k-1)
        self.inputs = CycleInputs(("footsteps", "adapted"))
        self.last_state_ns: int | None = None
        self.refused_join = False
        self.health = NodeHealth(self, self.config.sampling_time_s)
        self.timer = self.health.timer
        self.walk = WalkClock(
            self, lambda line: self.health.error(self.now_s(), line, key="walk_start")
        )
        self.pub_plan = self.create_lifecycle_publisher(Path, "candidate_timing", CYCLE_QOS)
        #: the walk's state, latched (lifecycle.WALK_STATES): what a supervisor waits on
        self.pub_walk_state = self.create_lifecycle_publisher(
            String, WALK_STATE_TOPIC, WALK_STATE_QOS
        )
        self.walk_state: str | None = None
        guard = self.health.guard
        active = self.when_active
        self.create_subscription(
            Odometry, "com_state", guard(active(self.on_state)), CYCLE_QOS, raw=True
        )
        self.create_subscription(
            Path, "footsteps", guard(active(self.on_footsteps)), CYCLE_QOS, raw=True
        )
        self.create_subscription(
            Path, "adapted_timing", guard(active(self.on_adapted)), CYCLE_QOS, raw=True
        )
        self.decoder = TimedPlanDecoder()
        self.create_subscription(
            Path, "footstep_plan", guard(active(self.on_footstep_plan)), LATCHED_QOS
        )
        self.create_subscription(Twist, "cmd_vel", guard(active(self.on_cmd_vel)), 10)
        self.create_subscription(
            String, WALK_STOP_TOPIC, guard(active(self.on_walk_stop)), LATCHED_QOS
        )
        self.stop_reason: str | None = None
        self.plan_errors = 0
        self.clamped_commands = 0
        #: the last command asked that was clamped (its WARN is not repeated)
        self.last_clamped: tuple[float, float, float] | None = None
        watched = ("footsteps", "adapted_timing") if self.wait_adapted else ("footsteps",)
        #: a stalled adapted timing is waited for this long before cycles go on without it [s]
        self.fallback_s = fallback_after_s(watchdog_periods, self.config.sampling_time_s)
        self.health.watch(watched, watchdog_periods, on_tick=self.process)
        self.warm_up()
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Take inputs and run cycles; walk_state ``ready`` until the first."""
        result = super().on_activate(state)
        if result == SUCCESS:
            self.set_walk_state("ready")
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """A walk that runs is asked to stop (stop_after_next); then nothing is taken.

        The supervisor stops the walk first (walk_stop, then it waits for ``standing``); a
        deactivate without it leaves the feet where they are unless the chain runs on: this
        node's cycles land the swing foot, and they stop here. The bridge then holds its last
        command and ramps its stiffness down when the references stop.
        """
        if self.walk_started() and self.walk_state != "standing":
            if self.stop_reason is None:
                self.stop_reason = "deactivated"
                self.schedule.stop_after_next()
                self.external_plan = True
            self.set_walk_state("stopping")
            self.get_logger().info(
                f"deactivated walking at {self.now_s():.3f} s: the stop is requested "
                "(the swing foot lands, the feet close), which needs the chain running; stop "
                "the walk first (walk_stop, lifecycle_supervisor does) for a landing"
            )
        return super().on_deactivate(state)

    def set_walk_state(self, walk_state: str) -> None:
        """Publish walk_state (latched) when it changes."""
        if walk_state != self.walk_state:
            self.walk_state = walk_state
            self.pub_walk_state.publish(String(data=walk_state))
            if walk_state == "standing":
                self.get_logger().info(f"standing at {self.now_s():.3f} s: the walk stopped")

    def update_walk_state(self, t: float) -> None:
        """After a cycle: walking, stopping, or standing once a stopped walk is at rest."""
        if self.walk_state == "standing":
            return  # final
        if self.stop_reason is None:
            self.set_walk_state("walking")
            return
        support = self.schedule.support
        at_rest = self.schedule.is_standing and t >= support.ds_end_time_s - 1e-9
        self.set_walk_state("standing" if at_rest else "stopping")

    def warm_up(self) -> None:
        """Serialize a window once and read the statistics, so the first real cycle is warm."""
        schedule = GaitSchedule.standing_start(
            self.config, VelocityFootstepGenerator(self.config), first_support_side=RIGHT
        )
        restamp(plan_to_cdr(schedule.window(0.0), 0), 0)
        self.timer.summary()

    def now_s(self) -> float:
        """The walk's time: the last cycle's t_k [s] (0 before the first)."""
        return 0.0 if self.last_cycle_ns is None else self.last_cycle_ns * 1e-9

    # --- plan inputs ----------------------------------------------------------------------------
    def on_footstep_plan(self, msg: Path) -> None:
        """An external plan replaces the candidates (the current swing target is kept)."""
        if self.stop_reason is not None:
            return  # the walk is stopping
        if not self.walk.ready(self.on_footstep_plan, msg):
            return  # landing times in ROS time: read once the walk's origin is known
        t = self.now_s()
        try:
            footsteps = self.aligned(
                path_to_candidates(
                    msg,
                    self.config.double_support_ratio,
                    self.config.step_duration_s,
                    self.walk.offset_ns,
                )
            )
            window = self.schedule.window(t)
            check_plan_against_window(
                self.config, self.schedule, t, footsteps, window.is_double_support(t)
            )
            self.schedule.set_candidates(footsteps, keep_next=True)
        except IsmpcError as exc:
            self.plan_errors += 1
            self.health.reject(t, "footstep_plan", exc)
            return
        self.external_plan = True
        self.schedule.generator = None  # the plan is followed as given, not extended
        self.get_logger().info(f"following an external plan of {len(footsteps)} footsteps")

    def aligned(self, footsteps: list) -> list:
        """The plan's yaws shifted by the multiple of 2 pi that puts them near the walk's.

        A quaternion gives a yaw modulo 2 pi (msg_adapters.plans); the schedule's yaws go on
        past pi when the robot turns round, so the plan is read near the support footstep's.
        """
        if not any(fs.yaw_rad for fs in footsteps):
            return footsteps
        first = footsteps[0].yaw_rad
        shift = unwrap_yaw(first, self.schedule.support.yaw_rad) - first
        if shift == 0.0:
            return footsteps
        return [replace(fs, yaw_rad=fs.yaw_rad + shift) for fs in footsteps]

    def on_walk_stop(self, msg: String) -> None:
        """Stop the walk (a stale state, a supervisor): land the swing foot, close, stand."""
        if self.stop_reason is not None:
            return
        self.stop_reason = msg.data or "asked"
        t = self.now_s()
        if not self.walk_started():  # nothing to land: the walk does not start
            self.set_walk_state("standing")
            self.get_logger().warn(
                f"walk stop before the walk started ({self.stop_reason}): it does not start"
            )
            return
        self.set_walk_state("stopping")
        self.schedule.stop_after_next()
        self.external_plan = True  # neither cmd_vel nor a plan restarts it
        self.health.error(
            t,
            f"walk stop at {t:.3f} s ({self.stop_reason}): the swing foot lands, the other "
            "closes beside it, then the robot stands",
            {"fault": "walk_stop"},
            key="walk_stop",
        )

    def on_cmd_vel(self, msg: Twist) -> None:
        """A new twist (base frame): candidates after the current swing target are regenerated.

        linear.x/y [m/s] and angular.z [rad/s] in the robot's base frame; the other components
        are not used. Clamped to the limits (plan_checks.clamp_command) with a WARN, once per
        command asked; a non-finite one is refused (ERROR) and the last command kept.
        """
        if self.external_plan:
            return
        t = self.now_s()
        try:
            asked_velocity = twist_to_velocity(msg)
            asked_yaw_rate = float(msg.angular.z)
            check_floats((asked_yaw_rate,), "geometry_msgs/Twist angular.z")
            velocity, yaw_rate, clamped = clamp_command(
                self.config, asked_velocity, asked_yaw_rate
            )
        except IsmpcError as exc:
            self.health.reject(t, "cmd_vel", exc)
            return
        asked = (*asked_velocity, asked_yaw_rate)
        if clamped:
            self.clamped_commands += 1
            if asked != self.last_clamped:
                self.last_clamped = asked
                self.get_logger().warn(
                    f"cmd_vel (vx, vy) = {asked_velocity} m/s, wz = {asked_yaw_rate} rad/s "
                    f"beyond the limits: clamped to ({velocity[0]:.4f}, {velocity[1]:.4f}) "
                    f"m/s, {yaw_rate:.4f} rad/s"
                )
                self.health.publish(
                    t,
                    WARN,
                    "cmd_vel clamped",
                    {
                        "cmd_vel_requested_mps": list(asked_velocity),
                        "cmd_vel_clamped_mps": list(velocity),
                        "cmd_vel_requested_rad_s": asked_yaw_rate,
                        "cmd_vel_clamped_rad_s": yaw_rate,
                    },
                )
        if velocity == self.velocity.velocity_mps and yaw_rate == self.velocity.yaw_rate_rad_s:
            return  # the command the walk follows already (a command republished)
        self.velocity.velocity_mps = velocity
        self.velocity.yaw_rate_rad_s = yaw_rate
        self.schedule.regenerate_after_next()

    # --- cycle ----------------------------------------------------------------------------------
    def on_state(self, msg: bytes) -> None:
        """com_state of t_k: starts cycle 0; a state received twice asks for our answer again."""
        stamp = self.walk.stamp(self.health, "com_state", msg, self.on_state)
        if stamp is None:
            return
        resent = stamp == self.last_state_ns
        self.last_state_ns = stamp
        if resent and self.last_output is not None:
            # the state came twice: an answer down the chain was lost (or sent before the
            # other side had matched, at start-up): ours goes out again
            self.pub_plan.publish(self.last_output)
            return
        if self.last_cycle_ns is None and self.stop_reason is not None:
            return  # stopped before it started: it does not start
        if self.last_cycle_ns is None and stamp == 0:  # cycle 0 runs at once, here
            self.inputs.offer("footsteps", 0, None)
            self.inputs.offer("adapted", 0, None)
            self.process()
        elif self.last_cycle_ns is None and not self.refused_join:
            self.refused_join = True
            self.health.error(
                stamp * 1e-9,
                f"started into a running walk (state at "
                f"{stamp * 1e-9:.3f} s): the walk's footsteps are unknown, "
                "refusing to take over; restart the whole graph",
                {"fault": "joined_running_walk"},
            )

    def on_footsteps(self, msg: bytes) -> None:
        """IS-MPC's choice of cycle k-1, needed to land at cycle k (serialized)."""
        self.health.arrived("footsteps")
        stamp = self.walk.stamp(self.health, "footsteps", msg, self.on_footsteps)
        if stamp is not None:
            self.inputs.offer("footsteps", stamp + self.delta_ns, msg)
        self.process()

    def on_adapted(self, msg: bytes) -> None:
        """STA's timing of cycle k-1, applied before cycle k (serialized)."""
        self.health.arrived("adapted_timing")
        stamp = self.walk.stamp(self.health, "adapted_timing", msg, self.on_adapted)
        if stamp is not None:
            self.inputs.offer("adapted", stamp + self.delta_ns, msg)
        self.process()

    def process(self) -> None:
        """Run every cycle whose inputs have all arrived."""
        # without STA in the graph, or with a stalled one, there is no adapted timing to wait for
        watchdog = self.health.watchdog
        if not self.wait_adapted or (
            watchdog is not None and watchdog.absent_for("adapted_timing", self.fallback_s)
        ):
            self.inputs.fill_missing("adapted", None)
        for stamp, got in self.inputs.complete():
            expected = 0 if self.last_cycle_ns is None else self.last_cycle_ns + self.delta_ns
            if stamp == expected:
                self.cycle(stamp, got)
        if self.last_cycle_ns is not None:
            self.inputs.drop_before(self.last_cycle_ns)

    def cycle(self, stamp_ns: int, got: dict) -> None:
        """Apply last cycle's adaptation, land if due, publish the window of t_k."""
        self.timer.start()
        t = stamp_ns * 1e-9
        self.health.watchdog.arm()
        adapted = got.get("adapted")
        if adapted is not None:
            try:
                wanted = self.decoder.decode(adapted, self.walk.offset_ns)
                previous_t = (stamp_ns - self.delta_ns) * 1e-9
                current = self.schedule.window(previous_t)
                # what STA changed in the window sent at k-1 (a plan received since keeps its
                # own timing otherwise)
                sent = self._plan_converted if self._plan_converted is not None else current
                landing, following = timing_adaptation(sent, wanted)
                if landing is not None or following is not None:
                    self.schedule.shift_next_landing(
                        current.next_landing_time_s if landing is None else landing,
                        current.is_double_support(previous_t),
                        following,
                    )
            except IsmpcError as exc:
                self.health.reject(t, "adapted_timing", exc)
        footsteps = got.get("footsteps")
        if self.schedule.landing_due(t):
            target = None
            if footsteps is not None:
                try:
                    target = first_chosen_footstep_cdr(footsteps)
                except IsmpcError as exc:
                    self.health.reject(t, "footsteps", exc)
            if target is None:
                upcoming = self.schedule.upcoming[0]
                target = (upcoming.x_m, upcoming.y_m)
            self.schedule.land(*target)
        plan = self.schedule.window(t)
        ros_ns = self.walk.ros_ns(stamp_ns)
        if plan is not self._plan_converted or self.last_output is None:
            try:  # serialized once
                self.last_output = plan_to_cdr(
                    plan.validate(), ros_ns, time_offset_ns=self.walk.offset_ns
                )
                self._plan_converted = plan
            except IsmpcError as exc:  # hold the last valid window rather than send garbage
                self.health.error(
                    t,
                    f"cycle {t:.3f} s: window refused ({exc}); last held",
                    {"fault": "window_refused"},
                    key="window",
                )
                if self.last_output is None:
                    raise
                self.last_output = restamp(self.last_output, ros_ns)
        else:
            self.last_output = restamp(self.last_output, ros_ns)
        self.pub_plan.publish(self.last_output)
        self.last_cycle_ns = stamp_ns
        self.health.end_cycle(t)
        self.update_walk_state(t)
        if (stamp_ns // self.delta_ns) % 20 == 0:
            stalled = self.health.watchdog.stalled
            self.health.publish(
                t,
                ERROR if stalled else OK,
                f"stalled: {', '.join(sorted(stalled))}" if stalled else "ok",
                {
                    "source": "footstep_plan" if self.external_plan else "cmd_vel",
                    "velocity_mps": list(self.velocity.velocity_mps),
                    "yaw_rate_rad_s": self.velocity.yaw_rate_rad_s,
                    "candidates": plan.num_candidates,
                    "rejected_plans": self.plan_errors,
                    "clamped_commands": self.clamped_commands,
                },
            )


def main(args: list[str] | None = None) -> int:
    """Console script ``footstep_plan_node``; SIGINT and SIGTERM deactivate it first."""
    return run_managed(FootstepPlanNode, args)


if __name__ == "__main__":
    raise SystemExit(main())

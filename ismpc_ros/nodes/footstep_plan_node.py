"""footstep_plan_node: the receding window of candidate footsteps and their timing.

Each control cycle it lands the swing foot when the next timestamp is reached (on the footstep
IS-MPC chose in the previous cycle, from ``footsteps``), and publishes the window of footsteps
j = -1..N with their timing on ``candidate_timing``. The window of t_k depends on the outputs of
cycle k-1 only, never on the measured state of t_k: cycle k runs as soon as they are in, ahead
of ``com_state`` of t_k, which keeps this node off the state -> reference path (only cycle 0
waits for ``com_state``).
Candidates come from ``footstep_plan`` (nav_msgs/Path from another node) or, when no plan is
given, from ``cmd_vel`` through the core's velocity planner. The adapted timing of the previous
cycle (``adapted_timing``) is applied first: the next landing moves and the later timestamps
shift by the same amount.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node

from ismpc_ros.core.candidate_generator import VelocityFootstepGenerator
from ismpc_ros.core.errors import IsmpcError
from ismpc_ros.core.footsteps import RIGHT, timing_adaptation
from ismpc_ros.core.gait import GaitSchedule
from msg_adapters.cdr import restamp
from msg_adapters.outputs import diagnostics, first_chosen_footstep_cdr
from msg_adapters.plans import path_to_candidates, plan_to_cdr
from msg_adapters.stamps import serialized_stamp_ns
from msg_adapters.state import twist_to_velocity

from .common import (
    CYCLE_QOS,
    LATCHED_QOS,
    CycleInputs,
    CycleTimer,
    TimedPlanDecoder,
    declare_robot_config,
    run,
)


class FootstepPlanNode(Node):
    """Owner of the footstep schedule of the walk."""

    def __init__(self) -> None:
        super().__init__("footstep_plan_node")
        self.config = declare_robot_config(self)
        self.declare_parameter("wait_for_adapted_timing", True)
        self.wait_adapted = bool(self.get_parameter("wait_for_adapted_timing").value)
        self.delta_ns = round(self.config.sampling_time_s * 1e9)
        self.velocity = VelocityFootstepGenerator(self.config)
        self.schedule = GaitSchedule.standing_start(self.config, self.velocity,
                                                    first_support_side=RIGHT)
        self.external_plan = False
        self.last_cycle_ns: int | None = None
        self.last_output: bytes | None = None  # serialized candidate_timing
        self._plan_converted = None
        # cycle 0 needs com_state(0); cycle k > 0 footsteps(k-1) and adapted(k-1)
        self.inputs = CycleInputs(("footsteps", "adapted"))
        self.last_state_ns: int | None = None
        self.timer = CycleTimer(self.config.sampling_time_s)
        self.pub_plan = self.create_publisher(Path, "candidate_timing", CYCLE_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(Odometry, "com_state", self.on_state, CYCLE_QOS, raw=True)
        self.create_subscription(Path, "footsteps", self.on_footsteps, CYCLE_QOS, raw=True)
        self.create_subscription(Path, "adapted_timing", self.on_adapted, CYCLE_QOS, raw=True)
        self.decoder = TimedPlanDecoder()
        self.create_subscription(Path, "footstep_plan", self.on_footstep_plan, LATCHED_QOS)
        self.create_subscription(Twist, "cmd_vel", self.on_cmd_vel, 10)
        self.plan_errors = 0

    # --- plan inputs ----------------------------------------------------------------------------
    def on_footstep_plan(self, msg: Path) -> None:
        """An external plan replaces the candidates (the current swing target is kept)."""
        try:
            footsteps = path_to_candidates(msg, self.config.double_support_ratio,
                                           self.config.step_duration_s)
            self.schedule.set_candidates(footsteps, keep_next=True)
        except IsmpcError as exc:
            self.plan_errors += 1
            self.get_logger().error(f"rejected footstep_plan: {exc}")
            return
        self.external_plan = True
        self.schedule.generator = None  # the plan is followed as given, not extended
        self.get_logger().info(f"following an external plan of {len(footsteps)} footsteps")

    def on_cmd_vel(self, msg: Twist) -> None:
        """A new velocity: candidates after the current swing target are regenerated."""
        if self.external_plan:
            return
        try:
            self.velocity.velocity_mps = twist_to_velocity(msg)
        except IsmpcError as exc:
            self.get_logger().error(f"ignored cmd_vel: {exc}")
            return
        self.schedule.regenerate_after_next()

    # --- cycle ----------------------------------------------------------------------------------
    def on_state(self, msg: bytes) -> None:
        """com_state of t_k: starts cycle 0; a state received twice asks for our answer again."""
        stamp = serialized_stamp_ns(msg)
        resent = stamp == self.last_state_ns
        self.last_state_ns = stamp
        if resent and stamp == self.last_cycle_ns and self.last_output is not None:
            self.pub_plan.publish(self.last_output)  # the plant resent: our answer was lost
            return
        if self.last_cycle_ns is None and stamp == 0:  # cycle 0 runs at once, here
            self.inputs.offer("footsteps", 0, None)
            self.inputs.offer("adapted", 0, None)
            self.process()

    def on_footsteps(self, msg: bytes) -> None:
        """IS-MPC's choice of cycle k-1, needed to land at cycle k (serialized)."""
        self.inputs.offer("footsteps", serialized_stamp_ns(msg) + self.delta_ns, msg)
        self.process()

    def on_adapted(self, msg: bytes) -> None:
        """STA's timing of cycle k-1, applied before cycle k (serialized)."""
        self.inputs.offer("adapted", TimedPlanDecoder.stamp_ns(msg) + self.delta_ns, msg)
        self.process()

    def process(self) -> None:
        """Run every cycle whose inputs have all arrived."""
        # without STA in the graph there is no adapted timing to wait for
        if not self.wait_adapted:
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
        adapted = got.get("adapted")
        if adapted is not None:
            try:
                wanted = self.decoder.decode(adapted)
                previous_t = (stamp_ns - self.delta_ns) * 1e-9
                current = self.schedule.window(previous_t)
                # what STA changed in the window sent at k-1 (a plan received since keeps its
                # own timing otherwise)
                sent = self._plan_converted if self._plan_converted is not None else current
                landing, following = timing_adaptation(sent, wanted)
                if landing is not None or following is not None:
                    self.schedule.shift_next_landing(
                        current.next_landing_time_s if landing is None else landing,
                        current.is_double_support(previous_t), following)
            except IsmpcError as exc:
                self.get_logger().error(f"cycle {t:.3f} s: ignored adapted_timing ({exc})")
        footsteps = got.get("footsteps")
        if self.schedule.landing_due(t):
            target = None
            if footsteps is not None:
                try:
                    target = first_chosen_footstep_cdr(footsteps)
                except IsmpcError as exc:
                    self.get_logger().error(f"cycle {t:.3f} s: unusable footsteps ({exc})")
            if target is None:
                upcoming = self.schedule.upcoming[0]
                target = (upcoming.x_m, upcoming.y_m)
            self.schedule.land(*target)
        plan = self.schedule.window(t)
        if plan is not self._plan_converted or self.last_output is None:
            self.last_output = plan_to_cdr(plan, stamp_ns)  # a new window: serialize it once
            self._plan_converted = plan
        else:
            self.last_output = restamp(self.last_output, stamp_ns)
        self.pub_plan.publish(self.last_output)
        self.last_cycle_ns = stamp_ns
        self.timer.stop()
        if (stamp_ns // self.delta_ns) % 20 == 0:
            values = dict(self.timer.summary())
            values.update({"source": "footstep_plan" if self.external_plan else "cmd_vel",
                           "velocity_mps": list(self.velocity.velocity_mps),
                           "candidates": plan.num_candidates,
                           "rejected_plans": self.plan_errors})
            self.pub_diag.publish(diagnostics("footstep_plan_node", t, True, "ok", values))


def main(args: list[str] | None = None) -> int:
    """Console script ``footstep_plan_node``."""
    return run(FootstepPlanNode, args)


if __name__ == "__main__":
    raise SystemExit(main())

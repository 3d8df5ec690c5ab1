"""sta_node: QP-STA between the candidate timing and IS-MPC.

Each cycle it takes the ``candidate_timing`` of t_k, the measured ``com_state`` of t_k and the
swing state of the previous cycle (``reference`` and ``footsteps`` of t_{k-1}, from the gait
generator), runs QP-STA, and publishes ``adapted_timing`` (the candidates unchanged when STA is
disabled with the ``sta_enabled`` parameter) and the estimated feasibility region F_est on
``feasibility_region`` (geometry_msgs/PolygonStamped in the (x_u, y_u) plane).
"""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PolygonStamped
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ismpc_ros.core.errors import IsmpcError
from ismpc_ros.core.simulation import TimingContext
from ismpc_ros.core.sta import StepTimingAdapter
from msg_adapters.outputs import diagnostics, first_chosen_footstep_cdr, region_to_polygon
from msg_adapters.plans import SOLE_FRAMES, plan_to_cdr
from msg_adapters.references import cdr_to_reference
from msg_adapters.stamps import serialized_stamp_ns
from msg_adapters.state import cdr_to_com_state

from .common import (
    CYCLE_QOS,
    CycleInputs,
    CycleTimer,
    TimedPlanDecoder,
    declare_robot_config,
    run,
)


class StaNode(Node):
    """Step timing adaptation, one decision per control cycle."""

    def __init__(self) -> None:
        super().__init__("sta_node")
        self.config = declare_robot_config(self)
        self.declare_parameter("sta_enabled", True)
        enabled = bool(self.get_parameter("sta_enabled").value)
        self.adapter = StepTimingAdapter(self.config, enabled=enabled)
        self.delta_ns = round(self.config.sampling_time_s * 1e9)
        self.inputs = CycleInputs(("plan", "state", "reference", "footsteps"))
        self.timer = CycleTimer(self.config.sampling_time_s)
        self.support_key: tuple | None = None
        self.touchdown_s = 0.0
        self.statuses: dict[str, int] = {}
        #: cycles where the Sect. V-C rule re-timed the next step, and the last (T_s, T_ds)
        self.next_step_retimings = 0
        self.last_next_step_s: tuple[float, float] | None = None
        self.last_cycle_ns: int | None = None
        self.last_output: bytes | None = None  # serialized adapted_timing
        self.pub_adapted = self.create_publisher(Path, "adapted_timing", CYCLE_QOS)
        self.pub_region = self.create_publisher(PolygonStamped, "feasibility_region", CYCLE_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(Path, "candidate_timing", self.on_plan, CYCLE_QOS, raw=True)
        self.decoder = TimedPlanDecoder()
        self.create_subscription(Odometry, "com_state", self.on_state, CYCLE_QOS, raw=True)
        self.create_subscription(MultiDOFJointTrajectory, "reference", self.on_reference,
                                 CYCLE_QOS, raw=True)
        self.create_subscription(Path, "footsteps", self.on_footsteps, CYCLE_QOS, raw=True)

    # Inputs arrive serialized and are decoded on arrival: the timing of t_k, the reference
    # and footsteps of t_{k-1} usually come before the state of t_k, whose cycle then only
    # reads the state and solves.
    def on_plan(self, msg: bytes) -> None:
        """Timing of cycle t_k (decoded only when it changed)."""
        stamp = TimedPlanDecoder.stamp_ns(msg)
        if stamp == self.last_cycle_ns and self.last_output is not None:
            self.pub_adapted.publish(self.last_output)  # resent upstream: ours was lost
            return
        try:
            plan = self.decoder.decode(msg)
        except IsmpcError as exc:
            plan = exc
        self.inputs.offer("plan", stamp, (msg, plan))
        self.process()

    def on_state(self, msg: bytes) -> None:
        """Measured CoM state of cycle t_k."""
        self.inputs.offer("state", serialized_stamp_ns(msg), msg)
        self.process()

    def on_reference(self, msg: bytes) -> None:
        """The gait generator's reference of t_{k-1} (the swing foot at t_k)."""
        self._offer_previous("reference", msg, cdr_to_reference)

    def on_footsteps(self, msg: bytes) -> None:
        """The gait generator's footsteps of t_{k-1} (x_f^{1|k-1})."""
        self._offer_previous("footsteps", msg, first_chosen_footstep_cdr)

    def _offer_previous(self, name: str, msg: bytes, decode) -> None:
        """Decode an output of cycle k-1 for cycle k (None, logged, when it is unusable)."""
        try:
            value = decode(msg)
        except IsmpcError as exc:
            self.get_logger().error(f"unusable {name} ({exc})")
            value = None
        self.inputs.offer(name, serialized_stamp_ns(msg) + self.delta_ns, value)
        self.process()

    def process(self) -> None:
        """Run every cycle whose inputs are there (cycle 0 has no previous swing state)."""
        self.inputs.fill_missing("reference", None, stamp_ns=0)
        self.inputs.fill_missing("footsteps", None, stamp_ns=0)
        for stamp, got in self.inputs.complete():
            if self.last_cycle_ns is None or stamp > self.last_cycle_ns:
                self.cycle(stamp, got)
        if self.last_cycle_ns is not None:
            self.inputs.drop_before(self.last_cycle_ns)

    def cycle(self, stamp_ns: int, got: dict) -> None:
        """QP-STA at t_k; the candidates pass through when it cannot run."""
        self.timer.start()
        t = stamp_ns * 1e-9
        self.last_cycle_ns = stamp_ns
        raw_plan, plan = got["plan"]
        if isinstance(plan, IsmpcError):
            self.get_logger().error(f"cycle {t:.3f} s: unusable candidate_timing ({plan})")
            self.timer.stop()
            return
        key = (tuple(plan.positions_in_world[1].tolist()), int(plan.sides[1]))
        if key != self.support_key:
            self.support_key = key
            self.touchdown_s = float(plan.landing_times_s[1])
        in_ds = plan.is_double_support(t)
        swing = np.zeros(3)
        target = got["footsteps"]
        if got["reference"] is not None:
            swing = got["reference"].joint(SOLE_FRAMES[-int(plan.sides[1])], "next")
        try:
            _, com, com_velocity = cdr_to_com_state(got["state"])
            state = np.array([[com[0], com_velocity[0], 0.0], [com[1], com_velocity[1], 0.0]])
            context = TimingContext(in_ds, self.touchdown_s, swing, target)
            decision = self.adapter.adapt(t, plan, state, context)
        except IsmpcError as exc:
            self.get_logger().error(f"cycle {t:.3f} s: STA skipped ({exc})")
            self.last_output = raw_plan
            self.pub_adapted.publish(raw_plan)
            self.timer.stop()
            return
        self.statuses[decision.status] = self.statuses.get(decision.status, 0) + 1
        if decision.following_step_s is not None:
            self.next_step_retimings += 1
            self.last_next_step_s = decision.following_step_s
        if decision.landing_time_s is not None:
            plan = plan.retimed(decision.landing_time_s, in_ds, decision.following_step_s)
            self.last_output = plan_to_cdr(plan, stamp_ns)
        else:
            self.last_output = raw_plan  # the candidates, unchanged (no conversion)
        self.pub_adapted.publish(self.last_output)
        report = decision.report
        if "xu_min" in report:
            self.pub_region.publish(region_to_polygon(
                (report["xu_min"], report["xu_max"], report["yu_min"], report["yu_max"]), t))
        self.timer.stop()
        if (stamp_ns // self.delta_ns) % 20 == 0 or decision.status.startswith("infeasible"):
            values = dict(self.timer.summary())
            values.update({f"status_{k}": v for k, v in self.statuses.items()})
            values["next_step_retimings"] = self.next_step_retimings
            if self.last_next_step_s is not None:
                values["last_next_step_s"] = [round(v, 6) for v in self.last_next_step_s]
            values["last_status"] = decision.status
            self.pub_diag.publish(diagnostics(
                "sta_node", t, not decision.status.startswith(("infeasible", "timing")),
                decision.status, values))


def main(args: list[str] | None = None) -> int:
    """Console script ``sta_node``."""
    return run(StaNode, args)


if __name__ == "__main__":
    raise SystemExit(main())

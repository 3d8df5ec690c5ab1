"""sta_node: QP-STA between the candidate timing and IS-MPC.

Each cycle it takes the ``candidate_timing`` of t_k, the measured ``com_state`` of t_k and the
swing state of the previous cycle (``reference`` and ``footsteps`` of t_{k-1}, from the gait
generator), runs QP-STA, and publishes ``adapted_timing`` (the candidates unchanged when STA is
disabled with the ``sta_enabled`` parameter) and the estimated feasibility region F_est on
``feasibility_region`` (geometry_msgs/PolygonStamped in the (x_u, y_u) plane).

A turning plan (footstep yaws in the poses' quaternions) is adapted as the core adapts it: F_est
is computed in the support footstep's frame (doc/turning.md) and published as the rectangle it
is in the world, rotated by that frame's yaw; the adapted timing keeps every footstep's yaw.

It never stalls the chain: an unusable state is replaced by the gait generator's prediction
(the reference of t_{k-1} holds the CoM at t_k), an STA that cannot run or whose result fails
its checks passes the candidates through, and an unusable candidate timing republishes the last
adapted timing restamped, each said with an ERROR diagnostic. Restarted into a running walk it
simply takes the next complete cycle (its state is rebuilt from the plan).
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PolygonStamped
from nav_msgs.msg import Odometry, Path
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ismpc_ros.core.errors import IsmpcError
from ismpc_ros.core.plan_checks import check_com_state
from ismpc_ros.core.sta import StepTimingAdapter
from ismpc_ros.core.timing import StaStatus, TouchdownTracker
from msg_adapters.cdr import restamp
from msg_adapters.outputs import first_chosen_footstep_cdr, region_to_polygon
from msg_adapters.plans import SOLE_FRAMES, plan_to_cdr
from msg_adapters.references import cdr_to_reference
from msg_adapters.stamps import ns_to_time
from msg_adapters.state import cdr_to_com_state

from .common import (
    CYCLE_QOS,
    CycleInputs,
    TimedPlanDecoder,
    declare_parameter,
    declare_realtime_priority,
    declare_robot_config,
    declare_watchdog_periods,
)
from .health import ERROR, OK, WARN, NodeHealth
from .lifecycle import ChainNode, run_managed
from .walk_clock import WalkClock


class StaNode(ChainNode):
    """Step timing adaptation, one decision per control cycle; a managed (lifecycle) node.

    configure: parameters, the adapter, topics, the warm-up (one throwaway decision).
    activate: decisions are made and published. deactivate: inputs are ignored. With
    ``autostart`` (the default) the constructor configures and activates.
    """

    def __init__(self) -> None:
        super().__init__("sta_node")
        self.autostart_now()

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Parameters, the adapter, topics and the warm-up; nothing is published.

        Raises:
            NodeConfigError: an invalid parameter, after logging which and why.

        """
        self.config = declare_robot_config(self)
        self.realtime_priority = declare_realtime_priority(self)
        enabled = bool(
            declare_parameter(
                self, "sta_enabled", True, "adapt the step timing (false: candidates pass)"
            )
        )
        watchdog_periods = declare_watchdog_periods(self)
        self.adapter = StepTimingAdapter(self.config, enabled=enabled)
        self.delta_ns = round(self.config.sampling_time_s * 1e9)
        self.inputs = CycleInputs(("plan", "state", "reference", "footsteps"))
        self.health = NodeHealth(self, self.config.sampling_time_s)
        self.timer = self.health.timer
        self.walk = WalkClock(
            self, lambda line: self.health.error(self.health.now_s(), line, key="walk_start")
        )
        self.touchdowns = TouchdownTracker()
        self.statuses: dict[StaStatus, int] = {}
        #: cycles where the Sect. V-C rule re-timed the next step, and the last (T_s, T_ds)
        self.next_step_retimings = 0
        self.last_next_step_s: tuple[float, float] | None = None
        self.last_cycle_ns: int | None = None
        self.last_output: bytes | None = None  # serialized adapted_timing
        self.pub_adapted = self.create_lifecycle_publisher(Path, "adapted_timing", CYCLE_QOS)
        self.pub_region = self.create_lifecycle_publisher(
            PolygonStamped, "feasibility_region", CYCLE_QOS
        )
        guard = self.health.guard
        active = self.when_active
        self.create_subscription(
            Path, "candidate_timing", guard(active(self.on_plan)), CYCLE_QOS, raw=True
        )
        self.decoder = TimedPlanDecoder()
        self.create_subscription(
            Odometry, "com_state", guard(active(self.on_state)), CYCLE_QOS, raw=True
        )
        self.create_subscription(
            MultiDOFJointTrajectory,
            "reference",
            guard(active(self.on_reference)),
            CYCLE_QOS,
            raw=True,
        )
        self.create_subscription(
            Path, "footsteps", guard(active(self.on_footsteps)), CYCLE_QOS, raw=True
        )
        self.health.watch(
            ("candidate_timing", "com_state", "reference", "footsteps"), watchdog_periods
        )
        self.warm_up()
        return super().on_configure(state)

    def warm_up(self) -> None:
        """One throwaway decision on the standing start, so the first real cycle is warm."""
        from ismpc_ros.core.gait import GaitSchedule
        from ismpc_ros.core.simulation import initial_state

        plan = GaitSchedule.standing_start(self.config).window(0.0)
        adapter = StepTimingAdapter(self.config, enabled=True)
        context = TouchdownTracker().context(0.0, plan, np.zeros(3), None)
        adapter.adapt(0.0, plan, initial_state(self.config), context)
        plan_to_cdr(plan.retimed(plan.next_landing_time_s, True), 0)
        self.timer.summary()

    # Inputs arrive serialized and are decoded on arrival: the timing of t_k, the reference
    # and footsteps of t_{k-1} usually come before the state of t_k, whose cycle then only
    # reads the state and solves.
    def on_plan(self, msg: bytes) -> None:
        """Timing of cycle t_k (decoded only when it changed)."""
        self.health.arrived("candidate_timing")
        stamp = self.walk.stamp(self.health, "candidate_timing", msg, self.on_plan)
        if stamp is None:
            return
        if stamp == self.last_cycle_ns and self.last_output is not None:
            self.pub_adapted.publish(self.last_output)  # resent upstream: ours was lost
            return
        try:
            plan = self.decoder.decode(msg, self.walk.offset_ns)
        except IsmpcError as exc:
            plan = exc
        self.inputs.offer("plan", stamp, (msg, plan))
        self.process()

    def on_state(self, msg: bytes) -> None:
        """Measured CoM state of cycle t_k."""
        self.health.arrived("com_state")
        stamp = self.walk.stamp(self.health, "com_state", msg, self.on_state)
        if stamp is not None:
            self.inputs.offer("state", stamp, msg)
            self.process()

    def on_reference(self, msg: bytes) -> None:
        """The gait generator's reference of t_{k-1} (the swing foot at t_k)."""
        self.health.arrived("reference")
        self._offer_previous("reference", msg, cdr_to_reference, self.on_reference)

    def on_footsteps(self, msg: bytes) -> None:
        """The gait generator's footsteps of t_{k-1} (x_f^{1|k-1})."""
        self.health.arrived("footsteps")
        self._offer_previous("footsteps", msg, first_chosen_footstep_cdr, self.on_footsteps)

    def _offer_previous(self, name: str, msg: bytes, decode, callback) -> None:
        """Decode an output of cycle k-1 for cycle k (None, reported, when it is unusable)."""
        stamp = self.walk.stamp(self.health, name, msg, callback)
        if stamp is None:
            return
        try:
            value = decode(msg)
        except IsmpcError as exc:
            self.health.reject(stamp * 1e-9, name, exc)
            value = None
        self.inputs.offer(name, stamp + self.delta_ns, value)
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

    def _state(self, t: float, got: dict, plan) -> np.ndarray | None:
        """The LIP state of t_k: measured, else the gait generator's prediction, else None.

        The ZMP is a state the controller integrates, not a measurement: the gait generator's
        reference of t_{k-1} gives its value at t_k; before it (cycle 0) the centre of the
        ZMP region at t_k. QP-STA's first-interval margin reads it (core/sta.py).
        """
        reference = got["reference"]
        if reference is not None:
            zmp = np.asarray(reference.joint("zmp", "next"), dtype=float)[:2]
        else:
            zmp = plan.sliding_region_center(t)
        if not np.all(np.isfinite(zmp)):
            zmp = plan.sliding_region_center(t)
        try:
            _, com, com_velocity = cdr_to_com_state(got["state"])
            check_com_state(self.config, com, com_velocity, plan.positions_in_world[1])
        except IsmpcError as exc:
            self.health.reject(t, "com_state", exc)
            if reference is None:
                return None
            com = reference.joint("com", "next")
            com_velocity = reference.velocities_next[0]
        return np.array([[com[0], com_velocity[0], zmp[0]], [com[1], com_velocity[1], zmp[1]]])

    def publish_adapted(self, t: float, data: bytes) -> None:
        """adapted_timing of t_k; the cycle is over."""
        self.last_output = data
        self.pub_adapted.publish(data)
        self.health.end_cycle(t)

    def cycle(self, stamp_ns: int, got: dict) -> None:
        """QP-STA at t_k; the candidates pass through when it cannot run."""
        self.timer.start()
        t = stamp_ns * 1e-9
        self.last_cycle_ns = stamp_ns
        self.health.watchdog.arm()
        raw_plan, plan = got["plan"]
        if isinstance(plan, IsmpcError):
            self.health.reject(t, "candidate_timing", plan)
            if self.last_output is not None:
                self.publish_adapted(t, restamp(self.last_output, self.walk.ros_ns(stamp_ns)))
            else:
                self.timer.stop()
            return
        self.touchdowns.observe(plan)
        swing = np.zeros(3)
        target = got["footsteps"]
        if got["reference"] is not None:
            swing = got["reference"].joint(SOLE_FRAMES[-int(plan.sides[1])], "next")
        state = self._state(t, got, plan)
        if state is None:
            self.publish_adapted(t, raw_plan)
            return
        try:
            context = self.touchdowns.context(t, plan, swing, target)
            decision = self.adapter.adapt(t, plan, state, context)
            adapted = None
            if decision.landing_time_s is not None:
                adapted = plan.retimed(
                    decision.landing_time_s, context.in_double_support, decision.following_step_s
                ).validate()
        except Exception as exc:  # noqa: BLE001 - whatever STA hits, the candidates go on
            self.health.error(
                t,
                f"cycle {t:.3f} s: STA skipped, candidates passed through "
                f"({type(exc).__name__}: {exc})",
                {"fault": "sta_skipped"},
                key=f"skip:{type(exc).__name__}",
            )
            self.publish_adapted(t, raw_plan)
            return
        status = StaStatus(decision.status)
        self.statuses[status] = self.statuses.get(status, 0) + 1
        if decision.following_step_s is not None:
            self.next_step_retimings += 1
            self.last_next_step_s = decision.following_step_s
        # the candidates unchanged need no conversion
        if adapted is not None:
            offset = self.walk.offset_ns
            raw_plan = plan_to_cdr(adapted, stamp_ns + offset, time_offset_ns=offset)
        self.publish_adapted(t, raw_plan)
        report = decision.report
        region = tuple(report.get(k, np.nan) for k in ("xu_min", "xu_max", "yu_min", "yu_max"))
        frame_yaw = float(report.get("feasibility_frame_yaw_rad", 0.0))
        if np.isfinite(region).all() and np.isfinite(frame_yaw):
            polygon = region_to_polygon(region, t, frame_yaw_rad=frame_yaw)
            polygon.header.stamp = ns_to_time(self.walk.ros_ns(stamp_ns))
            self.pub_region.publish(polygon)
        if (stamp_ns // self.delta_ns) % 20 == 0 or status.infeasible:
            values = {f"status_{k.value}": v for k, v in self.statuses.items()}
            values["next_step_retimings"] = self.next_step_retimings
            if self.last_next_step_s is not None:
                values["last_next_step_s"] = [round(v, 6) for v in self.last_next_step_s]
            values["last_status"] = status.value
            stalled = self.health.watchdog.stalled
            level = ERROR if stalled else WARN if status.degraded else OK
            self.health.publish(t, level, status.value, values)


def main(args: list[str] | None = None) -> int:
    """Console script ``sta_node``; SIGINT and SIGTERM deactivate it first."""
    return run_managed(StaNode, args)


if __name__ == "__main__":
    raise SystemExit(main())

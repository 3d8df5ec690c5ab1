"""The controller's ``com_state`` from a measured body: the base of the body's state nodes.

At each control instant t_k = k delta a state node publishes ``com_state`` (nav_msgs/Odometry,
as lip_plant_node does: CYCLE_QOS, stamp t_k, CoM position with z = com_height_m and velocity,
``world`` -> ``com``), made by the mechanism of the offline body loop
(``ismpc_ros.sim.ground_truth_state.GroundTruthState``):

- a measurement of t_k (the CoM, its velocity and the sole positions; where it comes from is
  the subclass's: the simulator's ground truth, or leg odometry from the robot's sensors)
  measured from the body's support sole and placed where the plan had that sole over
  [t_{k-1}, t_k): the side is ``adapted_timing`` of t_{k-1} (its footstep j = 0), the position
  the ``reference`` of t_{k-1} (its sole at t_{k-1}); once the walk turns (a reference with
  a sole yaw not 0; ``anchor_yaw``) also turned about the support sole so that the sole has
  the yaw that reference gives it, when the measurement has sole yaws (the ground truth);
- blended by a LIP observer (``observer_gain``, 0.3) into the LIP's prediction of t_k from the
  controller's state of t_{k-1} (the reference's CoM and ZMP at t_{k-1}) under its ZMP
  velocity over [t_{k-1}, t_k).

Under sim time each cycle waits for its inputs (the measurement of t_k, the reference and the
adapted timing of t_{k-1}; t_0 only the measurement), buffered by stamp: deterministic in
lock-step, late (never skipped) when paced.

On the wall clock (``cycle_clock`` ``timer``; ``auto``, the default, picks it when
``use_sim_time`` is false) the node is the cycle's source, as a robot's control loop is: a
timer ticks every delta. Once the measurements have been fresh (within a period) and
``com_state`` has had ``min_subscribers`` subscribers (the three controllers) for
START_SETTLE_S, the next tick starts the walk: its ROS time
is the origin, said on the latched ``walk_start`` (walk_clock), and the state of t_k is stamped
origin + k delta, whatever the sensors' stamps and rate. Each tick takes the latest
measurement; one older than a period is not used (the LIP's prediction from the controller's
reference of t_{k-1} stands in: ``bridged_cycles``), and a reference of t_{k-1} that has not
come leaves the observer on its own prediction (``cycles_without_reference``). A measurement
older than ``watchdog_periods`` periods stops the walk: ERROR, and a request on ``walk_stop``
(std_msgs/String, the reason) on which the footstep plan node lands the swing foot and stands.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np
from nav_msgs.msg import Odometry, Path
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from std_msgs.msg import Header, String
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ismpc_ros.core.errors import IsmpcError
from ismpc_ros.core.footsteps import LEFT
from ismpc_ros.core.state_feedback import EstimateVariance, ObserverConfig
from ismpc_ros.sim.ground_truth_state import DEFAULT_OBSERVER_GAIN, GroundTruth, GroundTruthState
from msg_adapters.references import JOINTS, cdr_to_reference
from msg_adapters.stamps import seconds_to_ns
from msg_adapters.state import com_state_to_cdr

from .common import (
    CYCLE_QOS,
    LATCHED_QOS,
    NodeConfigError,
    TimedPlanDecoder,
    declare_float_parameter,
    declare_parameter,
    declare_realtime_priority,
    declare_robot_config,
    declare_watchdog_periods,
)
from .health import ERROR, OK, NodeHealth
from .lifecycle import ChainNode
from .walk_clock import WALK_START_TOPIC, WALK_STOP_TOPIC, walk_start_message

#: the cycle clocks of a state node
CYCLE_CLOCKS = ("auto", "measurements", "timer")
#: timer cycles: how long the controllers must have listened before the walk starts [s] (a
#: subscription we see matched may not see us yet; both sides match within milliseconds)
START_SETTLE_S = 0.5

_L_SOLE, _R_SOLE = JOINTS.index("l_sole"), JOINTS.index("r_sole")
_COM, _ZMP = JOINTS.index("com"), JOINTS.index("zmp")


class AnchoredStateNode(ChainNode, ABC):
    """A measurement in, the controller's CoM state of every control instant out.

    Subclasses subscribe to their sources in :meth:`configure_source` (their callbacks wrapped
    in ``self.when_active``) and call :meth:`process` when a measurement may have become
    available; they implement :meth:`measurement_ready` and :meth:`measurement`, and end their
    constructor with ``self.autostart_now()``.

    A managed (lifecycle) node: configure reads the parameters and makes the topics (and the
    timer); only an Active node takes measurements and publishes, and the timer of the wall
    clock ticks only then: with ``autostart:=false`` the walk does not start before the
    activate (activate the state source last, once the controllers listen).

    Args:
        name: the node's name.
        measured_input: the watched input's name (its stall is an ERROR).
        source_label: what ``state_source`` says in the diagnostics.

    """

    def __init__(
        self, name: str, measured_input: str, source_label: str, timer_capable: bool = False
    ) -> None:
        super().__init__(name)
        self.measured_input = measured_input
        self.source_label = source_label
        self.timer_capable = timer_capable

    def walk_started(self) -> bool:
        """True once the state of t_0 was published."""
        return self.next_ns > 0

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Parameters, the observer, topics (and the timer), then the source's own.

        Raises:
            NodeConfigError: an invalid parameter, after logging which and why.

        """
        measured_input, timer_capable = self.measured_input, self.timer_capable
        self.config = declare_robot_config(self)
        self.realtime_priority = declare_realtime_priority(self)
        gain = declare_float_parameter(
            self,
            "observer_gain",
            DEFAULT_OBSERVER_GAIN,
            0.0,
            1.0,
            "LIP observer gain on the CoM position and velocity (1: the measurement)",
        )
        anchor = bool(
            declare_parameter(
                self,
                "anchor_on_support",
                True,
                "measure the CoM from the support sole, placed where the plan has it",
            )
        )
        anchor_yaw = bool(
            declare_parameter(
                self,
                "anchor_yaw",
                True,
                "with anchor_on_support, once the plan turns (a reference with a sole yaw not "
                "0), also turn the measurement so that the support sole has its planned yaw",
            )
        )
        watchdog_periods = declare_watchdog_periods(self, measured_input)
        clock = "measurements"
        self.min_subscribers = 0
        if timer_capable:
            self.min_subscribers = int(
                declare_parameter(
                    self,
                    "min_subscribers",
                    3,
                    "timer cycles: subscribers of com_state (the footstep plan node, STA, the "
                    "gait generator) to wait for before the walk starts",
                    0,
                    100,
                )
            )
            clock = str(
                declare_parameter(
                    self,
                    "cycle_clock",
                    "auto",
                    "what paces the cycles: 'measurements' (sim time: t_k is due once measured),"
                    " 'timer' (a robot: a timer every delta), 'auto' (timer on the wall clock)",
                )
            )
        try:
            observer = ObserverConfig(gain, gain)
            if clock not in CYCLE_CLOCKS:
                raise IsmpcError(f"cycle_clock {clock!r} is not one of {', '.join(CYCLE_CLOCKS)}")
        except IsmpcError as exc:
            self.get_logger().fatal(f"invalid parameters: {exc}")
            raise NodeConfigError(2) from None
        sim_time = bool(self.get_parameter("use_sim_time").value)
        self.timer_clocked = clock == "timer" or (clock == "auto" and not sim_time)
        #: the walk's origin [ns of ROS time]: 0 under sim time, the first tick on the timer
        self.origin_ns: int | None = None if self.timer_clocked else 0
        self.stale_after_ns = round(watchdog_periods * self.config.sampling_time_s * 1e9)
        self.bridged_cycles = 0
        self.cycles_without_reference = 0
        self.stop_requested = False
        #: timer ticks for which the controllers have listened (the walk starts after
        #: START_SETTLE_S of them: discovery completes on their side too)
        self.listened_ticks = 0
        self.estimator = GroundTruthState(self.config, observer, anchor_on_support=anchor)
        #: anchor_yaw asked: the estimator's anchor_yaw goes on once a reference turns
        self.yaw_anchoring = anchor and anchor_yaw
        self.variance = EstimateVariance(observer, self.config.eta, self.config.sampling_time_s)
        self.delta_ns = seconds_to_ns(self.config.sampling_time_s)
        self.next_ns = 0
        self.references: dict[int, bytes] = {}
        self.plans: dict[int, bytes] = {}
        self.sent: dict[int, bytes] = {}
        self.decoder = TimedPlanDecoder()
        self.rejected_states = 0
        self.health = NodeHealth(self, self.config.sampling_time_s)
        self.timer = self.health.timer
        self.pub_state = self.create_lifecycle_publisher(Odometry, "com_state", CYCLE_QOS)
        guard = self.health.guard
        active = self.when_active
        self.create_subscription(
            MultiDOFJointTrajectory,
            "reference",
            guard(active(self.on_reference)),
            CYCLE_QOS,
            raw=True,
        )
        self.create_subscription(
            Path, "adapted_timing", guard(active(self.on_plan)), CYCLE_QOS, raw=True
        )
        self.health.watch((measured_input,), watchdog_periods)
        if self.timer_clocked:
            self.pub_walk_start = self.create_lifecycle_publisher(
                Header, WALK_START_TOPIC, LATCHED_QOS
            )
            self.pub_walk_stop = self.create_lifecycle_publisher(
                String, WALK_STOP_TOPIC, LATCHED_QOS
            )
            self.create_timer(self.config.sampling_time_s, guard(active(self.on_tick)))
        self.configure_source()
        return super().on_configure(state)

    def configure_source(self) -> None:
        """The subclass's parameters and subscriptions (NodeConfigError: invalid)."""

    # --- what a subclass provides ---------------------------------------------------------------
    @abstractmethod
    def measurement_ready(self, t_ns: int) -> bool:
        """True once the measurement of t_ns can be made."""

    @abstractmethod
    def measurement(self, t_ns: int) -> GroundTruth:
        """The measurement of t_ns (raises IsmpcError when it is unusable)."""

    def latest_measurement_ns(self) -> int | None:
        """ROS time [ns] of the latest measurement (the timer's cycles need it), or None."""
        return None

    def forget_before(self, t_ns: int) -> None:
        """Drop what no cycle from t_ns on needs (ROS time [ns])."""

    def diagnostic_values(self) -> dict[str, Any]:
        """The source's own figures for the diagnostics."""
        return {}

    # --- inputs ---------------------------------------------------------------------------------
    def republish(self, t_ns: int) -> bool:
        """A measurement of t_ns offered again (our state was lost): send it again."""
        if t_ns in self.sent:
            self.pub_state.publish(self.sent[t_ns])
            return True
        return False

    def _walk_stamp(self, topic: str, msg: bytes) -> int | None:
        """The walk's time [ns] of a controller output, None if refused or before the walk."""
        stamp = self.health.stamp_ns(topic, msg)
        if stamp is None or self.origin_ns is None:
            return None
        stamp -= self.origin_ns
        return stamp if stamp + self.delta_ns >= self.next_ns else None

    def on_reference(self, msg: bytes) -> None:
        """The controller's reference of a cycle (its state, input and feet)."""
        stamp = self._walk_stamp("reference", msg)
        if stamp is not None:
            self.references[stamp] = msg
            self.process()

    def on_plan(self, msg: bytes) -> None:
        """The adapted timing of a cycle (its support side)."""
        stamp = self._walk_stamp("adapted_timing", msg)
        if stamp is not None:
            self.plans[stamp] = msg
            self.process()

    # --- cycles ---------------------------------------------------------------------------------
    def process(self) -> None:
        """Publish every control instant whose inputs are all there, in order (sim time)."""
        while not self.timer_clocked:
            t = self.next_ns
            before = t - self.delta_ns
            if not self.measurement_ready(t) or (
                t > 0 and (before not in self.references or before not in self.plans)
            ):
                return
            self.cycle(t, self.references.get(before), self.plans.get(before))
            self._next()

    def _next(self) -> None:
        """On to the next instant; drop what no later cycle needs."""
        t = self.next_ns
        self.next_ns = t + self.delta_ns
        oldest = t - 4 * self.delta_ns
        for buffer in (self.references, self.plans, self.sent):
            for stamp in [s for s in buffer if s < oldest]:
                del buffer[stamp]
        self.forget_before(oldest + (self.origin_ns or 0))

    def on_tick(self) -> None:
        """The wall clock's cycle: the state of every instant due by now (one, unless late)."""
        now_ns = self.get_clock().now().nanoseconds
        latest = self.latest_measurement_ns()
        if self.origin_ns is None:
            fresh = latest is not None and now_ns - latest <= self.delta_ns
            if not fresh or self.pub_state.get_subscription_count() < self.min_subscribers:
                self.listened_ticks = 0
                return  # no steady measurements yet, or the controllers are not all there
            self.listened_ticks += 1
            if self.listened_ticks * self.config.sampling_time_s < START_SETTLE_S:
                return
            self.origin_ns = now_ns
            self.pub_walk_start.publish(walk_start_message(now_ns))
            self.get_logger().info(f"walk started at {now_ns * 1e-9:.6f} s (walk_start)")
        for _ in range(3):  # a late tick catches up a little at a time
            t = self.next_ns
            if self.origin_ns + t > now_ns + self.delta_ns // 2:
                return  # not due: the tick nearest an instant publishes it (timers jitter)
            before = t - self.delta_ns
            age_ns = None if latest is None else self.origin_ns + t - latest
            fresh = age_ns is not None and age_ns <= self.delta_ns
            if not fresh:
                self.bridged_cycles += 1
            if age_ns is None or age_ns > self.stale_after_ns:
                self.request_stop(t, age_ns)
            reference, plan = self.references.get(before), self.plans.get(before)
            if t > 0 and (reference is None or plan is None):
                self.cycles_without_reference += 1
            self.cycle(t, reference, plan, measure=fresh)
            self._next()

    def request_stop(self, t_ns: int, age_ns: int | None) -> None:
        """The measurement is stale: ask the walk to stop (once) and say so (ERROR)."""
        age = "none" if age_ns is None else f"{age_ns * 1e-9:.3f} s old"
        reason = (
            f"{self.measured_input} stale at {t_ns * 1e-9:.3f} s of the walk (the latest is "
            f"{age}, more than {self.stale_after_ns * 1e-9:.3f} s): the walk stops"
        )
        self.health.error(t_ns * 1e-9, reason, {"fault": "state_stale"}, key="state_stale")
        if not self.stop_requested:
            self.stop_requested = True
            self.pub_walk_stop.publish(String(data=reason))

    def cycle(
        self, t_ns: int, reference: bytes | None, plan: bytes | None, measure: bool = True
    ) -> None:
        """The state of t_k from the measurement and the controller's previous cycle."""
        self.timer.start()
        t = t_ns * 1e-9
        ros_ns = t_ns + (self.origin_ns or 0)
        estimator = self.estimator
        measured = None
        try:
            if reference is not None and plan is not None:
                sample = cdr_to_reference(reference)
                state = np.column_stack(
                    [
                        sample.positions_now[_COM, :2],
                        sample.velocities_now[_COM, :2],
                        sample.positions_now[_ZMP, :2],
                    ]
                )
                estimator.predict(state, sample.velocities_now[_ZMP, :2], sample.delta_s)
                side = int(self.decoder.decode(plan).sides[1])
                sole = sample.positions_now[_L_SOLE if side == LEFT else _R_SOLE]
                yaws = sample.sole_yaws_rad
                if self.yaw_anchoring and yaws is not None and bool(np.any(yaws != 0.0)):
                    estimator.anchor_yaw = True  # the walk turns (a straight one: never)
                estimator.set_support(side, sole[:2], sample.sole_yaws(0))
            if measure:
                measured = self.measurement(ros_ns)
                estimate = estimator.estimate(measured)
                self.variance.update(estimator.observer.last_innovation)
            else:  # a late measurement (timer cycles): the prediction bridges it
                estimate = estimator.observer.state.copy()
                self.variance.bridge()
        except IsmpcError as exc:
            self.rejected_states += 1
            self.health.reject(t, self.measured_input, exc)
            estimate = estimator.observer.state.copy()  # the prediction stands in
            self.variance.bridge()
        data = com_state_to_cdr(
            estimate[:, 0],
            estimate[:, 1],
            self.config.com_height_m,
            ros_ns,
            variances=self.variance.variances(),
        )
        self.pub_state.publish(data)
        self.sent[t_ns] = data
        self.health.watchdog.arm()
        self.health.end_cycle(t)
        if (t_ns // self.delta_ns) % 20 == 0:
            stalled = self.health.watchdog.stalled
            innovation = estimator.observer.last_innovation
            values = {
                "state_source": f"{self.source_label}, "
                + ("support-anchored, " if estimator.anchor_on_support else "")
                + ("yaw-anchored, " if estimator.anchor_yaw else "")
                + f"LIP observer {estimator.observer.config.position_gain:g}",
                "innovation_mm": round(float(np.linalg.norm(innovation[:, 0])) * 1e3, 3),
                "anchor_offset_mm": 0.0
                if measured is None
                else round(
                    float(np.linalg.norm(estimator.measured_com[:2] - measured.com_position_m[:2]))
                    * 1e3,
                    3,
                ),
                "rejected_states": self.rejected_states,
            }
            if self.timer_clocked:
                values["cycle_clock"] = "timer"
                values["bridged_cycles"] = self.bridged_cycles
                values["cycles_without_reference"] = self.cycles_without_reference
            values.update(self.diagnostic_values())
            self.health.publish(
                t,
                ERROR if stalled else OK,
                f"stalled: {', '.join(sorted(stalled))}" if stalled else "ok",
                values,
            )

"""gait_generator_node: IS-MPC every delta, on the adapted timing.

Each cycle it takes ``adapted_timing`` and ``com_state`` of t_k, lands the swing foot when the
plan says a footstep has landed, runs IS-MPC, moves the swing foot, and publishes ``reference``
(CoM, ZMP and both soles at t_k and t_{k+1}, trajectory_msgs/MultiDOFJointTrajectory), the
chosen ``footsteps`` (nav_msgs/Path), the planned ZMP over the horizon (``planned_zmp``), RViz
``markers`` and ``/diagnostics``. The ZMP is the controller's own state (integrated from its
commands); the CoM is measured.

Turning: the plan's footstep yaws (its poses' quaternions) go to IS-MPC and the swing foot as
the core takes them (doc/turning.md); a quaternion gives them modulo 2 pi, so the plan is first
aligned with the feet's own yaws (msg_adapters.plans.align_yaws). Each sole's yaw goes out in
its transform's rotation in ``reference`` (and its preview), the chosen footsteps' in their
poses, and the markers show each footstep's orientation.

Degrading instead of stalling: a state that is malformed or out of range is rejected (ERROR) and
the model's prediction from the previous cycle stands in for it; an adapted timing that stops
coming (the STA node died) is replaced by the candidate timing of the same cycle after
``watchdog_periods`` periods, until it is back; an infeasible IS-MPC or an output that fails its
checks publishes the last valid reference held (ZMP still) and the last footsteps, so the chain
goes on and nothing non-finite leaves the node. A node started into a running walk (a restart)
cannot know where the swing foot is: it refuses to take over and says so (the graph stops
safely: the plant and the bridge notice the missing references).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from geometry_msgs.msg import PolygonStamped
from nav_msgs.msg import Odometry, Path
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from ismpc_ros.core.errors import IsmpcError, StateError
from ismpc_ros.core.footsteps import LEFT, RIGHT
from ismpc_ros.core.gait import GaitSchedule
from ismpc_ros.core.gait_generator import GaitGenerator
from ismpc_ros.core.lip import LipModel, divergent_component
from ismpc_ros.core.output_checks import check_footsteps, check_reference
from ismpc_ros.core.plan_checks import check_com_state
from ismpc_ros.core.reference_preview import DEFAULT_PREVIEW_STEPS, preview_points
from ismpc_ros.core.simulation import initial_state, standing_feet
from msg_adapters.cdr import encode_path, restamp
from msg_adapters.outputs import (
    chosen_footsteps_to_cdr,
    chosen_footsteps_to_path,
    gait_markers,
    polygon_corners,
)
from msg_adapters.plans import WORLD_FRAME, align_yaws
from msg_adapters.references import JOINTS, MAX_POINTS, ReferenceSample, reference_to_cdr
from msg_adapters.stamps import seconds_to_ns
from msg_adapters.state import cdr_to_com_state

from .common import (
    CYCLE_QOS,
    CycleInputs,
    TimedPlanDecoder,
    declare_parameter,
    declare_realtime_priority,
    declare_robot_config,
    declare_watchdog_periods,
    fallback_after_s,
)
from .health import ERROR, OK, WARN, NodeHealth
from .lifecycle import ChainNode, run_managed
from .walk_clock import WalkClock


class GaitGeneratorNode(ChainNode):
    """IS-MPC and the feet, one cycle per adapted timing received; a managed (lifecycle) node.

    configure: parameters, IS-MPC, topics, the warm-up (one throwaway cycle). activate: cycles
    run and publish. deactivate: inputs are ignored (the bridge holds its last command). With
    ``autostart`` (the default) the constructor configures and activates.
    """

    def __init__(self) -> None:
        super().__init__("gait_generator_node")
        self.autostart_now()

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Parameters, IS-MPC, topics and the warm-up; nothing is published.

        Raises:
            NodeConfigError: an invalid parameter, after logging which and why.

        """
        self.config = declare_robot_config(self)
        self.realtime_priority = declare_realtime_priority(self)
        self.markers_every = int(
            declare_parameter(
                self, "markers_every", 10, "control cycles between RViz updates", 1, 100000
            )
        )
        self.preview_steps = int(
            declare_parameter(
                self,
                "reference_preview_steps",
                DEFAULT_PREVIEW_STEPS,
                "periods after t_k+1 of the controller's plan sent with each reference (its "
                "preview, followed by a consumer whose next reference is late; 0: none)",
                0,
                MAX_POINTS - 2,
            )
        )
        watchdog_periods = declare_watchdog_periods(self)
        start = GaitSchedule.standing_start(self.config, first_support_side=RIGHT)
        self.gait = GaitGenerator(self.config, standing_feet(start), RIGHT)
        self.lip = LipModel(self.config.eta, self.config.mass_kg)
        # the controller's ZMP, integrated from its commands; it starts where the plant's does
        initial = initial_state(self.config)
        self.zmp = initial[:, 2].copy()
        #: the model's prediction of the next state, (2, 3): what stands in for a bad state
        self.predicted = initial.copy()
        self.delta_ns = seconds_to_ns(self.config.sampling_time_s)
        self.inputs = CycleInputs(("plan", "state"))
        self.candidates: dict[int, bytes] = {}  # candidate timing by stamp, for a dead STA
        self.health = NodeHealth(self, self.config.sampling_time_s)
        self.timer = self.health.timer
        self.walk = WalkClock(
            self, lambda line: self.health.error(self.health.now_s(), line, key="walk_start")
        )
        self.last_cycle_ns: int | None = None
        self.last_outputs: tuple = ()
        self.last_valid: ReferenceSample | None = None
        #: F_est's corners (4, 2) in the world, for the markers
        self.region: np.ndarray | None = None
        #: (decoded plan, the same plan with its yaws aligned with the feet's)
        self._aligned: tuple | None = None
        self.failures = 0
        self.held = 0
        self.predicted_states = 0
        self.previews_dropped = 0
        self.candidate_cycles = 0  # cycles run on the candidate timing (STA gone)
        #: cycles whose QPs were prepared when their candidate timing came (IsMpc.prepare)
        self.prepared_ticks = 0
        self.refused_join = False
        #: the state of t = 0 came: the node knows the walk from its start (a state of a later
        #: cycle that comes before cycle 0 has run is not a restart into a running walk)
        self.started = False
        lifecycle_publisher = self.create_lifecycle_publisher
        self.pub_reference = lifecycle_publisher(MultiDOFJointTrajectory, "reference", CYCLE_QOS)
        self.pub_footsteps = lifecycle_publisher(Path, "footsteps", CYCLE_QOS)
        self.pub_zmp_plan = lifecycle_publisher(Path, "planned_zmp", 10)
        self.pub_markers = lifecycle_publisher(MarkerArray, "markers", 10)
        guard = self.health.guard
        active = self.when_active
        self.create_subscription(
            Path, "adapted_timing", guard(active(self.on_plan)), CYCLE_QOS, raw=True
        )
        # the candidates of t_k come ahead of the state: decoding them and building IS-MPC's
        # per-plan cache then takes that work off the cycle whenever STA keeps the timing
        self.create_subscription(
            Path, "candidate_timing", guard(active(self.on_candidates)), CYCLE_QOS, raw=True
        )
        self.decoder = TimedPlanDecoder()
        self.create_subscription(
            Odometry, "com_state", guard(active(self.on_state)), CYCLE_QOS, raw=True
        )
        self.create_subscription(
            PolygonStamped, "feasibility_region", guard(active(self.on_region)), CYCLE_QOS
        )
        #: a stalled adapted timing is waited for this long before the candidates stand in [s]
        self.fallback_s = fallback_after_s(watchdog_periods, self.config.sampling_time_s)
        self.health.watch(("adapted_timing", "com_state"), watchdog_periods, on_tick=self.process)
        self.warm_up()
        return super().on_configure(state)

    def warm_up(self) -> None:
        """One throwaway cycle, so that the first real one meets its deadline.

        It imports and compiles what the first cycle would (the QP workspace, the swing, the
        serializers, numpy's statistics) on a generator of its own, which is then dropped.
        """
        start = GaitSchedule.standing_start(self.config, first_support_side=RIGHT)
        gait = GaitGenerator(self.config, standing_feet(start), RIGHT)
        plan = start.window(0.0)
        solution = gait.solve(0.0, plan, self.predicted)
        if solution.found:
            gait.advance_swing(0.0, plan, solution)
        sample = self._hold_sample(0)
        check_reference(
            self.config,
            JOINTS,
            sample.positions_now,
            sample.velocities_now,
            self.gait.feet[self.gait.support_side],
        )
        restamp(reference_to_cdr(sample), 0)
        chosen_footsteps_to_cdr(plan, np.zeros((0, 2)), 0)
        self.timer.start()
        self.timer.stop()
        self.timer.summary()
        self.timer.reset()

    def on_plan(self, msg: bytes) -> None:
        """Timing of cycle t_k (serialized: decoded only when it changed)."""
        self.health.arrived("adapted_timing")
        stamp = self.walk.stamp(self.health, "adapted_timing", msg, self.on_plan)
        if stamp is None:
            return
        if stamp == self.last_cycle_ns and self.last_outputs:
            self.resend()  # resent upstream: ours was lost
            return
        self.inputs.offer("plan", stamp, msg)
        self.process()

    def resend(self) -> None:
        """Publish the outputs of the last cycle again."""
        for pub, out in zip((self.pub_reference, self.pub_footsteps), self.last_outputs):
            if out is not None:
                pub.publish(out)

    def on_candidates(self, msg: bytes) -> None:
        """Prepare for the timing of t_k before it comes: decode it, build the plan cache."""
        stamp = self.walk.stamp(self.health, "candidate_timing", msg, self.on_candidates)
        if stamp is None or self.last_cycle_ns is not None and stamp <= self.last_cycle_ns:
            return
        self.candidates[stamp] = msg
        while len(self.candidates) > 8:
            del self.candidates[min(self.candidates)]
        try:
            plan = self.aligned(self.decoder.decode(msg, self.walk.offset_ns))
            self.gait.prepare(plan, stamp * 1e-9)  # t of cycle(stamp): the same float
        except IsmpcError:
            pass  # the adapted timing of this cycle is what counts, and is checked then
        self.process()

    def on_state(self, msg: bytes) -> None:
        """Measured CoM state of cycle t_k."""
        self.health.arrived("com_state")
        stamp = self.walk.stamp(self.health, "com_state", msg, self.on_state)
        if stamp is None:
            return
        if stamp == 0:
            self.started = True  # the walk's first state: later ones may come before its cycle
        if not self.started:
            if not self.refused_join:
                self.refused_join = True
                self.health.error(
                    stamp * 1e-9,
                    f"started into a running walk (state at "
                    f"{stamp * 1e-9:.3f} s): the swing foot is unknown, refusing "
                    "to take over; restart the whole graph",
                    {"fault": "joined_running_walk"},
                )
            return
        if stamp == self.last_cycle_ns and self.last_outputs:
            self.resend()  # the plant resent its state: our reference was lost
            return
        self.inputs.offer("state", stamp, msg)
        self.process()

    def aligned(self, plan):
        """The plan with its yaws shifted by the multiple of 2 pi that matches the feet's.

        The same object for a straight plan or one already aligned; the aligned plan is kept
        for as long as the decoder gives the same plan (IS-MPC's per-plan caches).
        """
        if plan.yaws_in_world_rad is None:
            return plan
        cached = self._aligned
        if cached is not None and cached[0] is plan:
            return cached[1]
        out = align_yaws(plan, 1, self.gait.foot_yaws.get(int(plan.sides[1]), 0.0))
        self._aligned = (plan, out)
        return out

    def on_region(self, msg: PolygonStamped) -> None:
        """F_est of the STA node, for the markers."""
        try:
            self.region = polygon_corners(msg)
        except IsmpcError as exc:
            self.health.reject(self.health.now_s(), "feasibility_region", exc)

    def process(self) -> None:
        """Run every complete cycle newer than the last one."""
        watchdog = self.health.watchdog
        if watchdog is not None and watchdog.absent_for("adapted_timing", self.fallback_s):
            if self.candidates:
                self.candidate_cycles += len(self.candidates)
                self.health.error(
                    self.health.now_s(),
                    "adapted_timing gone for more than "
                    f"{self.fallback_s:.2f} s: cycles run on the candidate timing "
                    "(no STA)",
                    {"fault": "sta_gone", "candidate_cycles": self.candidate_cycles},
                    key="sta_gone",
                )
            for stamp, raw in list(self.candidates.items()):
                self.inputs.fill_missing("plan", raw, stamp_ns=stamp)
        for stamp, got in self.inputs.complete():
            if self.last_cycle_ns is None or stamp > self.last_cycle_ns:
                self.cycle(stamp, got)
        if self.last_cycle_ns is not None:
            self.inputs.drop_before(self.last_cycle_ns)
            for stamp in [s for s in self.candidates if s <= self.last_cycle_ns]:
                del self.candidates[stamp]

    def measured_state(self, t: float, msg: bytes, plan) -> np.ndarray:
        """The LIP state (2, 3) of t_k: measured, or predicted when the message is unusable."""
        try:
            _, com, com_velocity = cdr_to_com_state(msg)
            support = plan.positions_in_world[1] if plan is not None else self.zmp
            check_com_state(self.config, com, com_velocity, support)
        except IsmpcError as exc:
            self.health.reject(t, "com_state", exc)
            self.predicted_states += 1
            return np.column_stack([self.predicted[:, 0], self.predicted[:, 1], self.zmp])
        return np.array(
            [[com[0], com_velocity[0], self.zmp[0]], [com[1], com_velocity[1], self.zmp[1]]]
        )

    def cycle(self, stamp_ns: int, got: dict) -> None:
        """IS-MPC at t_k; on failure the last valid reference is held and the failure reported."""
        self.timer.start()
        cfg = self.config
        t = stamp_ns * 1e-9
        self.last_cycle_ns = stamp_ns
        self.health.watchdog.arm()
        try:
            plan = self.aligned(self.decoder.decode(got["plan"], self.walk.offset_ns))
        except IsmpcError as exc:
            self.health.reject(t, "adapted_timing", exc)
            self.publish_hold(stamp_ns, None, f"unusable adapted_timing ({exc})")
            return
        state = self.measured_state(t, got["state"], plan)
        if int(plan.sides[1]) != self.gait.support_side:
            self.gait.land()  # the footstep of the previous cycle's target has landed
        try:
            solution = self.gait.solve(t, plan, state)
        except IsmpcError as exc:
            self.publish_hold(stamp_ns, plan, f"IS-MPC could not be set up ({exc})")
            return
        self.prepared_ticks += solution.prepared
        if not solution.found:
            self.failures += 1
            self.publish_hold(
                stamp_ns, plan, f"IS-MPC infeasible ({solution.status})", fault="ismpc_infeasible"
            )
            return
        feet_now = {side: self.gait.feet[side].copy() for side in (LEFT, RIGHT)}
        yaws_now = self._sole_yaws()
        self.gait.advance_swing(t, plan, solution)
        velocity = solution.zmp_velocity_mps
        next_state = self.lip.step(state, velocity, cfg.sampling_time_s)
        sample = self._sample(stamp_ns, state, next_state, velocity, feet_now, yaws_now)
        chosen = solution.footsteps_in_world[: max(solution.num_footsteps_in_horizon, 1)]
        support = plan.positions_in_world[1]
        try:
            check_reference(cfg, JOINTS, sample.positions_now, sample.velocities_now, support)
            check_reference(cfg, JOINTS, sample.positions_next, sample.velocities_next, support)
            check_footsteps(cfg, chosen, support)
            check_yaws(sample.sole_yaws_rad)
            check_yaws(sample.sole_yaw_rates_radps, "sole_yaw_rates_radps")
        except IsmpcError as exc:
            self.publish_hold(stamp_ns, plan, f"output refused ({exc})")
            return
        sample = self._with_preview(sample, t, next_state, solution, plan, support)
        reference = reference_to_cdr(sample)
        self.pub_reference.publish(reference)
        offset = self.walk.offset_ns
        footsteps = chosen_footsteps_to_cdr(plan, chosen, stamp_ns + offset, time_offset_ns=offset)
        self.pub_footsteps.publish(footsteps)
        self.last_outputs = (reference, footsteps)
        self.last_valid = sample
        self.zmp = self.zmp + cfg.sampling_time_s * velocity
        self.predicted = next_state
        self.health.end_cycle(t)
        k = stamp_ns // self.delta_ns
        if k % self.markers_every == 0:
            self.publish_visuals(
                stamp_ns, state, solution, chosen_footsteps_to_path(plan, chosen, t)
            )
        if k % 20 == 0:
            stalled = self.health.watchdog.stalled
            self.health.publish(
                t,
                ERROR if stalled else OK,
                f"stalled: {', '.join(sorted(stalled))}" if stalled else "ok",
                {
                    "qp_status": solution.status,
                    "qp_failures": self.failures,
                    "qp_solve_us": round(solution.solve_time_s * 1e6, 1),
                    "footsteps_in_horizon": solution.num_footsteps_in_horizon,
                    "held_references": self.held,
                    "predicted_states": self.predicted_states,
                    "previews_dropped": self.previews_dropped,
                    "candidate_cycles": self.candidate_cycles,
                    "prepared_ticks": self.prepared_ticks,
                },
            )

    def _sole_yaws(self) -> np.ndarray:
        """The feet's yaws now, (l_sole, r_sole) [rad]."""
        yaws = self.gait.foot_yaws
        return np.array([yaws.get(LEFT, 0.0), yaws.get(RIGHT, 0.0)])

    def _sample(
        self, stamp_ns, state, next_state, velocity, feet_now, yaws_now
    ) -> ReferenceSample:
        z = self.config.com_height_m
        feet_next = {side: self.gait.feet[side] for side in (LEFT, RIGHT)}
        swing_velocity = self.gait.swing.velocity
        now = np.array(
            [
                [state[0, 0], state[1, 0], z],
                [state[0, 2], state[1, 2], 0.0],
                feet_now[LEFT],
                feet_now[RIGHT],
            ]
        )
        nxt = np.array(
            [
                [next_state[0, 0], next_state[1, 0], z],
                [next_state[0, 2], next_state[1, 2], 0.0],
                feet_next[LEFT],
                feet_next[RIGHT],
            ]
        )
        vel_feet = {
            side: (swing_velocity if side == self.gait.swing_side else np.zeros(3))
            for side in (LEFT, RIGHT)
        }
        v_now = np.array(
            [
                [state[0, 1], state[1, 1], 0.0],
                [velocity[0], velocity[1], 0.0],
                vel_feet[LEFT],
                vel_feet[RIGHT],
            ]
        )
        v_next = np.array(
            [
                [next_state[0, 1], next_state[1, 1], 0.0],
                [velocity[0], velocity[1], 0.0],
                vel_feet[LEFT],
                vel_feet[RIGHT],
            ]
        )
        # the soles' yaw rates as their velocities: the swing foot's of t_{k+1}, for both rows
        rate = float(self.gait.swing.yaw_rate_rad_s)
        rates = None
        if rate != 0.0:
            row = [rate if side == self.gait.swing_side else 0.0 for side in (LEFT, RIGHT)]
            rates = np.array([row, row])
        return ReferenceSample(
            self.walk.ros_ns(stamp_ns),
            self.config.sampling_time_s,
            now,
            v_now,
            nxt,
            v_next,
            sole_yaws_rad=np.vstack([yaws_now, self._sole_yaws()]),
            sole_yaw_rates_radps=rates,
        )

    def _with_preview(self, sample, t, next_state, solution, plan, support) -> ReferenceSample:
        """The sample with the plan's next preview_steps instants (none if one is refused).

        The preview is optional: an instant the output checks refuse (as they would the
        reference) drops the preview and says so, the reference itself goes out.
        """
        if self.preview_steps == 0:
            return sample
        z = self.config.com_height_m
        tables = []
        yaws = [sample.sole_yaws_rad] if sample.sole_yaws_rad is not None else []
        rates = [
            sample.sole_yaw_rates_radps
            if sample.sole_yaw_rates_radps is not None
            else np.zeros((2, 2))
        ]
        for point in preview_points(
            self.config,
            t,
            next_state,
            solution,
            plan,
            {side: self.gait.feet[side] for side in (LEFT, RIGHT)},
            self.gait.support_side,
            self.gait.swing,
            self.preview_steps,
            dict(self.gait.foot_yaws),
        ):
            st, u, feet, v = point.state, point.zmp_velocity_mps, point.feet, point.feet_velocity
            positions = np.array(
                [[st[0, 0], st[1, 0], z], [st[0, 2], st[1, 2], 0.0], feet[LEFT], feet[RIGHT]]
            )
            velocities = np.array(
                [[st[0, 1], st[1, 1], 0.0], [u[0], u[1], 0.0], v[LEFT], v[RIGHT]]
            )
            point_yaws = np.array(
                [[point.feet_yaw_rad.get(LEFT, 0.0), point.feet_yaw_rad.get(RIGHT, 0.0)]]
            )
            point_rates = np.array(
                [
                    [
                        point.feet_yaw_rate_radps.get(LEFT, 0.0),
                        point.feet_yaw_rate_radps.get(RIGHT, 0.0),
                    ]
                ]
            )
            try:
                check_reference(self.config, JOINTS, positions, velocities, support)
                check_yaws(point_yaws)
                check_yaws(point_rates, "sole_yaw_rates_radps")
            except IsmpcError as exc:
                self.previews_dropped += 1
                message = f"reference preview dropped ({exc})"
                if self.previews_dropped == 1:
                    self.get_logger().warning(message)
                self.health.publish(t, WARN, message, {"previews_dropped": self.previews_dropped})
                return sample
            tables.append((positions, velocities))
            yaws.append(point_yaws)
            rates.append(point_rates)
        all_rates = np.vstack(rates)
        return replace(
            sample,
            preview=tuple(tables),
            sole_yaws_rad=np.vstack(yaws) if yaws else None,
            sole_yaw_rates_radps=all_rates if all_rates.any() else None,
        )

    def _hold_sample(self, stamp_ns: int) -> ReferenceSample:
        """The last valid reference's t_{k+1} positions, at rest, stamped stamp_ns (walk)."""
        if self.last_valid is not None:
            positions = self.last_valid.positions_next.copy()
            yaws = self.last_valid.sole_yaws(1).copy()
        else:  # before the first valid cycle: the standing posture
            z = self.config.com_height_m
            positions = np.array(
                [
                    [self.predicted[0, 0], self.predicted[1, 0], z],
                    [self.zmp[0], self.zmp[1], 0.0],
                    self.gait.feet[LEFT],
                    self.gait.feet[RIGHT],
                ]
            )
            yaws = self._sole_yaws()
        rest = np.zeros_like(positions)
        return ReferenceSample(
            self.walk.ros_ns(stamp_ns),
            self.config.sampling_time_s,
            positions,
            rest,
            positions.copy(),
            rest.copy(),
            sole_yaws_rad=np.vstack([yaws, yaws]),
        )

    def publish_hold(self, stamp_ns: int, plan, reason: str, fault: str = "held") -> None:
        """Degrade gracefully: hold the last valid reference (ZMP still) and say so (ERROR).

        The footsteps go out too (IS-MPC's previous choice, or none), so that the footstep
        plan node's next cycle is not left waiting.
        """
        t = stamp_ns * 1e-9
        self.held += 1
        sample = self._hold_sample(stamp_ns)
        self.predicted = np.column_stack(
            [sample.positions_now[0, :2], np.zeros(2), sample.positions_now[1, :2]]
        )
        reference = reference_to_cdr(sample)
        offset = self.walk.offset_ns
        if plan is not None:
            footsteps = chosen_footsteps_to_cdr(
                plan, np.zeros((0, 2)), stamp_ns + offset, time_offset_ns=offset
            )
        elif len(self.last_outputs) == 2 and self.last_outputs[1] is not None:
            footsteps = restamp(self.last_outputs[1], stamp_ns + offset)
        else:
            footsteps = None
        self.last_outputs = (reference, footsteps)
        self.pub_reference.publish(reference)
        if footsteps is not None:
            self.pub_footsteps.publish(footsteps)
        self.health.end_cycle(t)
        self.health.error(
            t,
            f"cycle {t:.3f} s: {reason}; reference held",
            {"fault": fault, "qp_failures": self.failures, "held_references": self.held},
            key=f"hold:{fault}",
        )

    def publish_visuals(self, t_ns: int, state, solution, footsteps: Path) -> None:
        """Planned ZMP over the horizon and the RViz markers."""
        cfg = self.config
        ros_ns = self.walk.ros_ns(t_ns)
        delta_ns = self.delta_ns
        self.pub_zmp_plan.publish(
            encode_path(
                ros_ns,
                WORLD_FRAME,
                [
                    (ros_ns + (i + 1) * delta_ns, WORLD_FRAME, x, y)
                    for i, (x, y) in enumerate(solution.zmp_trajectory_in_world.tolist())
                ],
            )
        )
        xu = divergent_component(state, cfg.eta)
        self.pub_markers.publish(
            gait_markers(
                ros_ns * 1e-9,
                footsteps,
                state[:, 0],
                state[:, 2],
                xu,
                (cfg.footprint_x_m, cfg.footprint_y_m),
                self.region,
                cfg.com_height_m,
            )
        )


def check_yaws(yaws: np.ndarray | None, field: str = "sole_yaws_rad") -> None:
    """Raise unless every sole yaw (or yaw rate) of a reference is finite.

    Raises:
        StateError: a value not finite (nothing non-finite leaves the node), naming `field`.

    """
    if yaws is not None and not np.isfinite(yaws).all():
        raise StateError(field, yaws.tolist(), "not finite")


def main(args: list[str] | None = None) -> int:
    """Console script ``gait_generator_node``; SIGINT and SIGTERM deactivate it first."""
    return run_managed(GaitGeneratorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())

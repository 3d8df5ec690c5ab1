"""gait_generator_node: IS-MPC every delta, on the adapted timing.

Each cycle it takes ``adapted_timing`` and ``com_state`` of t_k, lands the swing foot when the
plan says a footstep has landed, runs IS-MPC, moves the swing foot, and publishes ``reference``
(CoM, ZMP and both soles at t_k and t_{k+1}, trajectory_msgs/MultiDOFJointTrajectory), the
chosen ``footsteps`` (nav_msgs/Path), the planned ZMP over the horizon (``planned_zmp``), RViz
``markers`` and ``/diagnostics``. The ZMP is the controller's own state (integrated from its
commands); the CoM is measured.
"""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PolygonStamped
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from ismpc_ros.core.errors import IsmpcError
from ismpc_ros.core.footsteps import LEFT, RIGHT
from ismpc_ros.core.gait import GaitSchedule
from ismpc_ros.core.gait_generator import GaitGenerator
from ismpc_ros.core.lip import LipModel, divergent_component
from ismpc_ros.core.simulation import initial_state, standing_feet
from msg_adapters.cdr import encode_path
from msg_adapters.outputs import (
    chosen_footsteps_to_cdr,
    chosen_footsteps_to_path,
    diagnostics,
    gait_markers,
    polygon_to_region,
)
from msg_adapters.plans import WORLD_FRAME
from msg_adapters.references import ReferenceSample, reference_to_cdr
from msg_adapters.stamps import seconds_to_ns, serialized_stamp_ns
from msg_adapters.state import cdr_to_com_state

from .common import (
    CYCLE_QOS,
    CycleInputs,
    CycleTimer,
    TimedPlanDecoder,
    declare_robot_config,
    run,
)


class GaitGeneratorNode(Node):
    """IS-MPC and the feet, one cycle per adapted timing received."""

    def __init__(self) -> None:
        super().__init__("gait_generator_node")
        self.config = declare_robot_config(self)
        self.declare_parameter("markers_every", 10)  # cycles between RViz updates
        self.markers_every = max(1, int(self.get_parameter("markers_every").value))
        start = GaitSchedule.standing_start(self.config, first_support_side=RIGHT)
        self.gait = GaitGenerator(self.config, standing_feet(start), RIGHT)
        self.lip = LipModel(self.config.eta, self.config.mass_kg)
        # the controller's ZMP, integrated from its commands; it starts where the plant's does
        self.zmp = initial_state(self.config)[:, 2].copy()
        self.delta_ns = seconds_to_ns(self.config.sampling_time_s)
        self.inputs = CycleInputs(("plan", "state"))
        self.timer = CycleTimer(self.config.sampling_time_s)
        self.last_cycle_ns: int | None = None
        self.last_outputs: tuple = ()
        self.region: tuple[float, float, float, float] | None = None
        self.failures = 0
        self.pub_reference = self.create_publisher(MultiDOFJointTrajectory, "reference",
                                                   CYCLE_QOS)
        self.pub_footsteps = self.create_publisher(Path, "footsteps", CYCLE_QOS)
        self.pub_zmp_plan = self.create_publisher(Path, "planned_zmp", 10)
        self.pub_markers = self.create_publisher(MarkerArray, "markers", 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(Path, "adapted_timing", self.on_plan, CYCLE_QOS, raw=True)
        # the candidates of t_k come ahead of the state: decoding them and building IS-MPC's
        # per-plan cache then takes that work off the cycle whenever STA keeps the timing
        self.create_subscription(Path, "candidate_timing", self.on_candidates, CYCLE_QOS,
                                 raw=True)
        self.decoder = TimedPlanDecoder()
        self.create_subscription(Odometry, "com_state", self.on_state, CYCLE_QOS, raw=True)
        self.create_subscription(PolygonStamped, "feasibility_region", self.on_region,
                                 CYCLE_QOS)

    def on_plan(self, msg: bytes) -> None:
        """Timing of cycle t_k (serialized: decoded only when it changed)."""
        stamp = TimedPlanDecoder.stamp_ns(msg)
        if stamp == self.last_cycle_ns and self.last_outputs:
            for pub, out in zip((self.pub_reference, self.pub_footsteps), self.last_outputs):
                if out is not None:
                    pub.publish(out)  # resent upstream: ours was lost
            return
        self.inputs.offer("plan", stamp, msg)
        self.process()

    def on_candidates(self, msg: bytes) -> None:
        """Prepare for the timing of t_k before it comes: decode it, build the plan cache."""
        if self.last_cycle_ns is not None and TimedPlanDecoder.stamp_ns(msg) <= self.last_cycle_ns:
            return
        try:
            self.gait.prepare(self.decoder.decode(msg))
        except IsmpcError:
            pass  # the adapted timing of this cycle is what counts, and is checked then

    def on_state(self, msg: bytes) -> None:
        """Measured CoM state of cycle t_k."""
        self.inputs.offer("state", serialized_stamp_ns(msg), msg)
        self.process()

    def on_region(self, msg: PolygonStamped) -> None:
        """F_est of the STA node, for the markers."""
        self.region = polygon_to_region(msg)

    def process(self) -> None:
        """Run every complete cycle newer than the last one."""
        for stamp, got in self.inputs.complete():
            if self.last_cycle_ns is None or stamp > self.last_cycle_ns:
                self.cycle(stamp, got)
        if self.last_cycle_ns is not None:
            self.inputs.drop_before(self.last_cycle_ns)

    def cycle(self, stamp_ns: int, got: dict) -> None:
        """IS-MPC at t_k; on failure the ZMP is held and the failure reported."""
        self.timer.start()
        cfg = self.config
        t = stamp_ns * 1e-9
        self.last_cycle_ns = stamp_ns
        try:
            plan = self.decoder.decode(got["plan"])
            _, com, com_velocity = cdr_to_com_state(got["state"])
        except IsmpcError as exc:
            self.get_logger().error(f"cycle {t:.3f} s: unusable input ({exc}); ZMP held")
            self.publish_hold(stamp_ns, None, None)
            return
        if int(plan.sides[1]) != self.gait.support_side:
            self.gait.land()  # the footstep of the previous cycle's target has landed
        state = np.array([[com[0], com_velocity[0], self.zmp[0]],
                          [com[1], com_velocity[1], self.zmp[1]]])
        solution = self.gait.solve(t, plan, state)
        if not solution.found:
            self.failures += 1
            self.get_logger().error(f"cycle {t:.3f} s: IS-MPC failed ({solution.status}); "
                                    "ZMP held")
            self.publish_hold(stamp_ns, state, plan)
            return
        feet_now = {side: self.gait.feet[side].copy() for side in (LEFT, RIGHT)}
        self.gait.advance_swing(t, plan, solution)
        velocity = solution.zmp_velocity_mps
        zmp_next = self.zmp + cfg.sampling_time_s * velocity
        next_state = self.lip.step(state, velocity, cfg.sampling_time_s)
        sample = self._sample(stamp_ns, state, next_state, velocity, feet_now)
        reference = reference_to_cdr(sample)
        self.pub_reference.publish(reference)
        chosen = solution.footsteps_in_world[:max(solution.num_footsteps_in_horizon, 1)]
        footsteps = chosen_footsteps_to_cdr(plan, chosen, stamp_ns)
        self.pub_footsteps.publish(footsteps)
        self.last_outputs = (reference, footsteps)
        self.zmp = zmp_next
        self.timer.stop()
        k = stamp_ns // self.delta_ns
        if k % self.markers_every == 0:
            self.publish_visuals(stamp_ns, state, solution,
                                 chosen_footsteps_to_path(plan, chosen, t))
        if k % 20 == 0:
            values = dict(self.timer.summary())
            values.update({"qp_status": solution.status, "qp_failures": self.failures,
                           "qp_solve_us": round(solution.solve_time_s * 1e6, 1),
                           "footsteps_in_horizon": solution.num_footsteps_in_horizon})
            self.pub_diag.publish(diagnostics("gait_generator_node", t, True, "ok", values))

    def _sample(self, stamp_ns, state, next_state, velocity, feet_now) -> ReferenceSample:
        z = self.config.com_height_m
        feet_next = {side: self.gait.feet[side] for side in (LEFT, RIGHT)}
        swing_velocity = self.gait.swing.velocity
        now = np.array([[state[0, 0], state[1, 0], z], [state[0, 2], state[1, 2], 0.0],
                        feet_now[LEFT], feet_now[RIGHT]])
        nxt = np.array([[next_state[0, 0], next_state[1, 0], z],
                        [next_state[0, 2], next_state[1, 2], 0.0],
                        feet_next[LEFT], feet_next[RIGHT]])
        vel_feet = {side: (swing_velocity if side == self.gait.swing_side else np.zeros(3))
                    for side in (LEFT, RIGHT)}
        v_now = np.array([[state[0, 1], state[1, 1], 0.0], [velocity[0], velocity[1], 0.0],
                          vel_feet[LEFT], vel_feet[RIGHT]])
        v_next = np.array([[next_state[0, 1], next_state[1, 1], 0.0],
                           [velocity[0], velocity[1], 0.0], vel_feet[LEFT], vel_feet[RIGHT]])
        return ReferenceSample(stamp_ns, self.config.sampling_time_s, now, v_now, nxt, v_next)

    def publish_hold(self, stamp_ns: int, state, plan) -> None:
        """Degrade gracefully: keep the ZMP where it is for this cycle."""
        z = self.config.com_height_m
        com = state[:, 0] if state is not None else self.zmp
        com_velocity = state[:, 1] if state is not None else np.zeros(2)
        feet = [self.gait.feet[LEFT], self.gait.feet[RIGHT]]
        now = np.array([[com[0], com[1], z], [self.zmp[0], self.zmp[1], 0.0], *feet])
        vel = np.array([[com_velocity[0], com_velocity[1], 0.0], [0.0, 0.0, 0.0],
                        [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
        sample = ReferenceSample(stamp_ns, self.config.sampling_time_s, now, vel, now.copy(),
                                 vel.copy())
        reference = reference_to_cdr(sample)
        footsteps = (chosen_footsteps_to_cdr(plan, np.zeros((0, 2)), stamp_ns)
                     if plan is not None else None)
        self.last_outputs = (reference, footsteps)
        self.pub_reference.publish(reference)
        if footsteps is not None:
            self.pub_footsteps.publish(footsteps)
        self.timer.stop()
        values = dict(self.timer.summary())
        values["qp_failures"] = self.failures
        self.pub_diag.publish(diagnostics("gait_generator_node", stamp_ns * 1e-9, False,
                                          "IS-MPC infeasible: ZMP held", values))

    def publish_visuals(self, t_ns: int, state, solution, footsteps: Path) -> None:
        """Planned ZMP over the horizon and the RViz markers."""
        cfg = self.config
        t = t_ns * 1e-9
        delta_ns = self.delta_ns
        self.pub_zmp_plan.publish(encode_path(t_ns, WORLD_FRAME, [
            (t_ns + (i + 1) * delta_ns, WORLD_FRAME, x, y)
            for i, (x, y) in enumerate(solution.zmp_trajectory_in_world.tolist())]))
        xu = divergent_component(state, cfg.eta)
        self.pub_markers.publish(gait_markers(
            t, footsteps, state[:, 0], state[:, 2], xu, (cfg.footprint_x_m, cfg.footprint_y_m),
            self.region, cfg.com_height_m))


def main(args: list[str] | None = None) -> int:
    """Console script ``gait_generator_node``."""
    return run(GaitGeneratorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())

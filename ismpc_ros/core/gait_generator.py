"""The gait generator: IS-MPC plus the feet, one sampling interval at a time.

This is what the gait_generator node runs every delta and what the closed loop composes with the
footstep schedule, the timing adapter and the plant: it keeps the feet (the support foot on the
ground, the swing foot moving toward the footstep IS-MPC chose), solves IS-MPC for the plan it is
given, and gives the timing adapter the swing state it needs.
"""

from __future__ import annotations

import numpy as np

from .config import RobotConfig
from .footsteps import FootstepPlan
from .ismpc import IsMpc, MpcSolution
from .swing import SwingFoot


class GaitGenerator:
    """IS-MPC and the two feet of one walk."""

    def __init__(
        self,
        config: RobotConfig,
        feet_in_world: dict[int, np.ndarray],
        support_side: int,
        backend: str | None = None,
    ) -> None:
        self.config = config
        self.mpc = IsMpc(config, backend)
        #: position (x, y, z) of each foot by side (+1 left, -1 right) [m]
        self.feet = {side: np.asarray(p, dtype=float).copy() for side, p in feet_in_world.items()}
        #: yaw of each foot about the world z axis by side [rad] (0 until a walk turns)
        self.foot_yaws = dict.fromkeys(self.feet, 0.0)
        self.support_side = support_side
        self.swing = self._new_swing()
        self.last_solution: MpcSolution | None = None

    def _new_swing(self) -> SwingFoot:
        cfg = self.config
        speed = cfg.swing_velocity_max_mps if cfg.swing_profile == "speed_bound" else None
        side = -self.support_side
        return SwingFoot(self.feet[side], cfg.swing_height_m, speed, self.foot_yaws.get(side, 0.0))

    @property
    def swing_side(self) -> int:
        """Side of the foot that swings in the current step."""
        return -self.support_side

    @property
    def previous_target_in_world(self) -> tuple[float, float] | None:
        """x_f^{1|k-1}: the footstep of the last IS-MPC solution (None before the first)."""
        return None if self.last_solution is None else self.last_solution.first_footstep_in_world

    def land(self) -> np.ndarray:
        """The swing foot touches down where it is; it becomes the support foot."""
        side = self.swing_side
        self.swing.land(self.swing.position[:2])
        self.feet[side] = self.swing.position.copy()
        self.foot_yaws[side] = self.swing.yaw_rad
        self.support_side = side
        self.swing = self._new_swing()
        return self.feet[side]

    def prepare(self, plan: FootstepPlan, t_s: float | None = None) -> None:
        """Build IS-MPC's per-plan data ahead of the tick that will use this plan object.

        With t_s, that tick's state-independent part too (IsMpc.prepare).
        """
        self.mpc.prepare(plan, t_s)

    def solve(self, t_s: float, plan: FootstepPlan, state: np.ndarray) -> MpcSolution:
        """IS-MPC at t_s; remembers the solution when one is found."""
        solution = self.mpc.solve(t_s, plan, state)
        if solution.found:
            self.last_solution = solution
        return solution

    def advance_swing(self, t_s: float, plan: FootstepPlan, solution: MpcSolution) -> None:
        """Move the swing foot over [t_s, t_s + delta] toward the chosen footstep.

        Its yaw turns toward the footstep's planned yaw (the plan's: IS-MPC does not change
        orientations). When footstep j = 1 is no step (a finite plan's standing footstep, or no
        candidate at all) no foot swings: the foot stays on the ground where it is, at rest.
        """
        if not plan.next_is_step:
            self.swing.land(self.swing.position[:2])
            self.feet[self.swing_side] = self.swing.position.copy()
            self.foot_yaws[self.swing_side] = self.swing.yaw_rad
            return
        yaws = plan.yaws_in_world_rad
        self.swing.advance(
            t_s,
            t_s + self.config.sampling_time_s,
            float(plan.ds_end_times_s[1]),
            plan.next_landing_time_s,
            np.asarray(solution.first_footstep_in_world),
            0.0 if yaws is None else float(yaws[2]),
        )
        self.feet[self.swing_side] = self.swing.position.copy()
        self.foot_yaws[self.swing_side] = self.swing.yaw_rad

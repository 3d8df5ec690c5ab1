"""The gait reference's preview: what IS-MPC plans for the instants after t_{k+1}.

Every cycle the gait generator sends the reference of [t_k, t_{k+1}]: the state of t_k, the
LIP's prediction of t_{k+1} under the first ZMP velocity, the feet at both. The QP has solved
more than that: ZMP velocities over the whole horizon and the footsteps. When the next
reference comes late (a robot PC shared by several processes), a consumer that has only
[t_k, t_{k+1}] must hold or guess; with the preview it follows the plan the controller would
follow if the state went as predicted, which is what a receding-horizon controller plans for.

``preview_points`` continues the cycle from t_{k+1} for ``steps`` more periods:

- the CoM and ZMP by the exact LIP step under the solution's ZMP velocities u_{k+1}, ...;
- the swing foot by the same SwingFoot update the gait generator runs, toward the footstep
  IS-MPC chose (x_f^1), lifting at the end of the double support and landing at t_s^1; at the
  first instant at or after t_s^1 it lands where it is, as the gait generator lands it at the
  cycle that sees the next window;
- after that landing, the foot that supported becomes the swing foot of the following step
  (lift-off at its double support's end, landing at t_s^2 on x_f^2), when the plan has that
  step; otherwise (a plan that ends standing) both feet stay where they are.

No ROS; nothing here changes the gait generator's state (the swing foot is copied).
"""

from __future__ import annotations

import copy
import functools
from dataclasses import dataclass

import numpy as np

from .config import RobotConfig
from .footsteps import FootstepPlan
from .ismpc import MpcSolution
from .lip import LipModel
from .swing import SwingFoot

#: periods of the plan sent after t_{k+1} (NAO: 0.3 s, above the 80-230 ms stalls, p99, the
#: wall-clock graph showed on two loaded cores)
DEFAULT_PREVIEW_STEPS = 6


@dataclass(frozen=True)
class PreviewPoint:
    """One instant t_{k+1+j} of the preview (world frame).

    ``state`` is the LIP state (2, 3): rows x, y; columns CoM position [m], CoM velocity
    [m/s], ZMP position [m]. ``zmp_velocity_mps`` (2,) is the input held from this instant
    on. ``feet``/``feet_velocity`` map a side (+1 left, -1 right) to its (3,) position [m]
    and velocity [m/s]; ``feet_yaw_rad`` to its sole's yaw about the world z axis [rad],
    ``feet_yaw_rate_radps`` to that yaw's rate [rad/s] (the swing foot's; 0 on the ground).
    """

    t_s: float
    state: np.ndarray
    zmp_velocity_mps: np.ndarray
    feet: dict[int, np.ndarray]
    feet_velocity: dict[int, np.ndarray]
    feet_yaw_rad: dict[int, float]
    feet_yaw_rate_radps: dict[int, float]


@functools.lru_cache(maxsize=8)
def _transition(eta: float, mass_kg: float, delta_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The LIP's (A, b_input) over one period, computed once per robot."""
    a, b_input, _ = LipModel(eta, mass_kg).transition(delta_s)
    return a, b_input


def _new_swing(config: RobotConfig, position: np.ndarray, yaw_rad: float) -> SwingFoot:
    speed = config.swing_velocity_max_mps if config.swing_profile == "speed_bound" else None
    return SwingFoot(position, config.swing_height_m, speed, yaw_rad)


def preview_points(
    config: RobotConfig,
    t_s: float,
    next_state: np.ndarray,
    solution: MpcSolution,
    plan: FootstepPlan,
    feet_next: dict[int, np.ndarray],
    support_side: int,
    swing: SwingFoot,
    steps: int,
    foot_yaws: dict[int, float] | None = None,
) -> list[PreviewPoint]:
    """The instants t_{k+2} .. t_{k+1+steps} planned at t_k = t_s.

    Args:
        config: the robot.
        t_s: t_k [s].
        next_state: the LIP state (2, 3) of t_{k+1} (the reference's second point).
        solution: IS-MPC's solution of t_k (found).
        plan: the footstep window it was solved for.
        feet_next: each side's foot position (3,) at t_{k+1} [m] (the swing already moved).
        support_side: the support foot's side at t_k.
        swing: the swing foot at t_{k+1} (copied, never changed).
        steps: how many instants after t_{k+1} (0: none).
        foot_yaws: each side's sole yaw at t_{k+1} [rad] (None: 0, a straight walk); the
            swing foot turns toward its footstep's planned yaw as the gait generator turns it.

    """
    if steps <= 0 or not solution.found:
        return []
    delta = config.sampling_time_s
    a, b = _transition(config.eta, config.mass_kg, delta)
    velocities = solution.zmp_velocities_mps
    footsteps = solution.footsteps_in_world
    feet = {side: np.asarray(p, dtype=float).copy() for side, p in feet_next.items()}
    yaws = {side: float((foot_yaws or {}).get(side, 0.0)) for side in feet}
    planned_yaws = plan.yaws_in_world_rad
    foot = copy.copy(swing)  # its updates assign new arrays; these copies keep it apart
    foot.position, foot.velocity = swing.position.copy(), swing.velocity.copy()
    support = support_side
    stepping = plan.next_is_step
    step = 0  # footsteps landed inside the preview
    state = np.asarray(next_state, dtype=float).copy()
    points: list[PreviewPoint] = []
    for j in range(1, steps + 1):
        t_from = t_s + j * delta
        u = velocities[min(j, len(velocities) - 1)]
        state = state @ a.T + np.outer(u, b)  # the exact LIP step (LipModel.step)
        row = 2 + step  # the plan's row of the footstep the swing foot aims at
        if stepping and t_from >= float(plan.landing_times_s[row]) - 1e-9:
            # the footstep lands: its foot supports, the other one swings next (if any)
            foot.land(foot.position[:2])
            feet[-support] = foot.position.copy()
            yaws[-support] = foot.yaw_rad
            support = -support
            step += 1
            row += 1
            stepping = row < plan.landing_times_s.shape[0] and step < footsteps.shape[0]
            if stepping and plan.ends_standing and row >= plan.landing_times_s.shape[0] - 1:
                stepping = False  # the standing footstep is no step: the feet stay
            foot = _new_swing(config, feet[-support], yaws[-support])
        if stepping:
            foot.advance(
                t_from,
                t_from + delta,
                float(plan.ds_end_times_s[row - 1]),
                float(plan.landing_times_s[row]),
                footsteps[step],
                0.0 if planned_yaws is None else float(planned_yaws[row]),
            )
            feet[-support] = foot.position.copy()
            yaws[-support] = foot.yaw_rad
        velocity = {side: np.zeros(3) for side in feet}
        yaw_rate = dict.fromkeys(feet, 0.0)
        if stepping:
            velocity[-support] = foot.velocity.copy()
            yaw_rate[-support] = float(foot.yaw_rate_rad_s)
        points.append(
            PreviewPoint(
                t_from + delta,
                state.copy(),
                np.asarray(velocities[min(j + 1, len(velocities) - 1)], dtype=float).copy(),
                {side: p.copy() for side, p in feet.items()},
                velocity,
                dict(yaws),
                yaw_rate,
            )
        )
    return points

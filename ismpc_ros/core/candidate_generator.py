"""Candidate footsteps from a velocity command: the simple flat-ground planner of IS-MPC.

Steps have the constant candidate duration T_s and alternate sides. The command is a twist in the
robot's base frame: (vx, vy) [m/s] and the yaw rate omega [rad/s].

Orientations are planned first (doc/turning.md): theta_j = theta_{j-1} + dtheta, dtheta = omega T_s
clipped to the per-step rotation limit max_step_yaw_rad. Then the positions: the base point
between the feet, b_{j-1} = p_{j-1} + R(theta_{j-1}) (0, s_j ell / 2), moves over the step as a
body moving at the constant twist (v, dtheta / T_s) does,

    b_j = b_{j-1} + R(theta_{j-1}) E(dtheta) v T_s,
    E(dtheta) = [[sin dtheta, -(1 - cos dtheta)], [1 - cos dtheta, sin dtheta]] / dtheta,

and the footstep lands beside it, p_j = b_j + R(theta_j) (0, s_j ell / 2): a constant twist walks
a circle of radius |v| / omega. Without rotation (omega = 0 and theta_{j-1} = 0) this is the
straight planner of the paper, computed as before: p_j = p_{j-1} + v T_s + (0, s_j ell).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import RobotConfig
from .errors import PlanError


@dataclass(frozen=True)
class CandidateFootstep:
    """One candidate footstep: position in world [m], side (+1 left), timing [s], yaw [rad]."""

    x_m: float
    y_m: float
    side: int
    landing_time_s: float
    ds_end_time_s: float
    yaw_rad: float = 0.0


def twist_displacement(
    velocity_mps: tuple[float, float], yaw_step_rad: float, duration_s: float
) -> tuple[float, float]:
    """E(dtheta) v T: where a body at the constant twist (v, dtheta / T) is after T [m].

    In the body's frame at the start (x forward, y left); E -> identity as dtheta -> 0 (its
    series is used below 1e-4 rad, where the closed form would lose digits).
    """
    vx, vy = velocity_mps
    d = float(yaw_step_rad)
    if abs(d) < 1e-4:
        a = 1.0 - d * d / 6.0
        b = 0.5 * d - d**3 / 24.0
    else:
        a = math.sin(d) / d
        b = (1.0 - math.cos(d)) / d
    return duration_s * (a * vx - b * vy), duration_s * (b * vx + a * vy)


def yaw_step(config: RobotConfig, yaw_rate_rad_s: float) -> float:
    """dtheta = omega T_s clipped to +-max_step_yaw_rad [rad]."""
    limit = config.max_step_yaw_rad
    return min(max(yaw_rate_rad_s * config.step_duration_s, -limit), limit)


class VelocityFootstepGenerator:
    """Generate the footstep that follows a given one, for a twist in the base frame.

    velocity_mps = (vx, vy) [m/s] and yaw_rate_rad_s = omega [rad/s], both in the robot's base
    frame (the frame of the footstep the step starts from, x forward, y left).
    """

    def __init__(
        self,
        config: RobotConfig,
        velocity_mps: tuple[float, float] | None = None,
        yaw_rate_rad_s: float = 0.0,
    ):
        self._config = config
        self.velocity_mps = config.walk_velocity_mps if velocity_mps is None else velocity_mps
        self.yaw_rate_rad_s = yaw_rate_rad_s

    @property
    def velocity_mps(self) -> tuple[float, float]:
        """Current walking velocity command (vx, vy) in the robot's base frame [m/s]."""
        return self._velocity

    @velocity_mps.setter
    def velocity_mps(self, value: tuple[float, float]) -> None:
        vx, vy = (float(v) for v in value)
        if not (np.isfinite(vx) and np.isfinite(vy)):
            raise PlanError(f"velocity command ({vx}, {vy}) is not finite")
        self._velocity = (vx, vy)

    @property
    def yaw_rate_rad_s(self) -> float:
        """Current yaw rate command omega [rad/s] (positive: turn left)."""
        return self._yaw_rate

    @yaw_rate_rad_s.setter
    def yaw_rate_rad_s(self, value: float) -> None:
        wz = float(value)
        if not math.isfinite(wz):
            raise PlanError(f"yaw rate command {wz} rad/s is not finite")
        self._yaw_rate = wz

    def following(self, last: CandidateFootstep) -> CandidateFootstep:
        """The candidate footstep after `last`, on the other side, one step duration later."""
        cfg = self._config
        step_s = cfg.step_duration_s
        vx, vy = self._velocity
        side = -last.side
        landing = last.landing_time_s + step_s
        if self._yaw_rate == 0.0 and last.yaw_rad == 0.0:
            return CandidateFootstep(
                x_m=last.x_m + vx * step_s,
                y_m=last.y_m + vy * step_s + side * cfg.foot_separation_m,
                side=side,
                landing_time_s=landing,
                ds_end_time_s=landing + cfg.double_support_duration_s,
            )
        d_yaw = yaw_step(cfg, self._yaw_rate)
        yaw0 = last.yaw_rad
        yaw1 = yaw0 + d_yaw
        half = 0.5 * side * cfg.foot_separation_m
        c0, s0 = math.cos(yaw0), math.sin(yaw0)
        c1, s1 = math.cos(yaw1), math.sin(yaw1)
        dx, dy = twist_displacement((vx, vy), d_yaw, step_s)
        # base point beside `last`, moved by the twist, and the new footstep beside it
        bx = last.x_m - s0 * half + c0 * dx - s0 * dy
        by = last.y_m + c0 * half + s0 * dx + c0 * dy
        return CandidateFootstep(
            x_m=bx - s1 * half,
            y_m=by + c1 * half,
            side=side,
            landing_time_s=landing,
            ds_end_time_s=landing + cfg.double_support_duration_s,
            yaw_rad=yaw1,
        )

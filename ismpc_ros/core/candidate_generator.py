"""Candidate footsteps from a velocity command: the simple flat-ground planner of IS-MPC.

Steps have the constant candidate duration T_s, alternate sides, and advance by v T_s; the
lateral distance between consecutive footsteps is ell (plus v_y T_s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import RobotConfig
from .errors import PlanError


@dataclass(frozen=True)
class CandidateFootstep:
    """One candidate footstep: position in world [m], side (+1 left), timing [s]."""

    x_m: float
    y_m: float
    side: int
    landing_time_s: float
    ds_end_time_s: float


class VelocityFootstepGenerator:
    """Generate the footstep that follows a given one, for a velocity command (vx, vy) [m/s]."""

    def __init__(self, config: RobotConfig, velocity_mps: tuple[float, float] | None = None):
        self._config = config
        self.velocity_mps = config.walk_velocity_mps if velocity_mps is None else velocity_mps

    @property
    def velocity_mps(self) -> tuple[float, float]:
        """Current walking velocity command (vx, vy) in the world frame [m/s]."""
        return self._velocity

    @velocity_mps.setter
    def velocity_mps(self, value: tuple[float, float]) -> None:
        vx, vy = (float(v) for v in value)
        if not (np.isfinite(vx) and np.isfinite(vy)):
            raise PlanError(f"velocity command ({vx}, {vy}) is not finite")
        self._velocity = (vx, vy)

    def following(self, last: CandidateFootstep) -> CandidateFootstep:
        """The candidate footstep after `last`, on the other side, one step duration later."""
        cfg = self._config
        step_s = cfg.step_duration_s
        vx, vy = self._velocity
        side = -last.side
        landing = last.landing_time_s + step_s
        return CandidateFootstep(
            x_m=last.x_m + vx * step_s,
            y_m=last.y_m + vy * step_s + side * cfg.foot_separation_m,
            side=side,
            landing_time_s=landing,
            ds_end_time_s=landing + cfg.double_support_duration_s,
        )

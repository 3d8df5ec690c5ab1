"""Swing foot trajectories that follow the footstep chosen by IS-MPC.

Vertically the foot rises to the lift height at mid-swing and comes down to the ground at
landing. Horizontally there are two profiles:

- without a speed bound, a cubic from the current position and velocity to the target footstep,
  reached with zero velocity at the landing time (position and velocity stay continuous when the
  target or the landing time changes: the cubic is re-anchored at the current swing state);
- with a speed bound v_sw_max (what the closed loop uses), the foot moves toward the target at
  v_sw_max on each axis, waits above it, and moves faster only when the time left would not do
  otherwise. The time it still needs, max(|x_sw - x_f^1|, |y_sw - y_f^1|) / v_sw_max, is then
  exactly the eps_t of QP-STA in single support.

The foot's yaw goes from its lift-off yaw to the target footstep's yaw over the single support:
a cubic from the current yaw and yaw rate to the target's, reached at the landing time with zero
yaw rate (re-anchored at the current swing state like the horizontal cubic), the same for both
profiles. A walk without yaw keeps it at 0 throughout.

Whatever the timing, the foot state stays finite: a landing already past or a single support too
short to swing in puts the foot on its target; a landing or lift-off time that is not finite
(no landing planned, as at the end of a finite plan) or a non-finite target puts the foot down
where it is, at rest.
"""

from __future__ import annotations

import math

import numpy as np


def _cubic(p0: np.ndarray, v0: np.ndarray, p1: np.ndarray, duration_s: float, tau_s: float):
    """Cubic from (p0, v0) at 0 to (p1, 0) at duration; position and velocity at tau."""
    if duration_s <= 1e-9 or tau_s >= duration_s:
        return p1.copy(), np.zeros_like(p1)
    d = p1 - p0
    a2 = (3.0 * d - 2.0 * v0 * duration_s) / duration_s**2
    a3 = (-2.0 * d + v0 * duration_s) / duration_s**3
    pos = p0 + v0 * tau_s + a2 * tau_s**2 + a3 * tau_s**3
    vel = v0 + 2.0 * a2 * tau_s + 3.0 * a3 * tau_s**2
    return pos, vel


class SwingFoot:
    """State of the swinging foot in the world frame (x, y, z) [m] and its velocity [m/s]."""

    def __init__(
        self,
        position_in_world: np.ndarray,
        lift_height_m: float,
        max_speed_mps: float | None = None,
        yaw_rad: float = 0.0,
    ) -> None:
        self.position = np.asarray(position_in_world, dtype=float).copy()
        self.velocity = np.zeros(3)
        #: the sole's yaw about the world z axis [rad] and its rate [rad/s]
        self.yaw_rad = float(yaw_rad)
        self.yaw_rate_rad_s = 0.0
        self.lift_height_m = float(lift_height_m)
        #: horizontal speed bound per axis [m/s]; None selects the cubic profile
        self.max_speed_mps = max_speed_mps

    def advance(
        self,
        t_from_s: float,
        t_to_s: float,
        liftoff_time_s: float,
        landing_time_s: float,
        target_xy: np.ndarray,
        target_yaw_rad: float = 0.0,
    ) -> None:
        """Move the foot from t_from to t_to [s] toward target_xy [m], landing at landing_time.

        Lift-off is at liftoff_time_s (the end of the double support) [s]; the yaw turns to
        target_yaw_rad [rad] by the landing. Degenerate inputs degrade as the module says; the
        state is never non-finite.
        """
        target = np.asarray(target_xy, dtype=float).reshape(-1)[:2]
        timing = (t_from_s, t_to_s, liftoff_time_s, landing_time_s)
        if not (
            all(math.isfinite(float(v)) for v in timing)
            and target.shape == (2,)
            and np.isfinite(target).all()
            and math.isfinite(float(target_yaw_rad))
        ):
            # no landing to time (or nothing to aim at): the foot goes down where it is
            here = self.position[:2] if np.isfinite(self.position[:2]).all() else np.zeros(2)
            self.land(here, self.yaw_rad if math.isfinite(self.yaw_rad) else 0.0)
            return
        yaw_target = float(target_yaw_rad)
        self._advance(
            float(t_from_s), float(t_to_s), float(liftoff_time_s), float(landing_time_s), target
        )
        if yaw_target != 0.0 or self.yaw_rad != 0.0:
            self._turn(
                float(t_from_s),
                float(t_to_s),
                float(liftoff_time_s),
                float(landing_time_s),
                yaw_target,
            )
        if not (
            np.isfinite(self.position).all()
            and np.isfinite(self.velocity).all()
            and math.isfinite(self.yaw_rad)
            and math.isfinite(self.yaw_rate_rad_s)
        ):
            # an overflow of an absurd state: the foot is put on its target
            self.land(target, yaw_target)

    def _turn(
        self,
        t_from_s: float,
        t_to_s: float,
        liftoff_time_s: float,
        landing_time_s: float,
        target_yaw_rad: float,
    ) -> None:
        """The yaw's cubic over [t_from, t_to] toward the target yaw, reached at landing."""
        start = max(t_from_s, liftoff_time_s)
        if t_to_s <= start:
            return  # on the ground in double support: the sole does not turn
        if t_from_s >= landing_time_s or landing_time_s - start <= 1e-9:
            self.yaw_rad, self.yaw_rate_rad_s = target_yaw_rad, 0.0
            return
        yaw, rate = _cubic(
            np.array([self.yaw_rad]),
            np.array([self.yaw_rate_rad_s]),
            np.array([target_yaw_rad]),
            landing_time_s - start,
            t_to_s - start,
        )
        self.yaw_rad, self.yaw_rate_rad_s = float(yaw[0]), float(rate[0])

    def _advance(
        self,
        t_from_s: float,
        t_to_s: float,
        liftoff_time_s: float,
        landing_time_s: float,
        target: np.ndarray,
    ) -> None:
        start = max(t_from_s, liftoff_time_s)
        if t_to_s <= start:
            return  # still in double support: the foot stays on the ground
        if t_from_s >= landing_time_s or landing_time_s - start <= 1e-9:
            # landed, or a single support too short to swing in: the foot is on its target
            self.land(target)
            return
        remaining = landing_time_s - start
        tau = t_to_s - start
        if self.max_speed_mps is None:
            xy, vxy = _cubic(self.position[:2], self.velocity[:2], target, remaining, tau)
        else:
            moving = min(tau, remaining)
            gap = target - self.position[:2]
            speed = np.maximum(self.max_speed_mps, np.abs(gap) / remaining)
            step = np.clip(gap, -speed * moving, speed * moving)
            xy = self.position[:2] + step
            vxy = step / tau
        mid = 0.5 * (liftoff_time_s + landing_time_s)
        z0 = np.array([self.position[2]])
        vz0 = np.array([self.velocity[2]])
        if start < mid:
            up_duration = mid - start
            if tau <= up_duration:
                z, vz = _cubic(z0, vz0, np.array([self.lift_height_m]), up_duration, tau)
            else:
                z, vz = _cubic(
                    np.array([self.lift_height_m]),
                    np.zeros(1),
                    np.zeros(1),
                    landing_time_s - mid,
                    tau - up_duration,
                )
        else:
            z, vz = _cubic(z0, vz0, np.zeros(1), remaining, tau)
        self.position = np.array([xy[0], xy[1], z[0]])
        self.velocity = np.array([vxy[0], vxy[1], vz[0]])

    def land(self, target_xy: np.ndarray, yaw_rad: float | None = None) -> None:
        """Put the foot on the ground at the target (at yaw_rad [rad]; None: its own yaw)."""
        self.position = np.array([target_xy[0], target_xy[1], 0.0])
        self.velocity = np.zeros(3)
        if yaw_rad is not None:
            self.yaw_rad = float(yaw_rad)
        self.yaw_rate_rad_s = 0.0

"""Checks of inputs against the running walk: an external plan, a velocity command, a state.

An input from outside (another node's footstep plan, a ``cmd_vel``, a measured CoM state) is
checked here before it reaches the schedule or the controllers, so that the walk refuses it
whole with a reason that names the offending field and value, instead of failing later in a
solver or in a message that no node can decode. The rules follow what the controllers assume:

- footstep positions obey the kinematic constraint (3) of IS-MPC between consecutive
  footsteps, as ismpc.py states it (y points left, s_j = +1 for a left footstep), in the frame
  of footstep j-1 ((dx, dy) = R(theta_{j-1})^T (p^j - p^{j-1})):
  |dx| <= d_a,x / 2 and |dy - s_j ell| <= d_a,y / 2;
- footstep orientations turn by at most max_step_yaw_rad from one footstep to the next;
- steps last within [T_s_min, T_s_max], the limits of STA;
- a plan follows the schedule as GaitSchedule.merge() makes it (restated footsteps skipped,
  the current target kept or re-targeted, sides alternating, double supports within steps).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .candidate_generator import CandidateFootstep, twist_displacement, yaw_step
from .config import RobotConfig
from .errors import PlanError, StateError
from .footsteps import LEFT, RIGHT, side_name, wrap_angle
from .gait import GaitSchedule

#: tolerance of the kinematic limits [m] (rounding of positions that sit on the limit)
KINEMATIC_TOLERANCE_M = 1e-6
#: tolerance of the timing limits [s] (stamps travel as whole nanoseconds)
TIMING_TOLERANCE_S = 1e-6
#: a CoM farther from the support foot than this many divergence thresholds is absurd
ABSURD_COM_DISTANCE_FACTOR = 4.0
#: a CoM faster than this is absurd [m/s]: five times a sprinting human, some fifty times the
#: walking speed of the robots here, yet far below what a corrupted message looks like
MAX_COM_SPEED_MPS = 10.0

#: tolerance of the per-step rotation limit [rad]
YAW_TOLERANCE_RAD = 1e-6

_FIELDS = ("x_m", "y_m", "landing_time_s", "ds_end_time_s", "yaw_rad")


def check_plan_against_window(
    config: RobotConfig,
    schedule: GaitSchedule,
    t_s: float,
    footsteps: Sequence[CandidateFootstep],
    in_double_support: bool,
) -> None:
    """Refuse an external plan that set_candidates(keep_next=True) would make unwalkable.

    The footsteps are about to be given to schedule.set_candidates(footsteps, keep_next=True)
    at time t_s [s]. The plan is read as set_candidates reads it (GaitSchedule.merge):
    footsteps landing no later than the kept current target restate it and are skipped; a
    first footstep on the kept target's side re-targets the swing; from rest the plan resumes
    the walk. Then, in this order, each footstep that would become a new candidate must

    1. be finite, with side +-1 and a double support that ends after its landing;
    2. land after t_s (a stamp <= t_s is in the past), and the plan must hold one such;
    3. follow as merge() requires (increasing stamps, alternating sides, each double support
       over by the next landing);
    4. lie within n max(d_a,x, ell + d_a,y) of the support foot, n its number of steps from it
       (twice what the kinematic limits allow: anything farther is absurd, e.g. another frame);
    5. leave the current step enough time: when it is the first candidate (no target kept, or
       re-targeted), land after the current double support (in_double_support), at least
       T_s_min after the support's touch-down and at most T_s_max after t_s (a re-targeted
       swing lands by T_s_max after the touch-down, merge() says); from rest, land no sooner
       than 2 T_s after t_s: the ZMP region stays on the midpoint until T_s before the first
       landing, and the CoM, at rest anywhere in that region, needs a step's time to start
       toward the support foot (IS-MPC is infeasible at once otherwise when the CoM rests
       toward the swing foot);
    6. end a step of [T_s_min, T_s_max] after the candidate before it;
    7. turn by at most max_step_yaw_rad from the footstep before it;
    8. obey the kinematic limits relative to the footstep before it, in its frame.

    Raises:
        PlanError: naming the footstep (its index in `footsteps`), the field and the value.

    """
    if not math.isfinite(t_s):
        raise PlanError(f"time t_s = {t_s!r} is not finite")
    footsteps = list(footsteps)
    if not footsteps:
        raise PlanError("the plan holds no footstep")
    for i, fs in enumerate(footsteps):
        for name in _FIELDS:
            value = getattr(fs, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or (not math.isfinite(value))
            ):
                raise PlanError(f"{name} = {value!r} is not a finite number", i)
        if fs.side not in (LEFT, RIGHT):
            raise PlanError(f"side = {fs.side!r} is neither +1 (left) nor -1 (right)", i)
        if fs.ds_end_time_s < fs.landing_time_s:
            raise PlanError(
                f"ds_end_time_s = {fs.ds_end_time_s:.6f} s comes before its "
                f"landing_time_s = {fs.landing_time_s:.6f} s",
                i,
            )

    upcoming = schedule.upcoming
    kept = upcoming[0] if upcoming and not schedule.next_is_standing else None
    restated_until = kept.landing_time_s if kept is not None else -math.inf
    for i, fs in enumerate(footsteps):
        if fs.landing_time_s <= t_s and fs.landing_time_s > restated_until:
            raise PlanError(
                f"landing_time_s = {fs.landing_time_s:.6f} s is not after "
                f"t = {t_s:.6f} s (in the past)",
                i,
            )
    if all(fs.landing_time_s <= restated_until for fs in footsteps):
        raise PlanError(
            f"every footstep lands by {restated_until:.6f} s, the landing of the "
            "current target: the plan restates what is committed and holds "
            "nothing to follow"
        )

    merged = schedule.merge(footsteps, keep_next=True)
    support = merged.support
    candidates = merged.candidates
    first_new = merged.num_kept
    reach_m = max(config.admissible_x_m, config.foot_separation_m + config.admissible_y_m)
    for k, i in enumerate(merged.indices):
        fs = candidates[first_new + k]
        steps = first_new + k + 1
        distance = math.hypot(fs.x_m - support.x_m, fs.y_m - support.y_m)
        if distance > steps * reach_m:
            raise PlanError(
                f"(x_m, y_m) = ({fs.x_m:.6g}, {fs.y_m:.6g}) m lies {distance:.6g} m "
                f"from the support foot, farther than {steps} step(s) x "
                f"{reach_m:g} m: absurd",
                i,
            )

    t_min, t_max = config.step_duration_min_s, config.step_duration_max_s
    tol = TIMING_TOLERANCE_S
    for k, i in enumerate(merged.indices):
        j = first_new + k  # candidate index: footstep j + 1 of the window
        fs = candidates[j]
        landing = fs.landing_time_s
        if j == 0 and merged.resumed:
            if support.landing_time_s < t_s + config.step_duration_s - tol:
                raise PlanError(
                    f"landing_time_s = {landing:.6f} s: the robot stands, and its first step "
                    f"lands no sooner than 2 T_s = {2.0 * config.step_duration_s:g} s after "
                    f"t = {t_s:.6f} s (T_s for the CoM to leave the midpoint of the feet, T_s "
                    "for the step)",
                    i,
                )
        elif j == 0:
            current_ds_end = schedule.support.ds_end_time_s
            if in_double_support and landing <= current_ds_end:
                raise PlanError(
                    f"landing_time_s = {landing:.6f} s comes before the current "
                    f"double support ends ({current_ds_end:.6f} s)",
                    i,
                )
            touchdown = merged.support_touchdown_time_s
            if landing - touchdown < t_min - tol:
                raise PlanError(
                    f"landing_time_s = {landing:.6f} s ends the current step "
                    f"{landing - touchdown:.6f} s after the touch-down at "
                    f"{touchdown:.6f} s, shorter than T_s_min = {t_min:g} s",
                    i,
                )
            asked = footsteps[i].landing_time_s  # merge() may land a re-target sooner
            if asked - t_s > t_max + tol:
                raise PlanError(
                    f"landing_time_s = {asked:.6f} s is {asked - t_s:.6f} s "
                    f"after t = {t_s:.6f} s, beyond T_s_max = {t_max:g} s",
                    i,
                )
        else:
            duration = landing - candidates[j - 1].landing_time_s
            if not t_min - tol <= duration <= t_max + tol:
                raise PlanError(
                    f"landing_time_s = {landing:.6f} s makes a step of "
                    f"{duration:.6f} s, outside [T_s_min, T_s_max] = "
                    f"[{t_min:g}, {t_max:g}] s",
                    i,
                )

    half_x, half_y = 0.5 * config.admissible_x_m, 0.5 * config.admissible_y_m
    ell = config.foot_separation_m
    yaw_limit = config.max_step_yaw_rad
    for k, i in enumerate(merged.indices):
        j = first_new + k
        fs = candidates[j]
        before = candidates[j - 1] if j > 0 else support
        turn = wrap_angle(fs.yaw_rad - before.yaw_rad)
        if abs(turn) > yaw_limit + YAW_TOLERANCE_RAD:
            raise PlanError(
                f"yaw_rad = {fs.yaw_rad:.6g} rad turns by {turn:.6g} rad from the footstep "
                f"before it, beyond max_step_yaw_rad = {yaw_limit:g} rad",
                i,
            )
        dx = fs.x_m - before.x_m
        dy = fs.y_m - before.y_m
        if before.yaw_rad != 0.0:  # in the frame of the footstep before it
            c, s = math.cos(before.yaw_rad), math.sin(before.yaw_rad)
            dx, dy = c * dx + s * dy, c * dy - s * dx
        lateral = dy
        dy -= fs.side * ell
        if abs(dx) > half_x + KINEMATIC_TOLERANCE_M:
            raise PlanError(
                f"x_m = {fs.x_m:.6g} m: a step of dx = {dx:.6g} m from the "
                f"footstep before it, beyond +-d_a,x / 2 = {half_x:g} m",
                i,
            )
        if abs(dy) > half_y + KINEMATIC_TOLERANCE_M:
            raise PlanError(
                f"y_m = {fs.y_m:.6g} m: a {side_name(fs.side)} step of dy = "
                f"{lateral:.6g} m from the footstep before it, off the "
                f"nominal {fs.side * ell:g} m by {dy:.6g} m, beyond +-d_a,y / 2 = "
                f"{half_y:g} m",
                i,
            )


def _velocity_limits_mps(config: RobotConfig) -> tuple[float, float]:
    """(vx_max, vy_max) [m/s] that VelocityFootstepGenerator steps keep within the kinematics.

    Its footstep j follows j - 1 by dx = vx T_s and dy = vy T_s + s_j ell (world frame, y
    left, s_j = +1 left). The kinematic constraint (3), |dx| <= d_a,x / 2 and
    |dy - s_j ell| <= d_a,y / 2, then reads |vx| <= d_a,x / (2 T_s), |vy| <= d_a,y / (2 T_s).
    """
    step_s = config.step_duration_s
    return 0.5 * config.admissible_x_m / step_s, 0.5 * config.admissible_y_m / step_s


def clamp_velocity(
    config: RobotConfig, velocity_mps: tuple[float, float]
) -> tuple[tuple[float, float], bool]:
    """Clamp a walking velocity (vx, vy) [m/s] (world frame) to what the kinematics allow.

    The velocity footstep generator places every footstep one candidate duration T_s after the
    one before it, dx = vx T_s ahead and dy = vy T_s + s_j ell to the side (y left, s_j = +1
    for a left footstep). IS-MPC's kinematic constraint (3) admits |dx| <= d_a,x / 2 and
    |dy - s_j ell| <= d_a,y / 2, so each axis is clamped on its own to

        |vx| <= d_a,x / (2 T_s),    |vy| <= d_a,y / (2 T_s)

    (_velocity_limits_mps). Every candidate step is then kinematically admissible, with no room
    left for IS-MPC's footstep adaptation when a component sits on its limit.

    Returns:
        ((vx, vy) clamped [m/s], True when a component was changed).

    Raises:
        PlanError: a component is not a finite number.

    """
    vx, vy = _velocity_components(velocity_mps)
    vx_max, vy_max = _velocity_limits_mps(config)
    clamped = (min(max(vx, -vx_max), vx_max), min(max(vy, -vy_max), vy_max))
    return clamped, clamped != (vx, vy)


def _velocity_components(velocity_mps: tuple[float, float]) -> tuple[float, float]:
    """(vx, vy) as finite floats [m/s].

    Raises:
        PlanError: not two numbers, or one not finite.

    """
    try:
        vx, vy = (float(v) for v in velocity_mps)
    except (TypeError, ValueError) as exc:
        raise PlanError(f"velocity command {velocity_mps!r} is not two numbers: {exc}") from None
    if not (math.isfinite(vx) and math.isfinite(vy)):
        raise PlanError(f"velocity command (vx, vy) = ({vx!r}, {vy!r}) m/s is not finite")
    return vx, vy


def clamp_command(
    config: RobotConfig, velocity_mps: tuple[float, float], yaw_rate_rad_s: float
) -> tuple[tuple[float, float], float, bool]:
    """Clamp a twist in the robot's base frame, (vx, vy) [m/s] and omega [rad/s], to the limits.

    The yaw rate first: |omega| <= max_step_yaw_rad / T_s (the per-step rotation limit). Without
    rotation the velocity is clamped as clamp_velocity does. With it, the generator's step in
    the frame of the footstep it starts from is (VelocityFootstepGenerator, doc/turning.md)

        w + h (-sin dtheta, 1 + cos dtheta),   w = E(dtheta) v T_s,  h = s_j ell / 2,

    so the kinematic constraint (3) holds on both sides iff |w_x| <= d_a,x / 2 - ell / 2
    |sin dtheta| and |w_y| <= d_a,y / 2 - ell / 2 (1 - cos dtheta): w is clamped to those
    (never below 0) and v = E^-1 w / T_s.

    Returns:
        ((vx, vy) [m/s], omega [rad/s], True when a component was changed).

    Raises:
        PlanError: a component is not a finite number.

    """
    try:
        wz = float(yaw_rate_rad_s)
    except (TypeError, ValueError) as exc:
        raise PlanError(f"yaw rate command {yaw_rate_rad_s!r} is not a number: {exc}") from None
    if not math.isfinite(wz):
        raise PlanError(f"yaw rate command omega = {wz!r} rad/s is not finite")
    step_s = config.step_duration_s
    d_yaw = yaw_step(config, wz)
    clamped_wz = d_yaw / step_s if d_yaw != wz * step_s else wz
    if clamped_wz == 0.0:
        velocity, changed = clamp_velocity(config, velocity_mps)
        return velocity, clamped_wz, changed or clamped_wz != wz
    vx, vy = _velocity_components(velocity_mps)
    half_ell = 0.5 * config.foot_separation_m
    limit_x = max(0.5 * config.admissible_x_m - half_ell * abs(math.sin(d_yaw)), 0.0)
    limit_y = max(0.5 * config.admissible_y_m - half_ell * (1.0 - math.cos(d_yaw)), 0.0)
    wx, wy = twist_displacement((vx, vy), d_yaw, step_s)
    cx, cy = min(max(wx, -limit_x), limit_x), min(max(wy, -limit_y), limit_y)
    if (cx, cy) == (wx, wy):
        return (vx, vy), clamped_wz, clamped_wz != wz
    # E = [[a, -b], [b, a]] T_s: E^-1 w from E applied to the unit vectors
    a, b = twist_displacement((1.0, 0.0), d_yaw, 1.0)
    norm = a * a + b * b
    velocity = ((a * cx + b * cy) / (norm * step_s), (a * cy - b * cx) / (norm * step_s))
    return velocity, clamped_wz, True


def check_com_state(
    config: RobotConfig,
    com_position_in_world: np.ndarray,
    com_velocity_in_world: np.ndarray,
    support_position_in_world: np.ndarray,
) -> None:
    """Refuse a CoM state that no walk can be in.

    Positions are (x, y) or (x, y, z) in the world frame [m], the velocity likewise [m/s]. The
    state is refused when any value is not finite, when the CoM lies horizontally farther from
    the support foot than ABSURD_COM_DISTANCE_FACTOR x divergence_threshold_m (the walk would
    count as failed at one threshold between CoM and ZMP, and the ZMP stays near the feet), or
    when the CoM moves faster than MAX_COM_SPEED_MPS.

    Raises:
        StateError: naming the field and its value.

    """
    arrays = {}
    for name, value in (
        ("com_position_in_world", com_position_in_world),
        ("com_velocity_in_world", com_velocity_in_world),
        ("support_position_in_world", support_position_in_world),
    ):
        try:
            array = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise StateError(name, value, "is not an array of numbers") from None
        if array.shape[0] < 2:
            raise StateError(name, array.tolist(), "needs at least (x, y)")
        if not np.isfinite(array).all():
            raise StateError(name, array.tolist(), "is not finite")
        arrays[name] = array
    com, velocity = arrays["com_position_in_world"], arrays["com_velocity_in_world"]
    support = arrays["support_position_in_world"]
    distance = math.hypot(float(com[0] - support[0]), float(com[1] - support[1]))
    limit = ABSURD_COM_DISTANCE_FACTOR * config.divergence_threshold_m
    if distance > limit:
        raise StateError(
            "com_position_in_world",
            com.tolist(),
            f"lies {distance:.6g} m from the support foot, beyond "
            f"{ABSURD_COM_DISTANCE_FACTOR:g} x divergence_threshold_m = {limit:g} m",
        )
    speed = float(np.linalg.norm(velocity))
    if speed > MAX_COM_SPEED_MPS:
        raise StateError(
            "com_velocity_in_world",
            velocity.tolist(),
            f"a speed of {speed:.6g} m/s, beyond {MAX_COM_SPEED_MPS:g} m/s",
        )

"""Footstep plans as nav_msgs/Path.

Two layouts:

- the **external footstep plan** (topic ``footstep_plan``, from another node): one pose per
  footstep, ``pose.header.stamp`` its landing time t_s^j, ``pose.header.frame_id`` its sole
  (``l_sole`` or ``r_sole``), positions in the Path's frame (the world). Double support lasts the
  fixed ratio T_ds / T_s of each step.
- the **timed plan** (topics ``candidate_timing`` and ``adapted_timing``): the window the
  controller uses, footsteps j = -1, 0, 1, ..., N, two poses each: the touch-down (stamp = start
  of the double support ramp, t_s^j) and the full support (stamp = end of the double support,
  t_s^j + T_ds^j), both at the footstep's position with its sole as frame_id. The Path's header
  stamp is the control cycle t_k.

Orientations: each pose's quaternion is the footstep's yaw theta_j about the world z axis
(doc/turning.md); a plan whose quaternions are all the identity is a straight plan (yaws None),
written and read as before. A quaternion must be finite, of unit norm (within
QUATERNION_NORM_TOLERANCE) and about z only (the sole flat: roll and pitch within
MAX_TILT_RAD); anything else is a PlanError naming the pose's orientation and its value. A
quaternion carries the yaw modulo 2 pi: the yaws read are unwrapped along the plan (each within
pi of the one before, the first in [-pi, pi)), so a consumer that keeps yaws of its own beyond
pi (a robot that has turned round) adds the multiple of 2 pi that matches them
(align_yaws).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path

from ismpc_ros.core.candidate_generator import CandidateFootstep
from ismpc_ros.core.errors import PlanError
from ismpc_ros.core.footsteps import LEFT, RIGHT, FootstepPlan, make_plan

from .cdr import CdrWriter, decode_path, encode_path
from .errors import MAX_ABS_SI_VALUE, MAX_STAMP_NS
from .stamps import checked_time_ns, ns_to_time, seconds_to_ns, seconds_to_time

SOLE_FRAMES = {LEFT: "l_sole", RIGHT: "r_sole"}
SIDES = {frame: side for side, frame in SOLE_FRAMES.items()}
WORLD_FRAME = "world"
#: how far a quaternion's norm may be from 1 (float32 arithmetic in another node is fine)
QUATERNION_NORM_TOLERANCE = 1e-4
#: the largest tilt of a sole's z axis from the vertical a quaternion may carry [rad]
MAX_TILT_RAD = 1e-3
#: the two poses of a timed plan's footstep carry one yaw, to this [rad]
POSE_YAW_TOLERANCE_RAD = 1e-9
_IDENTITY = (0.0, 0.0, 0.0, 1.0)
_TWO_PI = 2.0 * math.pi


def yaw_to_quaternion(yaw_rad: float) -> tuple[float, float, float, float]:
    """The quaternion (x, y, z, w) of a rotation by yaw_rad [rad] about z (identity at 0)."""
    if yaw_rad == 0.0:
        return _IDENTITY
    half = 0.5 * float(yaw_rad)
    return 0.0, 0.0, math.sin(half), math.cos(half)


def quaternion_yaw(quaternion: Sequence[float]) -> tuple[float | None, str]:
    """(yaw [rad] in [-pi, pi], "") of a flat unit quaternion (x, y, z, w), or (None, why not).

    Flat: a rotation about z only, i.e. the sole's z axis within MAX_TILT_RAD of the vertical
    (its tilt is 2 asin(sqrt(x^2 + y^2)) for a unit quaternion).
    """
    x, y, z, w = (float(v) for v in quaternion)
    if x == 0.0 and y == 0.0 and z == 0.0 and w == 1.0:
        return 0.0, ""
    if not all(math.isfinite(v) for v in (x, y, z, w)):
        return None, "not finite"
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not abs(norm - 1.0) <= QUATERNION_NORM_TOLERANCE:
        return None, f"norm {norm:.6g} is not 1 (a rotation needs a unit quaternion)"
    tilt = 2.0 * math.asin(min(math.hypot(x, y) / norm, 1.0))
    if not tilt <= MAX_TILT_RAD:
        return None, (
            f"roll/pitch of {tilt:.6g} rad: a footstep is flat (rotation about z only, "
            f"tilt within {MAX_TILT_RAD:g} rad)"
        )
    # 2 atan2(z, w) is in (-2 pi, 2 pi]: q and -q are one rotation
    return math.remainder(2.0 * math.atan2(z, w), _TWO_PI) if z != 0.0 else 0.0, ""


def unwrap_yaw(yaw_rad: float, near_rad: float) -> float:
    """yaw_rad plus the multiple of 2 pi that brings it within pi of near_rad [rad]."""
    return near_rad + (yaw_rad - near_rad + math.pi) % _TWO_PI - math.pi


def align_yaws(plan: FootstepPlan, index: int, yaw_rad: float) -> FootstepPlan:
    """The plan with every yaw shifted by the multiple of 2 pi that puts yaw `index` near yaw_rad.

    A decoded plan knows its yaws modulo 2 pi only (the module docstring); a consumer whose own
    yaw of footstep `index` (0 for j = -1) is yaw_rad [rad] aligns the plan with it. The plan
    itself when no shift is needed (a straight plan, or already aligned).
    """
    yaws = plan.yaws_in_world_rad
    if yaws is None:
        return plan
    turns = round((yaw_rad - float(yaws[index])) / _TWO_PI)
    if turns == 0:
        return plan
    return replace(plan, yaws_in_world_rad=yaws + turns * _TWO_PI)


def _unwrapped(yaws: list[float]) -> list[float] | None:
    """Quaternion yaws unwrapped along a plan (the first in [-pi, pi)); None if all are 0."""
    if not any(yaws):
        return None
    out = [unwrap_yaw(yaws[0], 0.0)]
    for yaw in yaws[1:]:
        out.append(unwrap_yaw(yaw, out[-1]))
    return out


def _pose_yaw(quaternion: Sequence[float], index: int | None, pose: int) -> float:
    """The yaw of pose `pose`'s orientation (footstep `index`).

    Raises:
        PlanError: naming the orientation, its value and why it is no footstep's.

    """
    yaw, reason = quaternion_yaw(quaternion)
    if yaw is None:
        shown = tuple(float(v) for v in quaternion)
        raise PlanError(f"poses[{pose}].pose.orientation (x, y, z, w) = {shown}: {reason}", index)
    return yaw


def _encode_yawed_path(
    stamp_ns: int, frame_id: str, poses: Sequence[tuple[int, str, float, float, float]]
) -> bytes:
    """A nav_msgs/Path of flat poses (stamp [ns], frame_id, x, y, yaw [rad]) at z = 0."""
    w = CdrWriter()
    w.header(stamp_ns, frame_id)
    w.u32(len(poses))
    for pose_stamp, pose_frame, x, y, yaw in poses:
        w.header(pose_stamp, pose_frame)
        w.doubles((float(x), float(y), 0.0, *yaw_to_quaternion(yaw)))
    return w.getvalue()


def encode_footstep_path(
    stamp_ns: int, frame_id: str, poses: Sequence[tuple[int, str, float, float, float]]
) -> bytes:
    """Serialized Path of poses (stamp [ns], frame_id, x, y, yaw [rad]).

    All yaws 0: encode_path's bytes (identity quaternions), as before yaws existed.
    """
    if any(pose[4] for pose in poses):
        return _encode_yawed_path(stamp_ns, frame_id, poses)
    return encode_path(stamp_ns, frame_id, [pose[:4] for pose in poses])


def side_of_frame(frame_id: str, index: int | None = None) -> int:
    """+1 for l_sole, -1 for r_sole.

    Raises:
        PlanError: any other frame.

    """
    try:
        return SIDES[frame_id]
    except KeyError:
        raise PlanError(f"frame_id {frame_id!r} is neither 'l_sole' nor 'r_sole'", index) from None


def _pose(x: float, y: float, stamp_ns: int, frame_id: str, yaw_rad: float = 0.0) -> PoseStamped:
    pose = PoseStamped()
    pose.header.stamp = ns_to_time(stamp_ns)
    pose.header.frame_id = frame_id
    pose.pose.position.x = float(x)
    pose.pose.position.y = float(y)
    o = pose.pose.orientation
    o.x, o.y, o.z, o.w = yaw_to_quaternion(yaw_rad)
    return pose


def plan_to_path(plan: FootstepPlan, cycle_time_s: float, frame_id: str = WORLD_FRAME) -> Path:
    """The timed plan message of a FootstepPlan at cycle t_k (yaws in the quaternions)."""
    path = Path()
    path.header.stamp = seconds_to_time(cycle_time_s)
    path.header.frame_id = frame_id
    for (x, y), side, start, end, yaw in zip(
        plan.positions_in_world.tolist(),
        plan.sides.tolist(),
        plan.landing_times_s.tolist(),
        plan.ds_end_times_s.tolist(),
        plan.yaws_rad.tolist(),
    ):
        frame = SOLE_FRAMES[int(side)]
        path.poses.append(_pose(x, y, seconds_to_ns(start), frame, yaw))
        path.poses.append(_pose(x, y, seconds_to_ns(end), frame, yaw))
    return path


def path_to_plan(path: Path) -> FootstepPlan:
    """The FootstepPlan of a timed plan message.

    Raises:
        PlanError: odd number of poses, fewer than two footsteps, mismatched pairs, bad frames,
            non-finite or huge values, non-increasing timestamps, an orientation that is not a
            flat unit quaternion, or two poses of a footstep with different yaws.
        MessageError: a stamp whose nanosec is not below 1e9, or out of range.

    """
    return _timed_plan(
        [
            (
                checked_time_ns(p.header.stamp, "poses[].header.stamp", signed=True),
                p.header.frame_id,
                p.pose.position.x,
                p.pose.position.y,
                (
                    p.pose.orientation.x,
                    p.pose.orientation.y,
                    p.pose.orientation.z,
                    p.pose.orientation.w,
                ),
            )
            for p in path.poses
        ]
    )


def _timed_plan(
    poses: Sequence[tuple[int, str, float, float, Sequence[float]]], time_offset_ns: int = 0
) -> FootstepPlan:
    """The FootstepPlan of a timed plan's poses (stamp [ns], sole frame, x, y, quaternion).

    Footstep times are the stamps less time_offset_ns (the walk's origin, walk_clock).

    make_plan checks the rest (finite, times increasing, double supports within their steps);
    here the pairing, the sole frames and the ranges (MAX_ABS_SI_VALUE [m], MAX_STAMP_NS).
    """
    if len(poses) % 2 or len(poses) < 4:
        raise PlanError(f"a timed plan holds pairs of poses for j = -1, 0, ...; got {len(poses)}")
    # increasing times (make_plan checks them) lie between the first one and the last one
    first_ns, last_ns = poses[0][0], poses[-1][0]
    if not (-MAX_STAMP_NS <= first_ns and last_ns <= MAX_STAMP_NS):
        raise PlanError(f"times {first_ns} ns to {last_ns} ns beyond +-{MAX_STAMP_NS:.0e} ns")
    positions, sides, starts, ends, yaws = [], [], [], [], []
    for i in range(0, len(poses), 2):
        touch, full = poses[i], poses[i + 1]
        if touch[1] != full[1]:
            raise PlanError("the two poses of a footstep name different soles", i // 2 - 1)
        if touch[4] == _IDENTITY and full[4] == _IDENTITY:
            yaws.append(0.0)
        else:
            yaw = _pose_yaw(touch[4], i // 2 - 1, i)
            other = _pose_yaw(full[4], i // 2 - 1, i + 1)
            if not abs(unwrap_yaw(other, yaw) - yaw) <= POSE_YAW_TOLERANCE_RAD:
                raise PlanError(
                    f"the two poses of a footstep have different yaws ({yaw!r} and {other!r} rad)",
                    i // 2 - 1,
                )
            yaws.append(yaw)
        x, y = touch[2], touch[3]
        if not (
            -MAX_ABS_SI_VALUE <= x <= MAX_ABS_SI_VALUE
            and -MAX_ABS_SI_VALUE <= y <= MAX_ABS_SI_VALUE
        ):  # False for NaN
            raise PlanError(
                f"position ({x}, {y}) is not finite or beyond +-{MAX_ABS_SI_VALUE:g} m", i // 2 - 1
            )
        positions.append((x, y))
        sides.append(side_of_frame(touch[1], i // 2 - 1))
        starts.append((touch[0] - time_offset_ns) * 1e-9)
        ends.append((full[0] - time_offset_ns) * 1e-9)
    return make_plan(positions, sides, starts, ends, _unwrapped(yaws))


def plan_to_cdr(
    plan: FootstepPlan, cycle_time_ns: int, frame_id: str = WORLD_FRAME, time_offset_ns: int = 0
) -> bytes:
    """The serialized timed plan of a FootstepPlan at cycle t_k (what plan_to_path publishes).

    Footstep times are stamped time_offset_ns later (the walk's origin, walk_clock).
    """
    yaws = plan.yaws_in_world_rad
    if yaws is not None and bool(np.any(yaws != 0.0)):
        poses = []
        for (x, y), side, start, end, yaw in zip(
            plan.positions_in_world.tolist(),
            plan.sides.tolist(),
            plan.landing_times_s.tolist(),
            plan.ds_end_times_s.tolist(),
            yaws.tolist(),
        ):
            frame = SOLE_FRAMES[int(side)]
            poses.append((seconds_to_ns(start) + time_offset_ns, frame, x, y, yaw))
            poses.append((seconds_to_ns(end) + time_offset_ns, frame, x, y, yaw))
        return _encode_yawed_path(cycle_time_ns, frame_id, poses)
    straight = []
    for (x, y), side, start, end in zip(
        plan.positions_in_world.tolist(),
        plan.sides.tolist(),
        plan.landing_times_s.tolist(),
        plan.ds_end_times_s.tolist(),
    ):
        frame = SOLE_FRAMES[int(side)]
        straight.append((seconds_to_ns(start) + time_offset_ns, frame, x, y))
        straight.append((seconds_to_ns(end) + time_offset_ns, frame, x, y))
    return encode_path(cycle_time_ns, frame_id, straight)


def cdr_to_plan(data: bytes, time_offset_ns: int = 0) -> FootstepPlan:
    """The FootstepPlan of a serialized timed plan (nav_msgs/Path), decoded directly.

    Footstep times are the stamps less time_offset_ns (the walk's origin, walk_clock).

    Raises:
        PlanError: as path_to_plan, or a malformed buffer (CdrError, also a MessageError).

    """
    _, _, poses = decode_path(data)
    return _timed_plan(
        [(stamp, frame, xyz[0], xyz[1], q) for stamp, frame, xyz, q in poses], time_offset_ns
    )


def cycle_time_ns(msg) -> int:
    """The control cycle t_k of a stamped message [ns].

    Raises:
        MessageError: a stamp whose nanosec is not below 1e9, or out of range.

    """
    return checked_time_ns(msg.header.stamp, "header.stamp")


def candidates_to_path(
    footsteps: Sequence[CandidateFootstep], frame_id: str = WORLD_FRAME, stamp_s: float = 0.0
) -> Path:
    """An external footstep plan message (one pose per footstep, stamp = landing time).

    Each pose's orientation is the footstep's yaw (the identity for yaw 0).
    """
    path = Path()
    path.header.stamp = seconds_to_time(stamp_s)
    path.header.frame_id = frame_id
    for fs in footsteps:
        path.poses.append(
            _pose(
                fs.x_m,
                fs.y_m,
                seconds_to_ns(fs.landing_time_s),
                SOLE_FRAMES[fs.side],
                fs.yaw_rad,
            )
        )
    return path


def path_to_candidates(
    path: Path, double_support_ratio: float, last_step_duration_s: float, time_offset_ns: int = 0
) -> list[CandidateFootstep]:
    """Candidate footsteps of an external footstep plan.

    The double support of footstep j lasts ratio * (t_s^{j+1} - t_s^j); the last footstep's,
    ratio * last_step_duration_s. Landing times are the stamps less time_offset_ns (the walk's
    origin: a plan on the wall clock gives ROS times). Yaws are the orientations' (the module
    docstring: unwrapped along the plan, the first in [-pi, pi); all 0 for identities).

    Raises:
        PlanError: empty plan, bad frames, positions not finite or beyond MAX_ABS_SI_VALUE,
            non-increasing timestamps, an orientation that is not a flat unit quaternion.
        MessageError: a stamp whose nanosec is not below 1e9, or out of range.

    """
    if not path.poses:
        raise PlanError("the footstep plan holds no footstep")
    times = [
        (checked_time_ns(p.header.stamp, f"poses[{j}].header.stamp", signed=True) - time_offset_ns)
        * 1e-9
        for j, p in enumerate(path.poses)
    ]
    quaternions = [
        (p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z, p.pose.orientation.w)
        for p in path.poses
    ]
    yaws = _unwrapped(
        [0.0 if q == _IDENTITY else _pose_yaw(q, j, j) for j, q in enumerate(quaternions)]
    ) or [0.0] * len(quaternions)
    out = []
    for j, pose in enumerate(path.poses):
        x, y = pose.pose.position.x, pose.pose.position.y
        if not (abs(x) <= MAX_ABS_SI_VALUE and abs(y) <= MAX_ABS_SI_VALUE):  # False for NaN
            raise PlanError(
                f"position ({x}, {y}) is not finite or beyond +-{MAX_ABS_SI_VALUE:g} m", j
            )
        if j > 0 and not times[j] > times[j - 1]:
            raise PlanError(
                f"timestamp {times[j]:.6f} s does not follow {times[j - 1]:.6f} s "
                "(timestamps must increase)",
                j,
            )
        duration = (times[j + 1] - times[j]) if j + 1 < len(times) else last_step_duration_s
        out.append(
            CandidateFootstep(
                float(x),
                float(y),
                side_of_frame(pose.header.frame_id, j),
                times[j],
                times[j] + double_support_ratio * duration,
                yaws[j],
            )
        )
    return out

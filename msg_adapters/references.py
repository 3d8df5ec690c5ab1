"""Gait references (CoM, ZMP, feet) as trajectory_msgs/MultiDOFJointTrajectory.

Joints ``com``, ``zmp``, ``l_sole``, ``r_sole``; two points, at t_k (time_from_start 0) and at
t_{k+1} (time_from_start delta), then optionally the preview: the controller's plan at t_{k+2},
t_{k+3}, .. (time_from_start 2 delta, 3 delta, ..; core/reference_preview.py), which a consumer
follows only when the next reference is late. Translations are positions in the world frame,
velocities the linear velocities; the ZMP velocity is the IS-MPC input held over
[t_k, t_{k+1}) (and, in the preview, over each following period).

Each sole's rotation is its yaw about the world z axis (a quaternion about z, doc/turning.md):
ReferenceSample.sole_yaws_rad, one row (l_sole, r_sole) per point. A reference whose rotations
are all the identity (every straight walk, and every message before yaws existed) is written and
read as before, its yaws 0. A sole rotation that is not a flat unit quaternion is refused
(MessageError naming the point, the joint and the value); the com and zmp rotations are not used.
Quaternions carry yaws modulo 2 pi: decoded yaws are in [-pi, pi]. Each sole's yaw rate is its
velocity's angular.z [rad/s] (ReferenceSample.sole_yaw_rates_radps); all zero (a straight walk,
a publisher without rates) decodes to None, which a consumer reads as "no rates given".
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Transform, Twist
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from .cdr import decode_multidof_tables, encode_multidof
from .errors import CdrError, MessageError, check_array, check_stamp_ns
from .plans import quaternion_yaw, yaw_to_quaternion
from .stamps import checked_time_ns, seconds_to_ns, seconds_to_time

JOINTS = ("com", "zmp", "l_sole", "r_sole")
#: the joints whose rotation is a yaw (the columns of ReferenceSample.sole_yaws_rad)
SOLES = ("l_sole", "r_sole")
_SOLE_ROWS = (JOINTS.index(SOLES[0]), JOINTS.index(SOLES[1]))
#: the most points a reference may have: t_k, t_{k+1} and a preview of up to 62 periods
MAX_POINTS = 64
_IDENTITY = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class ReferenceSample:
    """Positions (4, 3) and velocities (4, 3) of JOINTS at t_k and at t_{k+1}.

    ``preview``: the (positions, velocities) tables of t_{k+2}, t_{k+3}, .. (empty: none).
    ``sole_yaws_rad``: the soles' yaws about the world z axis [rad], shape
    (2 + len(preview), 2): row i for point i (0: t_k, 1: t_{k+1}, then the preview's), columns
    (l_sole, r_sole); None: every sole at yaw 0 (a straight walk). Decoded messages always
    have it (zeros for identity rotations). ``sole_yaw_rates_radps``: their rates [rad/s],
    the same shape, or None (none given: every angular.z 0).
    """

    t_ns: int
    delta_s: float
    positions_now: np.ndarray
    velocities_now: np.ndarray
    positions_next: np.ndarray
    velocities_next: np.ndarray
    preview: tuple[tuple[np.ndarray, np.ndarray], ...] = ()
    sole_yaws_rad: np.ndarray | None = None
    sole_yaw_rates_radps: np.ndarray | None = None

    def sole_yaws(self, point: int = 0) -> np.ndarray:
        """(l_sole, r_sole) yaws [rad] at point `point` (0: t_k, 1: t_{k+1}, 2..: preview)."""
        if self.sole_yaws_rad is None:
            return np.zeros(2)
        return self.sole_yaws_rad[point]

    def sole_yaw(self, name: str, which: str = "now") -> float:
        """Yaw [rad] of sole `name` (l_sole, r_sole) at t_k ("now") or t_{k+1} ("next")."""
        return float(self.sole_yaws(0 if which == "now" else 1)[SOLES.index(name)])

    @property
    def zmp_velocity_mps(self) -> np.ndarray:
        """The ZMP velocity input (x, y) over [t_k, t_{k+1})."""
        return (self.positions_next[1, :2] - self.positions_now[1, :2]) / self.delta_s

    def joint(self, name: str, which: str = "now") -> np.ndarray:
        """Position of a joint at t_k ("now") or t_{k+1} ("next")."""
        table = self.positions_now if which == "now" else self.positions_next
        return table[JOINTS.index(name)]


def _duration(t_s: float) -> Duration:
    sec, nanosec = divmod(seconds_to_ns(t_s), 1_000_000_000)
    return Duration(sec=sec, nanosec=nanosec)


def _rotations(yaws: np.ndarray | None) -> list[tuple[float, float, float, float]]:
    """The quaternions of JOINTS at one point, the soles' from their yaws (l_sole, r_sole)."""
    out = [_IDENTITY] * len(JOINTS)
    if yaws is not None:
        for row, yaw in zip(_SOLE_ROWS, yaws.tolist()):
            out[row] = yaw_to_quaternion(yaw)
    return out


def _angular_z(rates: np.ndarray | None) -> list[float]:
    """The angular.z of JOINTS' velocities at one point, the soles' their yaw rates."""
    out = [0.0] * len(JOINTS)
    if rates is not None:
        for row, rate in zip(_SOLE_ROWS, rates.tolist()):
            out[row] = rate
    return out


def _point(
    positions: np.ndarray,
    velocities: np.ndarray,
    t_s: float,
    yaws: np.ndarray | None = None,
    rates: np.ndarray | None = None,
) -> MultiDOFJointTrajectoryPoint:
    point = MultiDOFJointTrajectoryPoint()
    for p, v, q, wz in zip(
        positions.tolist(), velocities.tolist(), _rotations(yaws), _angular_z(rates)
    ):
        tf = Transform()
        tf.translation.x, tf.translation.y, tf.translation.z = p
        r = tf.rotation
        r.x, r.y, r.z, r.w = q
        point.transforms.append(tf)
        tw = Twist()
        tw.linear.x, tw.linear.y, tw.linear.z = v
        tw.angular.z = wz
        point.velocities.append(tw)
    point.time_from_start = _duration(t_s)
    return point


def reference_to_msg(sample: ReferenceSample, frame_id: str = "world") -> MultiDOFJointTrajectory:
    """The reference message of a sample."""
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = seconds_to_time(sample.t_ns * 1e-9)
    msg.header.frame_id = frame_id
    msg.joint_names = list(JOINTS)
    yaws, rates = sample.sole_yaws_rad, sample.sole_yaw_rates_radps
    msg.points = [
        _point(sample.positions_now, sample.velocities_now, 0.0, _row(yaws, 0), _row(rates, 0)),
        _point(
            sample.positions_next,
            sample.velocities_next,
            sample.delta_s,
            _row(yaws, 1),
            _row(rates, 1),
        ),
    ] + [
        _point(
            positions,
            velocities,
            (j + 2) * sample.delta_s,
            _row(yaws, j + 2),
            _row(rates, j + 2),
        )
        for j, (positions, velocities) in enumerate(sample.preview)
    ]
    return msg


def _row(yaws: np.ndarray | None, i: int) -> np.ndarray | None:
    return None if yaws is None else yaws[i]


def reference_to_cdr(sample: ReferenceSample, frame_id: str = "world") -> bytes:
    """The reference message of a sample, serialized directly (as reference_to_msg).

    Without sole yaws and yaw rates (None or all 0) the bytes are those of before yaws
    existed.
    """
    delta_ns = seconds_to_ns(sample.delta_s)
    points = (
        (sample.positions_now, sample.velocities_now, 0),
        (sample.positions_next, sample.velocities_next, delta_ns),
        *(
            (positions, velocities, (j + 2) * delta_ns)
            for j, (positions, velocities) in enumerate(sample.preview)
        ),
    )
    yaws, rates = sample.sole_yaws_rad, sample.sole_yaw_rates_radps
    indices = range(len(points))
    # none (or all 0): the identity rotations and zero rates encode_multidof writes itself
    rotations = None
    if yaws is not None and np.any(yaws):
        rotations = [_rotations(yaws[i]) for i in indices]
    angular_z = None
    if rates is not None and np.any(rates):
        angular_z = [_angular_z(rates[i]) for i in indices]
    return encode_multidof(
        sample.t_ns, frame_id, JOINTS, points, rotations=rotations, angular_z=angular_z
    )


def cdr_to_reference(data: bytes) -> ReferenceSample:
    """The sample of a serialized reference message, decoded directly.

    Raises:
        CdrError: (a MessageError) a malformed buffer, or as msg_to_reference.

    """
    stamp, _, names, tables = decode_multidof_tables(data, _KIND)
    points = [
        (table[:, :3], twists[:, :3], from_start, table[:, 3:], twists[:, 3:])
        for table, twists, from_start in tables
    ]
    return _sample(stamp, names, points, CdrError)


def msg_to_reference(msg: MultiDOFJointTrajectory) -> ReferenceSample:
    """The sample of a reference message.

    Raises:
        MessageError: other joints, fewer than two points (at 0 and at delta > 0), more than
            MAX_POINTS, a preview point not at its multiple of delta, not a transform and a
            velocity per joint, a value not finite or beyond MAX_ABS_SI_VALUE, a stamp out of
            range.

    """
    points = []
    for i, point in enumerate(msg.points):
        points.append(
            (
                np.array(
                    [
                        [t.translation.x, t.translation.y, t.translation.z]
                        for t in point.transforms
                    ],
                    dtype=float,
                ).reshape(-1, 3),
                np.array(
                    [[v.linear.x, v.linear.y, v.linear.z] for v in point.velocities], dtype=float
                ).reshape(-1, 3),
                checked_time_ns(
                    point.time_from_start, f"{_KIND} points[{i}].time_from_start", signed=True
                ),
                np.array(
                    [
                        [t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w]
                        for t in point.transforms
                    ],
                    dtype=float,
                ).reshape(-1, 4),
                np.array(
                    [[v.angular.x, v.angular.y, v.angular.z] for v in point.velocities],
                    dtype=float,
                ).reshape(-1, 3),
            )
        )
    return _sample(
        checked_time_ns(msg.header.stamp, f"{_KIND} header.stamp"),
        msg.joint_names,
        points,
        MessageError,
    )


_KIND = "trajectory_msgs/MultiDOFJointTrajectory"
_TABLES = ("transforms", "velocities")


def _sample(
    stamp_ns: int,
    names: Sequence[str],
    points: Sequence[tuple[np.ndarray, np.ndarray, int, np.ndarray, np.ndarray]],
    error: type[MessageError],
) -> ReferenceSample:
    """The checked sample of a reference's joint names and points.

    Each point: translations (n, 3), linear velocities (m, 3), time_from_start [ns],
    rotations (n, 4) as quaternions (x, y, z, w) and angular velocities (m, 3).

    Raises:
        MessageError: (or `error`) as msg_to_reference.

    """
    if tuple(names) != JOINTS:
        raise error(f"{_KIND} joint_names", list(names), f"must be {list(JOINTS)}")
    if not 2 <= len(points) <= MAX_POINTS:
        raise error(
            f"{_KIND} points",
            len(points),
            f"two points (t_k and t_k+1) and at most {MAX_POINTS - 2} of preview expected",
        )
    for i, (translations, velocities, *_) in enumerate(points):
        for name, table in zip(_TABLES, (translations, velocities)):
            if len(table) != len(JOINTS):
                raise error(
                    f"{_KIND} points[{i}].{name}",
                    len(table),
                    f"one per joint ({len(JOINTS)}) expected",
                )
    tables = np.array([table for point in points for table in point[:2]])
    check_array(tables, f"{_KIND} points", error, _entry_field)
    check_stamp_ns(stamp_ns, f"{_KIND} header.stamp", error)
    now_ns, next_ns = points[0][2], points[1][2]
    if now_ns != 0:
        raise error(f"{_KIND} points[0].time_from_start", now_ns, "must be 0 ns (t_k)")
    if next_ns <= 0:
        raise error(
            f"{_KIND} points[1].time_from_start", next_ns, "must be positive (t_k+1 - t_k)"
        )
    for j, point in enumerate(points[2:], start=2):
        if point[2] != j * next_ns:
            raise error(
                f"{_KIND} points[{j}].time_from_start",
                point[2],
                f"must be {j} x points[1]'s ({j * next_ns} ns)",
            )
    preview = tuple((tables[2 * j], tables[2 * j + 1]) for j in range(2, len(points)))
    return ReferenceSample(
        stamp_ns,
        next_ns * 1e-9,
        *tables[:4],
        preview,
        _sole_yaws(points, error),
        _sole_yaw_rates(points, error),
    )


def _sole_yaw_rates(
    points: Sequence[tuple[np.ndarray, np.ndarray, int, np.ndarray, np.ndarray]],
    error: type[MessageError],
) -> np.ndarray | None:
    """The soles' yaw rates (len(points), 2) [rad/s]: their angular.z; None when all are 0.

    Raises:
        MessageError: (or `error`) a sole's angular velocity not finite or beyond
            MAX_ABS_SI_VALUE, naming the point, the joint and the axis (the com's and zmp's
            are not used).

    """
    angular = np.array([point[4][list(_SOLE_ROWS)] for point in points])  # (P, 2, 3)
    if not angular.any():
        return None
    check_array(angular, f"{_KIND} points", error, _angular_field)
    rates = angular[..., 2]
    return rates.copy() if rates.any() else None


def _angular_field(where: tuple[int, ...]) -> str:
    """The field of entry (point, sole, axis) of the soles' angular velocities."""
    point, sole, axis = where
    row = _SOLE_ROWS[sole]
    return f"{_KIND} points[{point}].velocities[{row}] ({JOINTS[row]}).angular.{'xyz'[axis]}"


def _sole_yaws(
    points: Sequence[tuple[np.ndarray, np.ndarray, int, np.ndarray, np.ndarray]],
    error: type[MessageError],
) -> np.ndarray:
    """The soles' yaws (len(points), 2) [rad] of the points' rotations (zeros: identities).

    Raises:
        MessageError: (or `error`) a sole rotation that is not a flat unit quaternion, naming
            the point, the joint and the quaternion.

    """
    soles = np.array([point[3][list(_SOLE_ROWS)] for point in points])  # (P, 2, 4)
    yaws = np.zeros(soles.shape[:2])
    if (soles[..., :3] == 0.0).all() and (soles[..., 3] == 1.0).all():
        return yaws
    for i, pair in enumerate(soles.tolist()):
        for j, q in enumerate(pair):
            yaw, reason = quaternion_yaw(q)
            if yaw is None:
                row = _SOLE_ROWS[j]
                raise error(
                    f"{_KIND} points[{i}].transforms[{row}] ({JOINTS[row]}).rotation",
                    tuple(q),
                    reason,
                )
            yaws[i, j] = yaw
    return yaws


def _entry_field(where: tuple[int, ...]) -> str:
    """The field of entry (table, joint, axis) of the stacked reference tables."""
    table, joint, axis = where
    component = "translation" if table % 2 == 0 else "linear"
    return (
        f"{_KIND} points[{table // 2}].{_TABLES[table % 2]}[{joint}] ({JOINTS[joint]})"
        f".{component}.{'xyz'[axis]}"
    )

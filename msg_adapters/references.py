"""Gait references (CoM, ZMP, feet) as trajectory_msgs/MultiDOFJointTrajectory.

Joints ``com``, ``zmp``, ``l_sole``, ``r_sole``; two points, at t_k (time_from_start 0) and at
t_{k+1} (time_from_start delta), then optionally the preview: the controller's plan at t_{k+2},
t_{k+3}, .. (time_from_start 2 delta, 3 delta, ..; core/reference_preview.py), which a consumer
follows only when the next reference is late. Translations are positions in the world frame,
velocities the linear velocities; the ZMP velocity is the IS-MPC input held over
[t_k, t_{k+1}) (and, in the preview, over each following period).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Transform, Twist
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from .cdr import decode_multidof, encode_multidof
from .errors import CdrError, MessageError, check_array, check_stamp_ns
from .stamps import checked_time_ns, seconds_to_ns, seconds_to_time

JOINTS = ("com", "zmp", "l_sole", "r_sole")
#: the most points a reference may have: t_k, t_{k+1} and a preview of up to 62 periods
MAX_POINTS = 64


@dataclass(frozen=True)
class ReferenceSample:
    """Positions (4, 3) and velocities (4, 3) of JOINTS at t_k and at t_{k+1}.

    ``preview``: the (positions, velocities) tables of t_{k+2}, t_{k+3}, .. (empty: none).
    """

    t_ns: int
    delta_s: float
    positions_now: np.ndarray
    velocities_now: np.ndarray
    positions_next: np.ndarray
    velocities_next: np.ndarray
    preview: tuple[tuple[np.ndarray, np.ndarray], ...] = ()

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


def _point(
    positions: np.ndarray, velocities: np.ndarray, t_s: float
) -> MultiDOFJointTrajectoryPoint:
    point = MultiDOFJointTrajectoryPoint()
    for p, v in zip(positions.tolist(), velocities.tolist()):
        tf = Transform()
        tf.translation.x, tf.translation.y, tf.translation.z = p
        tf.rotation.w = 1.0
        point.transforms.append(tf)
        tw = Twist()
        tw.linear.x, tw.linear.y, tw.linear.z = v
        point.velocities.append(tw)
    point.time_from_start = _duration(t_s)
    return point


def reference_to_msg(sample: ReferenceSample, frame_id: str = "world") -> MultiDOFJointTrajectory:
    """The reference message of a sample."""
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = seconds_to_time(sample.t_ns * 1e-9)
    msg.header.frame_id = frame_id
    msg.joint_names = list(JOINTS)
    msg.points = [
        _point(sample.positions_now, sample.velocities_now, 0.0),
        _point(sample.positions_next, sample.velocities_next, sample.delta_s),
    ] + [
        _point(positions, velocities, (j + 2) * sample.delta_s)
        for j, (positions, velocities) in enumerate(sample.preview)
    ]
    return msg


def reference_to_cdr(sample: ReferenceSample, frame_id: str = "world") -> bytes:
    """The reference message of a sample, serialized directly (as reference_to_msg)."""
    delta_ns = seconds_to_ns(sample.delta_s)
    return encode_multidof(
        sample.t_ns,
        frame_id,
        JOINTS,
        (
            (sample.positions_now, sample.velocities_now, 0),
            (sample.positions_next, sample.velocities_next, delta_ns),
            *(
                (positions, velocities, (j + 2) * delta_ns)
                for j, (positions, velocities) in enumerate(sample.preview)
            ),
        ),
    )


def cdr_to_reference(data: bytes) -> ReferenceSample:
    """The sample of a serialized reference message, decoded directly.

    Raises:
        CdrError: (a MessageError) a malformed buffer, or as msg_to_reference.

    """
    stamp, _, names, points = decode_multidof(data)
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
    points: Sequence[tuple[np.ndarray, np.ndarray, int]],
    error: type[MessageError],
) -> ReferenceSample:
    """The checked sample of a reference's joint names and points (as decode_multidof's).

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
    for i, (translations, velocities, _) in enumerate(points):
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
    return ReferenceSample(stamp_ns, next_ns * 1e-9, *tables[:4], preview)


def _entry_field(where: tuple[int, ...]) -> str:
    """The field of entry (table, joint, axis) of the stacked reference tables."""
    table, joint, axis = where
    component = "translation" if table % 2 == 0 else "linear"
    return (
        f"{_KIND} points[{table // 2}].{_TABLES[table % 2]}[{joint}] ({JOINTS[joint]})"
        f".{component}.{'xyz'[axis]}"
    )

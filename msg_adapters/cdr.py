"""Direct CDR encoding and decoding of the per-cycle messages, without rclpy's conversions.

rclpy turns a serialized message into Python objects field by field and back: for a timed plan
(nav_msgs/Path of two dozen poses) that costs about a millisecond each way, for the reference
(trajectory_msgs/MultiDOFJointTrajectory) and the state (nav_msgs/Odometry) a few hundred and a
hundred microseconds, on the state -> reference path of every cycle. This module reads and
writes those messages' bytes directly with :mod:`struct`, in the layout of the DDS wire format
(XCDR1, plain CDR): a 4-byte encapsulation header (``00 01`` little endian, ``00 00`` big endian,
then two option bytes), then the fields in order, each primitive aligned to its size relative
to the end of that header, strings as a uint32 length counting a trailing NUL then the bytes,
sequences as a uint32 count then the elements, fixed arrays as their elements only.

Every decoder reads any valid message of its type (any frame names, any number of poses, either
byte order); a truncated or malformed buffer (a length prefix beyond the buffer, a string that
is not NUL-terminated UTF-8, a stamp whose nanosec is not below 1e9, an encapsulation other
than plain CDR) raises :class:`~msg_adapters.errors.CdrError` (a MessageError and a PlanError:
the nodes reject bad plans with it) naming the field. The values themselves (finite, in range)
are checked by the adapters that turn them into core data. Encoders write little-endian CDR,
which rclpy and every rmw accept as the serialized form of the type. Tests compare both
directions with rclpy's own serialization, message by message (decoded, never byte by byte).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

from .errors import CdrError, check_floats, check_stamp_ns

#: encapsulation headers: plain CDR little endian and big endian (XCDR1)
CDR_LE = b"\x00\x01\x00\x00"
CDR_BE = b"\x00\x00"

_ORIGIN = 4  # alignment is relative to the end of the encapsulation header
_NS = 1_000_000_000


class CdrReader:
    """Sequential reader of one CDR buffer of message type `kind` (named in the errors)."""

    __slots__ = ("data", "pos", "kind", "_e", "_u32", "_stamp")

    def __init__(self, data: bytes, kind: str) -> None:
        self.kind = kind
        if len(data) < _ORIGIN:
            raise CdrError(
                f"{kind} encapsulation",
                bytes(data),
                f"{len(data)} bytes, shorter than the 4-byte encapsulation header",
            )
        head = bytes(data[:2])
        if head == CDR_LE[:2]:
            e = "<"
        elif head == CDR_BE:
            e = ">"
        else:
            raise CdrError(
                f"{kind} encapsulation",
                head.hex(),
                "unsupported (plain CDR, 0001 or 0000, expected)",
            )
        self.data = data
        self.pos = _ORIGIN
        self._e = e
        self._u32 = struct.Struct(e + "I")
        self._stamp = struct.Struct(e + "iI")

    def truncated(self, field: str, size: int) -> CdrError:
        """The error of a field of `size` bytes that does not fit at the current position."""
        return CdrError(
            f"{self.kind} {field}",
            None,
            f"truncated: {size} bytes from byte {self.pos}, the message ends at "
            f"byte {len(self.data)}",
        )

    def align(self, size: int) -> None:
        """Skip the padding before a primitive of `size` bytes."""
        self.pos += (-(self.pos - _ORIGIN)) % size

    def u32(self, field: str) -> int:
        """An unsigned 32-bit integer."""
        self.align(4)
        try:
            (value,) = self._u32.unpack_from(self.data, self.pos)
        except struct.error:
            raise self.truncated(field, 4) from None
        self.pos += 4
        return value

    def stamp_ns(self, field: str) -> int:
        """A builtin_interfaces/Time (or Duration) as integer nanoseconds (nanosec < 1e9)."""
        self.align(4)
        try:
            sec, nanosec = self._stamp.unpack_from(self.data, self.pos)
        except struct.error:
            raise self.truncated(field, 8) from None
        if nanosec >= _NS:
            raise CdrError(f"{self.kind} {field}.nanosec", nanosec, "must be below 1e9")
        self.pos += 8
        return sec * _NS + nanosec

    def string(self, field: str) -> str:
        """A NUL-terminated string, whose length counts the trailing NUL."""
        length = self.u32(field)
        end = self.pos + length
        if length < 1 or end > len(self.data):
            raise CdrError(
                f"{self.kind} {field}",
                length,
                f"bad string length at byte {self.pos - 4} (counting its NUL; "
                f"{len(self.data) - self.pos} bytes left)",
            )
        if self.data[end - 1]:
            raise CdrError(
                f"{self.kind} {field}",
                bytes(self.data[self.pos : end]),
                "string not terminated by a NUL",
            )
        start, self.pos = self.pos, end
        try:
            return str(self.data[start : end - 1], "utf-8")
        except UnicodeDecodeError:
            raise CdrError(
                f"{self.kind} {field}", bytes(self.data[start : end - 1]), "not UTF-8"
            ) from None

    def doubles(self, count: int, field: str) -> tuple[float, ...]:
        """`count` consecutive float64 values."""
        self.align(8)
        try:
            values = struct.unpack_from(f"{self._e}{count}d", self.data, self.pos)
        except struct.error:
            raise self.truncated(field, 8 * count) from None
        self.pos += 8 * count
        return values

    def count(self, element_min_bytes: int, field: str) -> int:
        """A sequence length, checked against the bytes left."""
        n = self.u32(field)
        left = len(self.data) - self.pos
        if n * element_min_bytes > left:
            raise CdrError(
                f"{self.kind} {field}",
                n,
                f"a sequence of elements of at least {element_min_bytes} bytes "
                f"does not fit in the {left} bytes left",
            )
        return n

    def header(self, field: str = "header") -> tuple[int, str]:
        """A std_msgs/Header: (stamp [ns], frame_id)."""
        return self.stamp_ns(field + ".stamp"), self.string(field + ".frame_id")


class CdrWriter:
    """Sequential writer of one little-endian CDR buffer."""

    __slots__ = ("buf",)

    def __init__(self) -> None:
        self.buf = bytearray(CDR_LE)

    def align(self, size: int) -> None:
        """Pad before a primitive of `size` bytes."""
        pad = (-(len(self.buf) - _ORIGIN)) % size
        if pad:
            self.buf += b"\x00" * pad

    def u32(self, value: int) -> None:
        """An unsigned 32-bit integer."""
        self.align(4)
        self.buf += struct.pack("<I", value)

    def stamp_ns(self, t_ns: int) -> None:
        """A builtin_interfaces/Time (or Duration) from integer nanoseconds."""
        sec, nanosec = divmod(int(t_ns), _NS)
        self.align(4)
        self.buf += struct.pack("<iI", sec, nanosec)

    def string(self, text: str) -> None:
        """A string with its trailing NUL."""
        raw = text.encode("utf-8")
        self.u32(len(raw) + 1)
        self.buf += raw
        self.buf += b"\x00"

    def doubles(self, values: Sequence[float]) -> None:
        """Consecutive float64 values."""
        self.align(8)
        self.buf += struct.pack(f"<{len(values)}d", *values)

    def header(self, t_ns: int, frame_id: str) -> None:
        """A std_msgs/Header."""
        self.stamp_ns(t_ns)
        self.string(frame_id)

    def getvalue(self) -> bytes:
        """The serialized message."""
        return bytes(self.buf)


# --- nav_msgs/Path ------------------------------------------------------------------------------
#: one decoded PoseStamped: stamp [ns], frame_id, position (x, y, z), orientation (x, y, z, w)
PathPose = tuple[int, str, tuple[float, float, float], tuple[float, float, float, float]]

_IDENTITY = (0.0, 0.0, 0.0, 1.0)


def decode_path(data: bytes) -> tuple[int, str, list[PathPose]]:
    """A serialized nav_msgs/Path: (stamp [ns], frame_id, poses).

    Raises:
        CdrError: truncated or malformed.

    """
    r = CdrReader(data, _PATH)
    stamp, frame = r.header()
    count = r.count(4 + 4 + 4 + 56, "poses")
    # the hot loop of every timed plan, inlined: stamp, frame_id, then 7 doubles aligned to 8
    e = r._e
    head = struct.Struct(e + "iII")
    seven = struct.Struct(e + "7d")
    size = len(data)
    pos = r.pos + (-(r.pos - _ORIGIN)) % 4
    poses = []
    i = 0
    try:
        for i in range(count):
            sec, nanosec, length = head.unpack_from(data, pos)
            pos += 12
            end = pos + length
            # one test for the usual case; _bad_pose tells which part failed
            if length < 1 or end > size or nanosec >= _NS or data[end - 1]:
                raise _bad_pose(data, i, pos, nanosec, length)
            pose_frame = str(data[pos : end - 1], "utf-8")  # bytes-like: no copy to bytes
            pos = end + (-(end - _ORIGIN)) % 8
            values = seven.unpack_from(data, pos)
            pos += 56 + (-(pos + 56 - _ORIGIN)) % 4
            poses.append((sec * _NS + nanosec, pose_frame, values[:3], values[3:]))
    except struct.error:
        raise CdrError(
            f"{_PATH} poses[{i}]", None, f"truncated: the message ends at byte {size}"
        ) from None
    except UnicodeDecodeError:
        raise CdrError(
            f"{_PATH} poses[{i}].header.frame_id", bytes(data[pos : end - 1]), "not UTF-8"
        ) from None
    return stamp, frame, poses


_PATH = "nav_msgs/Path"


def _bad_pose(data: bytes, i: int, pos: int, nanosec: int, length: int) -> CdrError:
    """The error of pose i, whose frame_id string starts at byte pos."""
    field = f"{_PATH} poses[{i}].header"
    if nanosec >= _NS:
        return CdrError(f"{field}.stamp.nanosec", nanosec, "must be below 1e9")
    if length < 1 or pos + length > len(data):
        return CdrError(
            f"{field}.frame_id",
            length,
            f"bad string length at byte {pos - 4} (counting its NUL; "
            f"{len(data) - pos} bytes left)",
        )
    return CdrError(
        f"{field}.frame_id", bytes(data[pos : pos + length]), "string not terminated by a NUL"
    )


def encode_path(
    stamp_ns: int, frame_id: str, poses: Sequence[tuple[int, str, float, float]]
) -> bytes:
    """A nav_msgs/Path of flat poses (stamp [ns], frame_id, x, y) at z = 0, identity rotation."""
    w = CdrWriter()
    w.header(stamp_ns, frame_id)
    w.u32(len(poses))
    for pose_stamp, pose_frame, x, y in poses:
        w.header(pose_stamp, pose_frame)
        w.doubles((float(x), float(y), 0.0, *_IDENTITY))
    return w.getvalue()


def restamp(data: bytes | bytearray, stamp_ns: int) -> bytes:
    """The same little-endian message with another header stamp (bytes 4-11)."""
    out = bytearray(data)
    if bytes(out[:2]) != CDR_LE[:2]:
        raise CdrError("encapsulation", bytes(out[:2]).hex(), "restamp needs little-endian CDR")
    sec, nanosec = divmod(int(stamp_ns), _NS)
    struct.pack_into("<iI", out, _ORIGIN, sec, nanosec)
    return bytes(out)


# --- nav_msgs/Odometry --------------------------------------------------------------------------
def encode_odometry(
    t_ns: int,
    com_position_m: Sequence[float],
    com_velocity_mps: Sequence[float],
    com_height_m: float,
    frame_id: str,
    child_frame_id: str,
    variances: np.ndarray | None = None,
) -> bytes:
    """A nav_msgs/Odometry of the CoM: position (x, y, height), velocity (x, y, 0).

    ``variances`` (2, 2), rows x, y, columns position [m^2] and velocity [m^2/s^2], fill the
    covariances' diagonals, the components not estimated (z, the rotations) at
    UNESTIMATED_VARIANCE; None: zero covariances (an exact state, the LIP plant's).
    """
    w = CdrWriter()
    w.header(t_ns, frame_id)
    w.string(child_frame_id)
    w.doubles(
        (float(com_position_m[0]), float(com_position_m[1]), float(com_height_m), *_IDENTITY)
    )
    w.doubles(_ZEROS_36 if variances is None else _diagonal(variances[:, 0]))
    w.doubles((float(com_velocity_mps[0]), float(com_velocity_mps[1]), 0.0, 0.0, 0.0, 0.0))
    w.doubles(_ZEROS_36 if variances is None else _diagonal(variances[:, 1]))
    return w.getvalue()


_ZEROS_36 = (0.0,) * 36
#: the variance of a component a covariance does not estimate (large, finite)
UNESTIMATED_VARIANCE = 1e6


def _diagonal(xy: np.ndarray) -> tuple[float, ...]:
    """A 6 x 6 row-major covariance: x, y as given, the other four UNESTIMATED_VARIANCE."""
    out = [0.0] * 36
    for i, value in enumerate((float(xy[0]), float(xy[1])) + (UNESTIMATED_VARIANCE,) * 4):
        out[7 * i] = value
    return tuple(out)


def decode_odometry(data: bytes) -> tuple[int, np.ndarray, np.ndarray]:
    """(t_k [ns], CoM position (x, y), CoM velocity (x, y)) of a serialized nav_msgs/Odometry.

    Raises:
        CdrError: truncated, malformed, a stamp out of range, or a state that is not finite
            or beyond MAX_ABS_SI_VALUE.

    """
    r = CdrReader(data, _ODOMETRY)
    stamp, _ = r.header()
    r.string("child_frame_id")
    pose = r.doubles(7, "pose.pose")
    r.pos += 8 * 36  # pose.covariance, not used (doubles, so no padding after it)
    twist = r.doubles(6, "twist.twist")
    check_stamp_ns(stamp, f"{_ODOMETRY} header.stamp", CdrError)
    position = (pose[0], pose[1])
    velocity = (twist[0], twist[1])
    check_floats(position, f"{_ODOMETRY} pose.pose.position (x, y)", CdrError)
    check_floats(velocity, f"{_ODOMETRY} twist.twist.linear (x, y)", CdrError)
    return stamp, np.array(position), np.array(velocity)


_ODOMETRY = "nav_msgs/Odometry"


# --- trajectory_msgs/MultiDOFJointTrajectory ----------------------------------------------------
def encode_multidof(
    stamp_ns: int,
    frame_id: str,
    joint_names: Sequence[str],
    points: Sequence[tuple[np.ndarray, np.ndarray, int]],
    rotations: Sequence[Sequence[tuple[float, float, float, float]]] | None = None,
    angular_z: Sequence[Sequence[float]] | None = None,
) -> bytes:
    """A serialized MultiDOFJointTrajectory.

    Per point: translations (J, 3), linear velocities (J, 3), time_from_start [ns]; no
    accelerations. ``rotations`` (per point, J quaternions x, y, z, w) and ``angular_z`` (per
    point, J rates about z [rad/s]) default to identity rotations and zero angular velocities.
    """
    w = CdrWriter()
    w.header(stamp_ns, frame_id)
    w.u32(len(joint_names))
    for name in joint_names:
        w.string(name)
    w.u32(len(points))
    for i, (translations, velocities, from_start_ns) in enumerate(points):
        rows = translations.tolist()
        w.u32(len(rows))
        quaternions = rotations[i] if rotations is not None else (_IDENTITY,) * len(rows)
        for (x, y, z), q in zip(rows, quaternions):
            w.doubles((x, y, z, *q))
        rows = velocities.tolist()
        w.u32(len(rows))
        rates = angular_z[i] if angular_z is not None else (0.0,) * len(rows)
        for (x, y, z), wz in zip(rows, rates):
            w.doubles((x, y, z, 0.0, 0.0, wz))
        w.u32(0)  # accelerations
        w.stamp_ns(from_start_ns)
    return w.getvalue()


def decode_multidof_tables(
    data: bytes, kind: str = "trajectory_msgs/MultiDOFJointTrajectory"
) -> tuple[int, str, list[str], list[tuple[np.ndarray, np.ndarray, int]]]:
    """(stamp [ns], frame_id, joint names, points) of a serialized MultiDOFJointTrajectory.

    Each point: its transforms (n, 7: translation, quaternion x, y, z, w), its velocities
    (m, 6: linear, angular), time_from_start [ns]. ``kind`` names the message in errors.

    Raises:
        CdrError: truncated or malformed.

    """
    r = CdrReader(data, kind)
    stamp, frame = r.header()
    names = [r.string("joint_names[]") for _ in range(r.count(5, "joint_names"))]
    points = []
    for _ in range(r.count(20, "points")):
        # a sequence of n Transforms (Twists) is 7n (6n) consecutive doubles: one unpack each
        n = r.count(56, "points[].transforms")
        transforms = r.doubles(7 * n, "points[].transforms") if n else ()
        m = r.count(48, "points[].velocities")
        velocities = r.doubles(6 * m, "points[].velocities") if m else ()
        accelerations = r.count(48, "points[].accelerations")
        if accelerations:  # not used: skipped (an empty sequence has no padding)
            r.align(8)
            r.pos += 48 * accelerations
        from_start = r.stamp_ns("points[].time_from_start")
        points.append(
            (
                np.array(transforms, dtype=float).reshape(n, 7),
                np.array(velocities, dtype=float).reshape(m, 6),
                from_start,
            )
        )
    return stamp, frame, names, points


def decode_multidof(
    data: bytes,
) -> tuple[int, str, list[str], list[tuple[np.ndarray, np.ndarray, int]]]:
    """(stamp [ns], frame_id, joint names, points) of a serialized MultiDOFJointTrajectory.

    Each point: translations (n, 3), linear velocities (m, 3), time_from_start [ns].

    Raises:
        CdrError: truncated or malformed.

    """
    stamp, frame, names, points = decode_multidof_tables(data)
    return stamp, frame, names, [(t[:, :3], v[:, :3], from_start) for t, v, from_start in points]

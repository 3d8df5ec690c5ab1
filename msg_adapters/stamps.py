"""Seconds, nanoseconds and builtin_interfaces/Time."""

from __future__ import annotations

import struct

from builtin_interfaces.msg import Time

from ismpc_ros.core.errors import PlanError


def seconds_to_ns(t_s: float) -> int:
    """Seconds to integer nanoseconds (rounded), the exact key of a control cycle."""
    return int(round(t_s * 1e9))


def ns_to_time(t_ns: int) -> Time:
    """Integer nanoseconds to builtin_interfaces/Time."""
    sec, nanosec = divmod(int(t_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def seconds_to_time(t_s: float) -> Time:
    """Seconds to builtin_interfaces/Time."""
    return ns_to_time(seconds_to_ns(t_s))


def time_to_ns(stamp: Time) -> int:
    """builtin_interfaces/Time to integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def time_to_seconds(stamp: Time) -> float:
    """builtin_interfaces/Time to seconds."""
    return time_to_ns(stamp) * 1e-9


_CDR_STAMP = struct.Struct("<iI")


def serialized_stamp_ns(data: bytes) -> int:
    """header.stamp [ns] of a serialized message that starts with a std_msgs/Header.

    Little-endian CDR: a 4-byte encapsulation header, then stamp.sec (int32) and
    stamp.nanosec (uint32).

    Raises:
        PlanError: the buffer is shorter than its header.

    """
    try:
        sec, nanosec = _CDR_STAMP.unpack_from(data, 4)
    except struct.error:
        raise PlanError(f"message of {len(data)} bytes: shorter than its header") from None
    return sec * 1_000_000_000 + nanosec

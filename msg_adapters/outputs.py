"""Other node outputs: chosen footsteps, the F_est region, RViz markers and diagnostics.

Chosen footsteps carry each footstep's yaw in its pose's quaternion (the plan's: IS-MPC does not
change orientations), as the plans do (msg_adapters.plans). F_est, computed in the support
footstep's frame when the plan turns (doc/turning.md), is published as the rectangle it is in
the world's (x_u, y_u) plane, rotated by that frame's yaw.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Point32, PolygonStamped
from nav_msgs.msg import Path
from visualization_msgs.msg import Marker, MarkerArray

from ismpc_ros.core.footsteps import FootstepPlan

from .cdr import decode_path
from .errors import MAX_ABS_SI_VALUE, CdrError, MessageError, check_array, check_floats
from .plans import SOLE_FRAMES, WORLD_FRAME, _pose, encode_footstep_path
from .stamps import seconds_to_ns, seconds_to_time


def chosen_footsteps_to_path(
    plan: FootstepPlan,
    chosen_in_world: np.ndarray,
    cycle_time_s: float,
    frame_id: str = WORLD_FRAME,
) -> Path:
    """Footsteps j = -1, 0 (realized) and j = 1..F as IS-MPC chose them, stamped t_s^j.

    Each pose is oriented by its footstep's yaw in the plan.
    """
    path = Path()
    path.header.stamp = seconds_to_time(cycle_time_s)
    path.header.frame_id = frame_id
    count = 2 + len(chosen_in_world)
    chosen = np.asarray(chosen_in_world, dtype=float).reshape(-1, 2)
    positions = np.vstack([plan.positions_in_world[:2], chosen])
    for (x, y), side, t, yaw in zip(
        positions.tolist(),
        plan.sides[:count].tolist(),
        plan.landing_times_s[:count].tolist(),
        plan.yaws_rad[:count].tolist(),
    ):
        path.poses.append(_pose(x, y, seconds_to_ns(t), SOLE_FRAMES[int(side)], yaw))
    return path


def chosen_footsteps_to_cdr(
    plan: FootstepPlan,
    chosen_in_world: np.ndarray,
    cycle_time_ns: int,
    frame_id: str = WORLD_FRAME,
    time_offset_ns: int = 0,
) -> bytes:
    """chosen_footsteps_to_path, serialized directly (landing times time_offset_ns later)."""
    count = 2 + len(chosen_in_world)
    chosen = np.asarray(chosen_in_world, dtype=float).reshape(-1, 2)
    positions = np.vstack([plan.positions_in_world[:2], chosen])
    poses = [
        (seconds_to_ns(t) + time_offset_ns, SOLE_FRAMES[int(side)], x, y, yaw)
        for (x, y), side, t, yaw in zip(
            positions.tolist(),
            plan.sides[:count].tolist(),
            plan.landing_times_s[:count].tolist(),
            plan.yaws_rad[:count].tolist(),
        )
    ]
    return encode_footstep_path(cycle_time_ns, frame_id, poses)


def first_chosen_footstep_cdr(data: bytes) -> tuple[float, float] | None:
    """first_chosen_footstep of a serialized chosen-footsteps message.

    Raises:
        CdrError: (a MessageError) a malformed buffer, or as first_chosen_footstep.

    """
    _, _, poses = decode_path(data)
    return _first_chosen(len(poses), poses[2][2] if len(poses) > 2 else (), CdrError)


def first_chosen_footstep(path: Path) -> tuple[float, float] | None:
    """x_f^1 of a chosen-footsteps message (None if it holds none).

    Raises:
        MessageError: fewer than the two realized footsteps j = -1, 0, or x_f^1 not finite or
            beyond MAX_ABS_SI_VALUE.

    """
    poses = path.poses
    xy = (poses[2].pose.position.x, poses[2].pose.position.y) if len(poses) > 2 else ()
    return _first_chosen(len(poses), xy, MessageError)


def _first_chosen(
    count: int, position: Sequence[float], error: type[MessageError]
) -> tuple[float, float] | None:
    """x_f^1, checked, of a chosen-footsteps message of `count` poses (None if count is 2)."""
    if count < 3:
        if count < 2:
            raise error(
                "nav_msgs/Path poses",
                count,
                "the chosen footsteps start with the realized footsteps j = -1, 0",
            )
        return None
    x, y = float(position[0]), float(position[1])
    if not (
        -MAX_ABS_SI_VALUE <= x <= MAX_ABS_SI_VALUE and -MAX_ABS_SI_VALUE <= y <= MAX_ABS_SI_VALUE
    ):  # False for NaN
        check_floats((x, y), "nav_msgs/Path poses[2].pose.position (x, y)", error)
    return x, y


def region_corners(bounds: Sequence[float], frame_yaw_rad: float = 0.0) -> np.ndarray:
    """The corners (4, 2) in the world of F_est's rectangle, counter-clockwise.

    bounds (x_u^m, x_u^M, y_u^m, y_u^M) [m] bound R(frame_yaw_rad)^T (x_u, y_u): the corners
    are rotated by frame_yaw_rad [rad] (the support footstep's yaw; 0 for a straight plan).
    """
    xmin, xmax, ymin, ymax = (float(b) for b in bounds)
    corners = np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]])
    if frame_yaw_rad == 0.0:
        return corners
    c, s = math.cos(frame_yaw_rad), math.sin(frame_yaw_rad)
    return corners @ np.array([[c, s], [-s, c]])


def region_to_polygon(
    bounds: Sequence[float],
    cycle_time_s: float,
    frame_id: str = WORLD_FRAME,
    frame_yaw_rad: float = 0.0,
) -> PolygonStamped:
    """F_est (x_u^m, x_u^M, y_u^m, y_u^M) as the rectangle it is in the (x_u, y_u) plane.

    With frame_yaw_rad [rad] the bounds are those of R(frame_yaw_rad)^T (x_u, y_u) (the plan
    turns) and the rectangle is rotated by it (region_corners).
    """
    msg = PolygonStamped()
    msg.header.stamp = seconds_to_time(cycle_time_s)
    msg.header.frame_id = frame_id
    msg.polygon.points = [
        Point32(x=x, y=y) for x, y in region_corners(bounds, frame_yaw_rad).tolist()
    ]
    return msg


def polygon_corners(msg: PolygonStamped) -> np.ndarray:
    """The points (n, 2) of a region polygon [m], checked as polygon_to_region checks them.

    Raises:
        MessageError: no point, or a coordinate not finite or beyond MAX_ABS_SI_VALUE.

    """
    xy = np.array([(p.x, p.y) for p in msg.polygon.points], dtype=float).reshape(-1, 2)
    check_array(
        xy,
        "geometry_msgs/PolygonStamped polygon.points",
        entry_field=lambda where: (
            f"geometry_msgs/PolygonStamped polygon.points[{where[0]}].{'xy'[where[1]]}"
        ),
    )
    return xy


def polygon_to_region(msg: PolygonStamped) -> tuple[float, float, float, float]:
    """(x_u^m, x_u^M, y_u^m, y_u^M) of a region polygon: its bounding box on the world axes.

    The region itself for a straight plan; for a rotated F_est (a turning plan) the box around
    it (polygon_corners gives the rectangle).

    Raises:
        MessageError: no point, or a coordinate not finite or beyond MAX_ABS_SI_VALUE.

    """
    xy = polygon_corners(msg)
    (xmin, ymin), (xmax, ymax) = xy.min(axis=0).tolist(), xy.max(axis=0).tolist()
    return xmin, xmax, ymin, ymax


def _marker(ns: str, marker_id: int, kind: int, stamp, frame_id: str, rgba) -> Marker:
    m = Marker()
    m.header.stamp = stamp
    m.header.frame_id = frame_id
    m.ns = ns
    m.id = marker_id
    m.type = kind
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    m.color.r, m.color.g, m.color.b, m.color.a = rgba
    return m


def gait_markers(
    cycle_time_s: float,
    footsteps: Path,
    com: Sequence[float],
    zmp: Sequence[float],
    xu: Sequence[float],
    footprint_m: tuple[float, float],
    region: Sequence[float] | np.ndarray | None,
    com_height_m: float,
    frame_id: str = WORLD_FRAME,
) -> MarkerArray:
    """RViz markers: footsteps (oriented), their headings, CoM, ZMP, x_u and F_est.

    Each footstep is a footprint box turned by its pose's orientation (its yaw) and an arrow
    along its x axis (namespace ``footstep_headings``). region: F_est's bounds
    (x_u^m, x_u^M, y_u^m, y_u^M), or its corners (n, 2) in the world (polygon_corners).
    """
    stamp = seconds_to_time(cycle_time_s)
    out = MarkerArray()
    for i, pose in enumerate(footsteps.poses):
        left = pose.header.frame_id == SOLE_FRAMES[1]
        rgba = (0.1, 0.3, 0.9, 0.6) if left else (0.9, 0.2, 0.2, 0.6)
        m = _marker("footsteps", i, Marker.CUBE, stamp, frame_id, rgba)
        m.pose.position = pose.pose.position
        m.pose.orientation = pose.pose.orientation
        m.scale.x, m.scale.y, m.scale.z = footprint_m[0], footprint_m[1], 0.005
        out.markers.append(m)
        arrow = _marker("footstep_headings", i, Marker.ARROW, stamp, frame_id, rgba[:3] + (1.0,))
        arrow.pose.position = pose.pose.position
        arrow.pose.orientation = pose.pose.orientation
        # shaft length, width and height of an arrow given by its pose
        arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.6 * footprint_m[0], 0.01, 0.01
        out.markers.append(arrow)
    for name, point, z, rgba in (
        ("com", com, com_height_m, (0.1, 0.1, 0.1, 1.0)),
        ("zmp", zmp, 0.0, (0.1, 0.7, 0.2, 1.0)),
        ("x_u", xu, 0.0, (1.0, 0.6, 0.0, 1.0)),
    ):
        m = _marker(name, 0, Marker.SPHERE, stamp, frame_id, rgba)
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (
            float(point[0]),
            float(point[1]),
            z,
        )
        m.scale.x = m.scale.y = m.scale.z = 0.03
        out.markers.append(m)
    if region is not None:
        m = _marker("f_est", 0, Marker.LINE_STRIP, stamp, frame_id, (0.0, 0.6, 0.3, 1.0))
        corners = np.asarray(region, dtype=float)
        if corners.ndim == 1:
            corners = region_corners(corners)
        m.points = [Point(x=x, y=y) for x, y in corners.tolist()]
        m.points.append(Point(x=float(corners[0, 0]), y=float(corners[0, 1])))
        m.scale.x = 0.005
        out.markers.append(m)
    return out


def diagnostics(
    node_name: str, t_s: float, level: bytes, message: str, values: Mapping[str, object]
) -> DiagnosticArray:
    """A DiagnosticArray with one status ``ismpc_ros: <node_name>`` stamped t_s [s].

    level: DiagnosticStatus.OK, WARN or ERROR (the value of a node's condition).
    """
    msg = DiagnosticArray()
    msg.header.stamp = seconds_to_time(max(0.0, t_s))
    status = DiagnosticStatus(
        level=level, name=f"ismpc_ros: {node_name}", hardware_id="ismpc_ros", message=message
    )
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    msg.status = [status]
    return msg

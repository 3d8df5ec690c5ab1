"""A robot body's sensors and ground truth as standard messages, and its command inputs.

What ``nao_sim_node`` publishes (the interfaces of a real NAO: joint states, IMU, the wrench
under each sole; and, on its own namespace, the simulator's ground truth) and what it reads
(joint commands, joint stiffnesses, an external wrench), converted both ways with checks. Pure
functions over numpy arrays and messages: no MuJoCo, no node.

Conventions: world frame z up; quaternions are (w, x, y, z) on the core side, as MuJoCo's; a
sole wrench is the ground's wrench on the sole, in the sole frame, about its origin; stiffness
is the fraction of a motor's torque in [0, 1], carried in ``sensor_msgs/JointState.effort``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from geometry_msgs.msg import Pose, PoseArray, PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, JointState

from ismpc_ros.sim.ground_truth_state import GroundTruth

from .errors import MessageError, check_floats
from .stamps import checked_time_ns, ns_to_time

#: the frames of the ground truth
WORLD_FRAME = "world"
COM_FRAME = "com"
TORSO_FRAME = "torso"
#: the order of the soles in the ground truth's PoseArray
SOLE_FRAMES = ("l_sole", "r_sole")


def _pose(position: Sequence[float], quaternion_wxyz: Sequence[float]) -> Pose:
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in position[:3])
    w, x, y, z = (float(v) for v in quaternion_wxyz)
    pose.orientation.w, pose.orientation.x = w, x
    pose.orientation.y, pose.orientation.z = y, z
    return pose


def joint_state(
    t_ns: int,
    names: Sequence[str],
    positions: Sequence[float],
    velocities: Sequence[float] | None = None,
    efforts: Sequence[float] | None = None,
) -> JointState:
    """A sensor_msgs/JointState stamped t_ns: measured joints, or stiffnesses in ``effort``."""
    msg = JointState()
    msg.header.stamp = ns_to_time(t_ns)
    msg.name = list(names)
    msg.position = [float(v) for v in positions]
    if velocities is not None:
        msg.velocity = [float(v) for v in velocities]
    if efforts is not None:
        msg.effort = [float(v) for v in efforts]
    return msg


def stiffness_to_joint_state(t_ns: int, stiffness: Mapping[str, float]) -> JointState:
    """The stiffness of each named joint in [0, 1], in ``effort`` (no positions)."""
    msg = JointState()
    msg.header.stamp = ns_to_time(t_ns)
    msg.name = list(stiffness)
    msg.effort = [float(v) for v in stiffness.values()]
    return msg


def _named_values(msg: JointState, values: Sequence[float], what: str) -> dict[str, float]:
    names = list(msg.name)
    if not names:
        raise MessageError("sensor_msgs/JointState name", [], "no joint")
    if len(values) != len(names):
        raise MessageError(
            f"sensor_msgs/JointState {what}",
            len(values),
            f"values for {len(names)} names: one per name expected",
        )
    if len(set(names)) != len(names):
        twice = next(name for i, name in enumerate(names) if name in names[:i])
        raise MessageError("sensor_msgs/JointState name", twice, "named twice")
    out = {}
    for name, value in zip(names, values):
        check_floats((float(value),), f"sensor_msgs/JointState {what}[{name}]")
        out[name] = float(value)
    return out


def joint_state_to_command(msg: JointState) -> tuple[int, dict[str, float]]:
    """(stamp [ns], name -> angle [rad]) of a joint command; every entry must be usable.

    Unlike a measured state (where a driver may report NaN for a joint it does not
    measure), a command with a non-finite angle is refused as a whole.

    Raises:
        MessageError: a bad stamp, no name, a name twice, names and positions of different
            lengths, or an angle not finite or beyond MAX_ABS_SI_VALUE.

    """
    t_ns = checked_time_ns(msg.header.stamp, "sensor_msgs/JointState header.stamp")
    return t_ns, _named_values(msg, msg.position, "position")


def joint_state_to_stiffness(msg: JointState) -> tuple[int, dict[str, float]]:
    """(stamp [ns], name -> stiffness) of a stiffness message (values in ``effort``).

    Raises:
        MessageError: as joint_state_to_command, for ``effort``.

    """
    t_ns = checked_time_ns(msg.header.stamp, "sensor_msgs/JointState header.stamp")
    return t_ns, _named_values(msg, msg.effort, "effort")


def imu_message(
    t_ns: int,
    quaternion_wxyz: Sequence[float],
    angular_velocity_radps: Sequence[float],
    linear_acceleration_mps2: Sequence[float],
    frame_id: str = "imu",
    orientation_variance: float = 0.0,
    gyro_variance: float = 0.0,
    accel_variance: float = 0.0,
) -> Imu:
    """sensor_msgs/Imu: orientation in the world, gyro and accelerometer in the IMU frame."""
    msg = Imu()
    msg.header.stamp = ns_to_time(t_ns)
    msg.header.frame_id = frame_id
    w, x, y, z = (float(v) for v in quaternion_wxyz)
    msg.orientation.w, msg.orientation.x, msg.orientation.y, msg.orientation.z = w, x, y, z
    g = [float(v) for v in angular_velocity_radps]
    a = [float(v) for v in linear_acceleration_mps2]
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = g
    msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = a
    for field, variance in (
        ("orientation_covariance", orientation_variance),
        ("angular_velocity_covariance", gyro_variance),
        ("linear_acceleration_covariance", accel_variance),
    ):
        covariance = np.zeros(9)
        covariance[[0, 4, 8]] = variance
        setattr(msg, field, covariance)
    return msg


def imu_accelerometer(msg: Imu) -> np.ndarray | None:
    """An Imu message's linear acceleration [m/s^2, IMU frame], None where it has none.

    sensor_msgs/Imu says "no estimate" with element 0 of the covariance at -1; a reading
    that is not finite is none either.
    """
    if msg.linear_acceleration_covariance[0] == -1.0:
        return None
    a = msg.linear_acceleration
    value = np.array([a.x, a.y, a.z], dtype=float)
    return value if np.all(np.isfinite(value)) else None


def sole_wrench_message(
    t_ns: int, force_n: Sequence[float], torque_nm: Sequence[float], frame_id: str
) -> WrenchStamped:
    """The ground's wrench on a sole, in the sole frame about its origin."""
    msg = WrenchStamped()
    msg.header.stamp = ns_to_time(t_ns)
    msg.header.frame_id = frame_id
    f, m = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z = (float(v) for v in force_n)
    m.x, m.y, m.z = (float(v) for v in torque_nm)
    return msg


def wrench_message_to_wrench(msg: WrenchStamped) -> tuple[int, np.ndarray, np.ndarray]:
    """(start [ns], force (3,) [N], torque (3,) [N m]) of an external wrench message.

    Raises:
        MessageError: a bad stamp, or a force or torque not finite or beyond MAX_ABS_SI_VALUE.

    """
    start_ns = checked_time_ns(msg.header.stamp, "geometry_msgs/WrenchStamped header.stamp")
    f, m = msg.wrench.force, msg.wrench.torque
    force, torque = (f.x, f.y, f.z), (m.x, m.y, m.z)
    check_floats(force, "geometry_msgs/WrenchStamped wrench.force")
    check_floats(torque, "geometry_msgs/WrenchStamped wrench.torque")
    return start_ns, np.array(force), np.array(torque)


def com_ground_truth_message(
    t_ns: int, com_position_m: Sequence[float], com_velocity_mps: Sequence[float]
) -> Odometry:
    """The whole-body CoM (x, y, z) and its velocity as nav_msgs/Odometry, world -> com."""
    msg = Odometry()
    msg.header.stamp = ns_to_time(t_ns)
    msg.header.frame_id = WORLD_FRAME
    msg.child_frame_id = COM_FRAME
    msg.pose.pose = _pose(com_position_m, (1.0, 0.0, 0.0, 0.0))
    v = msg.twist.twist.linear
    v.x, v.y, v.z = (float(c) for c in com_velocity_mps[:3])
    return msg


def pose_message(
    t_ns: int, position_m: Sequence[float], quaternion_wxyz: Sequence[float], frame_id: str
) -> PoseStamped:
    """A pose in the world (the torso's), geometry_msgs/PoseStamped; frame_id names the link."""
    msg = PoseStamped()
    msg.header.stamp = ns_to_time(t_ns)
    msg.header.frame_id = frame_id
    msg.pose = _pose(position_m, quaternion_wxyz)
    return msg


def soles_message(
    t_ns: int, poses: Sequence[tuple[Sequence[float], Sequence[float]]]
) -> PoseArray:
    """Both sole frames in the world, (position, quaternion wxyz) in SOLE_FRAMES order."""
    msg = PoseArray()
    msg.header.stamp = ns_to_time(t_ns)
    msg.header.frame_id = WORLD_FRAME
    msg.poses = [_pose(p, q) for p, q in poses]
    return msg


def ground_truth_of(com: Odometry, soles: PoseArray) -> tuple[int, GroundTruth]:
    """(stamp [ns], GroundTruth) of the ground-truth CoM and sole messages of one instant.

    Raises:
        MessageError: different stamps, not two soles, or a value not finite or beyond
            MAX_ABS_SI_VALUE.

    """
    t_ns = checked_time_ns(com.header.stamp, "nav_msgs/Odometry header.stamp")
    soles_ns = checked_time_ns(soles.header.stamp, "geometry_msgs/PoseArray header.stamp")
    if soles_ns != t_ns:
        raise MessageError("geometry_msgs/PoseArray header.stamp", soles_ns, f"not {t_ns} ns")
    if len(soles.poses) != len(SOLE_FRAMES):
        raise MessageError("geometry_msgs/PoseArray poses", len(soles.poses), "two soles expected")
    p, v = com.pose.pose.position, com.twist.twist.linear
    position, velocity = (p.x, p.y, p.z), (v.x, v.y, v.z)
    check_floats(position, "nav_msgs/Odometry pose.pose.position")
    check_floats(velocity, "nav_msgs/Odometry twist.twist.linear")
    xy = []
    for pose in soles.poses:
        sole = (pose.position.x, pose.position.y)
        check_floats(sole, "geometry_msgs/PoseArray poses[].position")
        xy.append(np.array(sole))
    return t_ns, GroundTruth(np.array(position), np.array(velocity), xy[0], xy[1])

"""state_estimator_node: the controller's ``com_state`` from NAO's own sensors.

Inputs, one packet per LoLA cycle (12 ms), matched by stamp: ``joint_states``
(sensor_msgs/JointState, the measured angles by Aldebaran name), ``imu`` (sensor_msgs/Imu: its
orientation's roll and pitch), ``l_sole_wrench`` and ``r_sole_wrench``
(geometry_msgs/WrenchStamped: the ground's wrench on each sole, in the sole frame about its
origin; a robot's FSRs give the vertical force and the centre of pressure, which is the same
information). Each complete packet goes through leg odometry
(``robots/nao/leg_odometry.LegOdometry``: the support foot with hysteresis, the floating base
through the support sole's kinematics on the package's model or ``urdf_path``, the whole-body
CoM position and velocity in the odometry frame, the measured ZMP), which never jumps at a
support switch.

At each control instant t_k the measurement is the last packet stamped at or before t_k,
carried forward to t_k by its velocity; t_k is due once a packet stamped at or after t_k has
come (deterministic in lock-step: the simulator publishes the packet after t_k before it waits
for the controller). From there, ``anchored_state.AnchoredStateNode``: measured from the
support sole, placed where the plan has it, blended by the LIP observer, published as
``com_state`` (nav_msgs/Odometry, stamp t_k). Also published at every packet:
``measured_zmp`` (geometry_msgs/PointStamped, odometry frame ``odom``) and, in the
diagnostics, the support side and its switches.

A packet that cannot be used (a leg angle missing, a non-finite value, an IMU orientation that
is no rotation) is rejected with an ERROR naming the field; the cycle then takes the last good
packet, or the model's prediction.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from geometry_msgs.msg import PointStamped, WrenchStamped
from sensor_msgs.msg import Imu, JointState

from ismpc_ros.core.contact import ContactConfig, SoleWrench
from ismpc_ros.core.errors import IsmpcError
from ismpc_ros.core.footsteps import LEFT
from ismpc_ros.robots.nao.leg_odometry import LegOdometry, OdometryEstimate
from ismpc_ros.robots.nao.model import load_node_model
from ismpc_ros.sim.ground_truth_state import GroundTruth, measurement_at
from msg_adapters.joints import joint_state_to_angles
from msg_adapters.sensors import imu_accelerometer, wrench_message_to_wrench
from msg_adapters.stamps import checked_time_ns, ns_to_time

from .anchored_state import AnchoredStateNode
from .common import (
    CYCLE_QOS,
    NodeConfigError,
    declare_float_parameter,
    declare_parameter,
)
from .lifecycle import run_managed

_PARTS = ("joint_states", "imu", "l_sole_wrench", "r_sole_wrench")


class StateEstimatorNode(AnchoredStateNode):
    """Joint angles, IMU and sole wrenches in, the controller's CoM state out (managed)."""

    def __init__(self) -> None:
        super().__init__(
            "state_estimator_node", "sensors", "state estimator (leg odometry)", timer_capable=True
        )
        self.autostart_now()

    def configure_source(self) -> None:
        """Leg odometry's parameters and model, the sensor subscriptions.

        Raises:
            NodeConfigError: an invalid parameter, after logging which and why.

        """
        urdf = str(
            declare_parameter(
                self, "urdf_path", "", "URDF of the robot ('' = the package's NAO V5 model)"
            )
        )
        switch = declare_float_parameter(
            self,
            "support_switch_fraction",
            0.65,
            0.51,
            1.0,
            "share of the vertical force the other foot must carry to become the support",
        )
        smoothing = declare_float_parameter(
            self,
            "velocity_smoothing",
            0.0,
            0.0,
            0.99,
            "weight of the previous CoM velocity in its low-pass (0: none)",
        )
        tilt_tau = declare_float_parameter(
            self,
            "tilt_time_constant_s",
            0.0,
            0.0,
            10.0,
            "the IMU tilt's complementary filter with the gyro (0: the IMU's angles as they are)",
        )
        fusion_tau = declare_float_parameter(
            self,
            "velocity_fusion_time_constant_s",
            0.0,
            0.0,
            1.0,
            "the CoM velocity's complementary filter with the accelerometer (0: leg "
            "odometry's backward difference alone)",
        )
        try:
            self.odometry = LegOdometry(
                load_node_model(urdf),
                ContactConfig(switch),
                smoothing,
                tilt_time_constant_s=tilt_tau,
                velocity_fusion_time_constant_s=fusion_tau,
            )
        except IsmpcError as exc:
            self.get_logger().fatal(f"invalid parameters: {exc}")
            raise NodeConfigError(2) from None
        self.packets: dict[int, dict[str, Any]] = {}
        self.estimates: dict[int, OdometryEstimate] = {}
        self.latest_stamp_ns = -1
        self.latest_good_ns: int | None = None
        #: leg odometry's times are counted from here [ns]: 0 under sim time, the first packet
        #: on the wall clock (seconds since 1970 would lose microseconds in a float)
        self.epoch_ns: int | None = None if self.timer_clocked else 0
        self.rejected_packets = 0
        self.pub_zmp = self.create_lifecycle_publisher(PointStamped, "measured_zmp", CYCLE_QOS)
        guard = self.health.guard
        part = self.when_active(self.on_part)
        self.create_subscription(
            JointState, "joint_states", guard(lambda m: part("joint_states", m)), 10
        )
        self.create_subscription(Imu, "imu", guard(lambda m: part("imu", m)), 10)
        for side in ("l_sole_wrench", "r_sole_wrench"):
            self.create_subscription(WrenchStamped, side, guard(lambda m, s=side: part(s, m)), 10)

    # --- packets --------------------------------------------------------------------------------
    def on_part(self, part: str, msg: Any) -> None:
        """One part of a sensor packet; a complete packet goes through leg odometry."""
        try:
            stamp = checked_time_ns(msg.header.stamp, f"{part} header.stamp")
        except IsmpcError as exc:
            self.health.reject(self.health.now_s(), part, exc)
            return
        if stamp <= self.latest_stamp_ns:
            if stamp == self.latest_stamp_ns and part == "joint_states":
                # the packet offered again (lock-step waits): our state may have been lost
                self.republish(self.next_ns - self.delta_ns)
            return
        packet = self.packets.setdefault(stamp, {})
        packet[part] = msg
        if len(packet) == len(_PARTS):
            del self.packets[stamp]
            for older in [s for s in self.packets if s < stamp]:
                del self.packets[older]  # an incomplete packet will not be completed
            self.on_packet(stamp, packet)

    def on_packet(self, stamp: int, packet: dict[str, Any]) -> None:
        """Leg odometry of one complete packet, then the cycles it makes due."""
        self.latest_stamp_ns = stamp
        self.health.arrived("sensors")
        if self.epoch_ns is None:
            self.epoch_ns = stamp
        try:
            angles = joint_state_to_angles(packet["joint_states"])
            imu = packet["imu"]
            o, w = imu.orientation, imu.angular_velocity
            contacts = []
            for part in ("l_sole_wrench", "r_sole_wrench"):
                _, force, torque = wrench_message_to_wrench(packet[part])
                contacts.append(SoleWrench(force, torque))
            estimate = self.odometry.update(
                (stamp - self.epoch_ns) * 1e-9,
                angles,
                np.array([o.w, o.x, o.y, o.z]),
                *contacts,
                np.array([w.x, w.y, w.z]),
                imu_accelerometer(imu),
            )
        except IsmpcError as exc:
            self.rejected_packets += 1
            self.health.reject(stamp * 1e-9, "sensors", exc)
        else:
            self.estimates[stamp] = estimate
            self.latest_good_ns = stamp
            if estimate.zmp_xy_m is not None:
                zmp = PointStamped()
                zmp.header.stamp = ns_to_time(stamp)
                zmp.header.frame_id = "odom"
                zmp.point.x, zmp.point.y = (float(v) for v in estimate.zmp_xy_m)
                self.pub_zmp.publish(zmp)
        self.process()

    # --- the measurement of a control instant ---------------------------------------------------
    def measurement_ready(self, t_ns: int) -> bool:
        """A packet at or after t_ns has come (so the last one up to t_ns is known)."""
        return self.latest_stamp_ns >= t_ns

    def measurement(self, t_ns: int) -> GroundTruth:
        """The last good packet up to t_ns, carried forward to t_ns."""
        before = [s for s in self.estimates if s <= t_ns]
        if not before:
            raise IsmpcError(f"no usable sensor packet up to t = {t_ns * 1e-9:.3f} s")
        return measurement_at(self.estimates[max(before)], (t_ns - (self.epoch_ns or 0)) * 1e-9)

    def latest_measurement_ns(self) -> int | None:
        """The latest good packet's stamp [ns]."""
        return self.latest_good_ns

    def forget_before(self, t_ns: int) -> None:
        """Keep the last estimate before t_ns (the next cycle may need it) and later ones."""
        before = [s for s in self.estimates if s < t_ns]
        for stamp in before[:-1] if before else []:
            del self.estimates[stamp]

    def diagnostic_values(self) -> dict[str, Any]:
        """Support side and switches, rejected packets."""
        last = self.odometry.last
        side = "none" if last is None else ("left" if last.support_side == LEFT else "right")
        return {
            "support": side,
            "support_switches": self.odometry.support.switches,
            "rejected_packets": self.rejected_packets,
        }


def main(args: list[str] | None = None) -> int:
    """Console script ``state_estimator_node``; SIGINT and SIGTERM deactivate it first."""
    return run_managed(StateEstimatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())

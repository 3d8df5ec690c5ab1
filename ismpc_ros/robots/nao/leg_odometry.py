"""NAO's floating base and whole-body CoM from its own sensors: leg odometry.

From one sensor packet (LoLA's 12 ms cycle): the measured joint angles, the IMU orientation and
each sole's contact wrench, :class:`LegOdometry` returns the CoM position and velocity, the
sole positions and the measured ZMP in the odometry (world) frame:

1. **Support.** ``core.contact.SupportDetector``: the foot carrying the load, with hysteresis.
2. **Base orientation.** Roll and pitch from the IMU (NAO's inertial board gives them without
   drift); yaw from the support sole, whose world yaw is held while it supports (an IMU's yaw
   drifts, and on flat ground a sole in contact does not turn). With ``tilt_time_constant_s``
   > 0 and the gyro given, roll and pitch pass a complementary filter first: the gyro's rates
   integrated, pulled toward the measured angles with that time constant (a noisy orientation
   would otherwise reach the CoM at the torso's height and its difference, the velocity).
3. **Base position.** The support sole's world position is held while it supports; the torso
   is placed so that the leg kinematics (Pinocchio, ``NaoModel``) put that sole there.
4. **Switch without jumps.** When the support changes, the new support sole is anchored where
   the current estimate has it (its height set to the ground's, 0, and its orientation made
   flat), so the CoM estimate is continuous across the switch.
5. **CoM velocity.** The backward difference of the CoM position between packets (the
   position is continuous, so is the difference), low-passed by ``velocity_smoothing``
   (0: none). A real NAO gives no joint velocities. With ``velocity_fusion_time_constant_s``
   > 0 and the accelerometer given, the torso's velocity is the accelerometer's integral
   pulled toward odometry's with that time constant (a complementary filter), and the CoM's
   is the torso's plus the difference of the CoM's place relative to the torso (from the
   joint angles alone): an anchor that slides or rolls for a packet (a landing foot under a
   light load) then no longer reaches the velocity whole (one packet's jump of a few mm reads
   0.3-0.5 m/s in the backward difference).

The odometry frame starts with the first support sole at ``initial_support_xy`` (default: the
sole's place in the walk's first stance, +-5 cm) and yaw 0. Where a foot slips, odometry does
not know: its frame drifts from the world by the slips, as on every robot; the controller
measures the CoM from the support sole (``sim.ground_truth_state``), which that drift does not
touch. What is NAO-specific here is the model and its frames (``NaoModel``); the method is
any biped's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ...core.contact import ContactConfig, SoleWrench, SupportDetector, measured_zmp
from ...core.errors import ConfigError, KinematicsError
from ...core.footsteps import LEFT, RIGHT
from .model import NaoModel, load_nao_model

#: what an accelerometer at rest reads (its specific force), odometry frame, z up [m/s^2]
_GRAVITY = np.array([0.0, 0.0, 9.81])


@dataclass(frozen=True)
class OdometryEstimate:
    """What leg odometry measures at one packet (odometry frame, SI units).

    Attributes:
        t_s: the packet's time [s].
        support_side: core.footsteps.LEFT or RIGHT.
        com_position_m: whole-body CoM (3,).
        com_velocity_mps: its velocity (3,).
        left_sole_m: l_sole origin (3,).
        right_sole_m: r_sole origin (3,).
        zmp_xy_m: measured ZMP (2,), None without load.
        torso_rotation: the torso's rotation (3, 3).

    """

    t_s: float
    support_side: int
    com_position_m: np.ndarray
    com_velocity_mps: np.ndarray
    left_sole_m: np.ndarray
    right_sole_m: np.ndarray
    zmp_xy_m: np.ndarray | None
    torso_rotation: np.ndarray

    def sole_xy(self, side: int) -> np.ndarray:
        """The sole of a side, (x, y) [m]."""
        return (self.left_sole_m if side == LEFT else self.right_sole_m)[:2]


def _yaw(rotation: np.ndarray) -> float:
    """Heading of a rotation: the angle of its x axis projected on the ground."""
    return math.atan2(rotation[1, 0], rotation[0, 0])


def _rz(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def roll_pitch(quaternion_wxyz: np.ndarray) -> tuple[float, float]:
    """Roll and pitch [rad] of an orientation R = Rz(yaw) Ry(pitch) Rx(roll)."""
    w, x, y, z = (float(v) for v in quaternion_wxyz)
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if not (np.isfinite(norm) and norm > 1e-6):
        raise KinematicsError("IMU orientation is not a rotation", [w, x, y, z])
    r = pin.Quaternion(w / norm, x / norm, y / norm, z / norm).toRotationMatrix()
    return math.atan2(r[2, 1], r[2, 2]), -math.asin(max(-1.0, min(1.0, r[2, 0])))


def tilt_rotation(roll_rad: float, pitch_rad: float) -> np.ndarray:
    """Ry(pitch) Rx(roll)."""
    return pin.rpy.rpyToMatrix(float(roll_rad), float(pitch_rad), 0.0)


class TiltFilter:
    """Roll and pitch from the gyro's rates, pulled toward the measured angles (complementary).

    Each step integrates the Euler-angle rates of the body rates omega (torso frame) over dt,
    then moves the angles dt / (tau + dt) of the way to the measurement: the gyro passes above
    1 / (2 pi tau), the measured angles below.
    """

    def __init__(self, time_constant_s: float) -> None:
        if not time_constant_s >= 0.0:
            raise ConfigError("tilt_time_constant_s", time_constant_s, "must be >= 0")
        self.time_constant_s = float(time_constant_s)
        self.angles: np.ndarray | None = None

    def update(self, measured: tuple[float, float], gyro_radps: np.ndarray, dt_s: float) -> None:
        """One step; measured = (roll, pitch) [rad], gyro in the torso frame [rad/s]."""
        target = np.asarray(measured, dtype=float)
        if self.angles is None or dt_s <= 0.0 or self.time_constant_s == 0.0:
            self.angles = target
            return
        roll, pitch = self.angles
        wx, wy, wz = (float(v) for v in gyro_radps)
        rates = np.array(
            [
                wx + math.tan(pitch) * (math.sin(roll) * wy + math.cos(roll) * wz),
                math.cos(roll) * wy - math.sin(roll) * wz,
            ]
        )
        predicted = self.angles + rates * dt_s
        self.angles = predicted + dt_s / (self.time_constant_s + dt_s) * (target - predicted)


class LegOdometry:
    """Floating base, CoM and ZMP from joint angles, IMU and sole wrenches (one NAO model).

    Args:
        model: the NAO model (default: the package's).
        contact: support switch thresholds.
        velocity_smoothing: weight of the previous velocity in the low-pass, in [0, 1).
        tilt_time_constant_s: the tilt filter's time constant (0: the IMU's angles as they
            are) [s].
        initial_support_xy: where the first support sole is, by side [m] (default +-5 cm).
        velocity_fusion_time_constant_s: the CoM velocity's complementary filter with the
            accelerometer (0: odometry's backward difference alone) [s].

    """

    def __init__(
        self,
        model: NaoModel | None = None,
        contact: ContactConfig | None = None,
        velocity_smoothing: float = 0.0,
        initial_support_xy: Mapping[int, tuple[float, float]] | None = None,
        tilt_time_constant_s: float = 0.0,
        velocity_fusion_time_constant_s: float = 0.0,
    ) -> None:
        if not 0.0 <= velocity_smoothing < 1.0:
            raise ConfigError("velocity_smoothing", velocity_smoothing, "must be in [0, 1)")
        tau = velocity_fusion_time_constant_s
        if not (math.isfinite(tau) and tau >= 0.0):
            raise ConfigError("velocity_fusion_time_constant_s", tau, "must be >= 0")
        self.velocity_fusion_time_constant_s = float(tau)
        self.model = model or load_nao_model()
        self.support = SupportDetector(contact)
        self.velocity_smoothing = float(velocity_smoothing)
        self.tilt = TiltFilter(tilt_time_constant_s)
        self.initial_support_xy = dict(
            initial_support_xy or {LEFT: (0.0, 0.05), RIGHT: (0.0, -0.05)}
        )
        self.anchor_position: np.ndarray | None = None  # the support sole, odometry frame
        self.anchor_yaw = 0.0
        self.anchor_side: int | None = None
        self.last: OdometryEstimate | None = None
        #: the last packet's torso origin, CoM relative to the torso and fused torso velocity
        #: (0 without the fusion), odometry frame: the next packet's differences start from them
        self._torso: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def reset(self) -> None:
        """Forget the anchor and the last estimate (the next packet starts a new frame)."""
        self.support = SupportDetector(self.support.config)
        self.tilt = TiltFilter(self.tilt.time_constant_s)
        self.anchor_position, self.anchor_side, self.last = None, None, None
        self._torso = None

    def update(
        self,
        t_s: float,
        joint_angles: Mapping[str, float],
        imu_quaternion_wxyz: np.ndarray,
        left: SoleWrench,
        right: SoleWrench,
        gyro_radps: np.ndarray | None = None,
        accel_mps2: np.ndarray | None = None,
    ) -> OdometryEstimate:
        """The estimate of one sensor packet (packets in time order).

        gyro_radps feeds the tilt filter, accel_mps2 (the accelerometer's specific force in
        the IMU frame, +g up at rest) the velocity's; either may be None.

        Raises:
            KinematicsError: a leg angle missing or not finite, an IMU orientation that is no
                rotation, a non-finite wrench.

        """
        for name, contact in (("left", left), ("right", right)):
            if not (
                np.all(np.isfinite(contact.force_n)) and np.all(np.isfinite(contact.torque_nm))
            ):
                raise KinematicsError(f"{name} sole wrench is not finite", contact.force_n)
        leg_q = self.model.leg_vector(joint_angles)
        measured_tilt = roll_pitch(np.asarray(imu_quaternion_wxyz, dtype=float))
        if gyro_radps is None or not np.all(np.isfinite(gyro_radps)):
            self.tilt.angles = np.asarray(measured_tilt)  # no gyro: the angles as measured
        else:
            dt = t_s - self.last.t_s if self.last is not None else 0.0
            self.tilt.update(measured_tilt, np.asarray(gyro_radps, dtype=float), dt)
        assert self.tilt.angles is not None
        tilt = tilt_rotation(*self.tilt.angles)
        side = self.support.update(left.force_n[2], right.force_n[2])
        if side is None:
            side = self.anchor_side if self.anchor_side is not None else LEFT
        kin = self.model.forward(leg_q)  # torso frame
        soles = {LEFT: kin.left_sole, RIGHT: kin.right_sole}
        if self.anchor_side is None:
            x, y = self.initial_support_xy[side]
            self.anchor_position = np.array([x, y, 0.0])
            self.anchor_yaw = 0.0
            self.anchor_side = side
        elif side != self.anchor_side:
            # anchor the new support where the current estimate (old anchor) has it
            rotation, base = self._base(tilt, soles[self.anchor_side])
            new_sole = base + rotation @ soles[side].translation
            self.anchor_position = np.array([new_sole[0], new_sole[1], 0.0])
            self.anchor_yaw = _yaw(rotation @ soles[side].rotation)
            self.anchor_side = side
        rotation, base = self._base(tilt, soles[self.anchor_side])
        com_in_torso = rotation @ kin.com  # the CoM relative to the torso, odometry frame
        com = base + com_in_torso
        left_sole = base + rotation @ kin.left_sole.translation
        right_sole = base + rotation @ kin.right_sole.translation
        velocity = np.zeros(3)
        previous = self._torso
        torso_velocity = np.zeros(3) if previous is None else previous[2]
        if self.last is not None and t_s > self.last.t_s:
            dt = t_s - self.last.t_s
            difference = (com - self.last.com_position_m) / dt
            tau = self.velocity_fusion_time_constant_s
            if tau > 0.0 and previous is not None:
                torso_velocity = (base - previous[0]) / dt  # odometry's
                if accel_mps2 is not None and np.all(np.isfinite(accel_mps2)):
                    # the accelerometer's integral, pulled toward odometry (gain dt / (tau +
                    # dt) per packet); then the CoM's place relative to the torso
                    predicted = previous[2] + (rotation @ np.asarray(accel_mps2) - _GRAVITY) * dt
                    torso_velocity = predicted + dt / (tau + dt) * (torso_velocity - predicted)
                    difference = torso_velocity + (com_in_torso - previous[1]) / dt
            a = self.velocity_smoothing
            velocity = a * self.last.com_velocity_mps + (1.0 - a) * difference
        elif self.last is not None:
            velocity = self.last.com_velocity_mps
        self._torso = (base, com_in_torso, torso_velocity)
        cops = []
        for contact, sole_pose, sole_world in (
            (left, kin.left_sole, left_sole),
            (right, kin.right_sole, right_sole),
        ):
            cop = contact.cop_m()
            if cop is None:
                cops.append(None)
                continue
            offset = rotation @ sole_pose.rotation @ np.array([cop[0], cop[1], 0.0])
            cops.append((sole_world + offset)[:2])
        zmp = measured_zmp(cops[0], float(left.force_n[2]), cops[1], float(right.force_n[2]))
        estimate = OdometryEstimate(
            t_s=float(t_s),
            support_side=int(self.anchor_side),
            com_position_m=com,
            com_velocity_mps=velocity,
            left_sole_m=left_sole,
            right_sole_m=right_sole,
            zmp_xy_m=zmp,
            torso_rotation=rotation,
        )
        self.last = estimate
        return estimate

    def _base(self, tilt: np.ndarray, support: pin.SE3) -> tuple[np.ndarray, np.ndarray]:
        """Torso rotation and position that put the support sole on its anchor."""
        assert self.anchor_position is not None
        yaw = self.anchor_yaw - _yaw(tilt @ support.rotation)
        rotation = _rz(yaw) @ tilt
        return rotation, self.anchor_position - rotation @ support.translation

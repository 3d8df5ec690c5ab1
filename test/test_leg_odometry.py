"""Leg odometry (robots/nao/leg_odometry) against Pinocchio's own placement, and on the body."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from ismpc_ros.core.contact import SoleWrench
from ismpc_ros.core.errors import KinematicsError
from ismpc_ros.core.footsteps import LEFT, RIGHT
from ismpc_ros.robots.nao.bridge import NaoBridge, gait_reference
from ismpc_ros.robots.nao.leg_odometry import LegOdometry
from ismpc_ros.robots.nao.model import load_nao_model


@pytest.fixture(scope="module")
def model():
    return load_nao_model()


def standing_angles(y_m=0.05, com_x_m=0.0):
    """The bridge's standing command: both soles flat at (0, +-y), the CoM over com_x."""
    bridge = NaoBridge()
    table = np.array([[com_x_m, 0.0, 0.245], [0, 0, 0], [0.0, y_m, 0.0], [0.0, -y_m, 0.0]])
    bridge.add_reference(
        gait_reference(0, 50_000_000, table, np.zeros((4, 3)), table, np.zeros((4, 3))),
        wall_time_s=0.0,
    )
    return bridge.due_commands(0, wall_time_s=0.0)[0].positions


def placed(model, angles, side, sole_world: pin.SE3):
    """Oracle: the torso pose that puts the side's sole at sole_world; CoM and soles in world."""
    leg_q = model.leg_vector(angles)
    kin = model.forward(leg_q)
    sole = kin.left_sole if side == LEFT else kin.right_sole
    base = sole_world * sole.inverse()
    world = model.forward(leg_q, base)
    return base, world


def contact(fz):
    return SoleWrench(np.array([0.0, 0.0, fz]), np.zeros(3))


def quaternion_wxyz(rotation):
    q = pin.Quaternion(rotation)
    return np.array([q.w, q.x, q.y, q.z])


def test_the_com_is_where_pinocchio_puts_it_for_the_anchored_support(model):
    angles = standing_angles()
    # a tilted torso: the left leg bent so that its sole stays flat (roll, pitch of the torso)
    angles = dict(angles, LHipRoll=angles["LHipRoll"] + 0.02, LAnklePitch=angles["LAnklePitch"])
    sole_world = pin.SE3(np.eye(3), np.array([0.0, 0.05, 0.0]))
    base, world = placed(model, angles, LEFT, sole_world)
    odometry = LegOdometry(model)
    estimate = odometry.update(
        0.0, angles, quaternion_wxyz(base.rotation), contact(50.0), contact(0.0)
    )
    assert estimate.support_side == LEFT
    np.testing.assert_allclose(estimate.com_position_m, world.com, atol=1e-9)
    np.testing.assert_allclose(estimate.right_sole_m, world.right_sole.translation, atol=1e-9)
    np.testing.assert_allclose(estimate.torso_rotation, base.rotation, atol=1e-9)


def test_a_yawed_imu_changes_nothing_the_support_sole_holds_the_heading(model):
    angles = standing_angles()
    base, world = placed(model, angles, LEFT, pin.SE3(np.eye(3), np.array([0.0, 0.05, 0.0])))
    yawed = pin.rpy.rpyToMatrix(0.0, 0.0, 0.7) @ base.rotation  # an IMU's drifting yaw
    estimate = LegOdometry(model).update(
        0.0, angles, quaternion_wxyz(yawed), contact(50.0), contact(0.0)
    )
    np.testing.assert_allclose(estimate.com_position_m, world.com, atol=1e-9)


def test_the_support_switch_does_not_move_the_estimate(model):
    angles = standing_angles()
    base, world = placed(model, angles, LEFT, pin.SE3(np.eye(3), np.array([0.0, 0.05, 0.0])))
    imu = quaternion_wxyz(base.rotation)
    odometry = LegOdometry(model)
    before = odometry.update(0.0, angles, imu, contact(40.0), contact(10.0))
    after = odometry.update(0.012, angles, imu, contact(10.0), contact(40.0))
    assert (before.support_side, after.support_side) == (LEFT, RIGHT)
    np.testing.assert_allclose(after.com_position_m, before.com_position_m, atol=1e-6)
    np.testing.assert_allclose(after.com_velocity_mps, 0.0, atol=1e-3)
    # atol: the sole's x is a numerical zero (3e-11 m) whose last bits differ between CPUs
    np.testing.assert_allclose(
        odometry.anchor_position[:2], world.right_sole.translation[:2], rtol=0, atol=1e-9
    )


def test_the_velocity_is_the_difference_of_the_positions(model):
    odometry = LegOdometry(model)
    first = standing_angles(com_x_m=0.0)
    second = standing_angles(com_x_m=0.002)
    base, _ = placed(model, first, LEFT, pin.SE3.Identity())
    imu = quaternion_wxyz(base.rotation)
    a = odometry.update(0.0, first, imu, contact(50.0), contact(20.0))
    b = odometry.update(0.010, second, imu, contact(50.0), contact(20.0))
    np.testing.assert_allclose(
        b.com_velocity_mps, (b.com_position_m - a.com_position_m) / 0.010, atol=1e-12
    )
    assert b.com_velocity_mps[0] == pytest.approx(0.2, abs=0.02)  # 2 mm in 10 ms


def test_the_zmp_is_the_centre_of_pressure_of_the_loaded_sole(model):
    angles = standing_angles()
    base, world = placed(model, angles, LEFT, pin.SE3(np.eye(3), np.array([0.0, 0.05, 0.0])))
    # 2 cm in front of the left sole's origin: torque about y = -x * fz
    left = SoleWrench(np.array([0.0, 0.0, 50.0]), np.array([0.0, -0.02 * 50.0, 0.0]))
    estimate = LegOdometry(model).update(
        0.0, angles, quaternion_wxyz(base.rotation), left, contact(0.0)
    )
    np.testing.assert_allclose(estimate.zmp_xy_m, [0.02, 0.05], atol=1e-9)


def test_unusable_packets_are_refused_naming_the_field(model):
    angles = standing_angles()
    odometry = LegOdometry(model)
    with pytest.raises(KinematicsError, match="IMU"):
        odometry.update(0.0, angles, np.zeros(4), contact(50.0), contact(0.0))
    with pytest.raises(KinematicsError, match="wrench"):
        odometry.update(0.0, angles, np.array([1, 0, 0, 0]), contact(np.nan), contact(0.0))
    with pytest.raises(KinematicsError):
        odometry.update(0.0, {"LKneePitch": 0.1}, np.array([1, 0, 0, 0]), contact(50), contact(0))


def test_on_the_walking_body_the_estimate_meets_the_issue_bounds():
    """3 s walk on the MuJoCo body, closed on the estimator: CoM and velocity errors."""
    from ismpc_ros.sim.body_loop import BodyWalkSettings, run_body_walk

    walk = run_body_walk(BodyWalkSettings(duration_s=3.0, state_source="estimator"))
    assert not walk["fell"], walk["failure"]
    com, velocity = walk["estimator_com_error_mm"], walk["estimator_velocity_error_mps"]
    assert com["median"] <= 3.0 and com["p99"] <= 10.0, com
    assert velocity["p99"] <= 0.05, velocity


def test_the_tilt_filter_follows_the_gyro_fast_and_the_angles_slowly():
    from ismpc_ros.robots.nao.leg_odometry import TiltFilter

    steady = TiltFilter(0.1)
    steady.update((0.0, 0.0), np.zeros(3), 0.0)
    for _ in range(100):  # 1.2 s of a constant measured tilt, no rotation rate
        steady.update((0.02, -0.01), np.zeros(3), 0.012)
    np.testing.assert_allclose(steady.angles, [0.02, -0.01], atol=1e-6)
    turning = TiltFilter(1e6)  # the gyro alone: integrates the rates
    turning.update((0.0, 0.0), np.zeros(3), 0.0)
    for _ in range(10):
        turning.update((0.0, 0.0), np.array([0.5, -0.2, 0.0]), 0.01)
    np.testing.assert_allclose(turning.angles, [0.05, -0.02], rtol=1e-3)
    raw = TiltFilter(0.0)
    raw.update((0.03, 0.01), np.array([9.0, 9.0, 9.0]), 0.01)
    np.testing.assert_allclose(raw.angles, [0.03, 0.01])


def _slid_packets(model, tau, slip_m=0.005, dt=0.012):
    """Two packets 12 ms apart between which the torso is placed `slip_m` further back.

    As when the anchored sole slides: the joint angles say the CoM moved by 2 mm relative to
    the support, the accelerometer (gravity only) that the torso did not accelerate.
    """
    first = standing_angles(com_x_m=0.0)
    second = standing_angles(com_x_m=slip_m)
    base, _ = placed(model, first, LEFT, pin.SE3.Identity())
    imu = quaternion_wxyz(base.rotation)
    at_rest = base.rotation.T @ np.array([0.0, 0.0, 9.81])  # the specific force at rest
    odometry = LegOdometry(model, velocity_fusion_time_constant_s=tau)
    a = odometry.update(0.0, first, imu, contact(50.0), contact(20.0), None, at_rest)
    b = odometry.update(dt, second, imu, contact(50.0), contact(20.0), None, at_rest)
    return a, b, odometry


def test_the_fused_velocity_takes_a_jump_of_the_anchor_at_the_filters_gain(model):
    dt, tau = 0.012, 0.05
    a, plain, _ = _slid_packets(model, 0.0)
    np.testing.assert_allclose(
        plain.com_velocity_mps, (plain.com_position_m - a.com_position_m) / dt, atol=1e-12
    )
    before, fused, _ = _slid_packets(model, tau)
    np.testing.assert_allclose(fused.com_position_m, plain.com_position_m, atol=1e-15)
    # the torso's share of the jump is taken at the gain dt / (tau + dt), the CoM's motion
    # relative to the torso (from the joint angles) whole
    kin_a = model.forward(model.leg_vector(standing_angles(com_x_m=0.0)))
    kin_b = model.forward(model.leg_vector(standing_angles(com_x_m=0.005)))
    relative = (fused.torso_rotation @ kin_b.com - before.torso_rotation @ kin_a.com) / dt
    torso = plain.com_velocity_mps - relative
    np.testing.assert_allclose(
        fused.com_velocity_mps, relative + dt / (tau + dt) * torso, atol=1e-12
    )
    assert abs(fused.com_velocity_mps[0]) < 0.3 * abs(plain.com_velocity_mps[0])


def test_the_fused_velocity_converges_to_odometrys_at_its_time_constant(model):
    # odometry says the torso moves steadily at 0.1 m/s (the anchor moved by 1.2 mm per
    # packet, the joints still) and the accelerometer reads no acceleration: the fused
    # velocity starts at rest and closes the gap by the gain k = dt / (tau + dt) per packet,
    # v_n = v (1 - (1 - k)^n)
    dt, tau, speed = 0.012, 0.05, 0.1
    angles = standing_angles()
    level = quaternion_wxyz(np.eye(3))
    at_rest = np.array([0.0, 0.0, 9.81])
    odometry = LegOdometry(model, velocity_fusion_time_constant_s=tau)
    gain = dt / (tau + dt)
    for n in range(12):
        estimate = odometry.update(
            n * dt, angles, level, contact(50.0), contact(20.0), None, at_rest
        )
        if n:
            expected = speed * (1.0 - (1.0 - gain) ** n)
            assert estimate.com_velocity_mps[0] == pytest.approx(expected, rel=1e-9)
        odometry.anchor_position = odometry.anchor_position + np.array([speed * dt, 0.0, 0.0])


def test_the_fusion_time_constant_is_checked_and_a_missing_accelerometer_falls_back(model):
    from ismpc_ros.core.errors import ConfigError

    with pytest.raises(ConfigError, match="velocity_fusion_time_constant_s"):
        LegOdometry(model, velocity_fusion_time_constant_s=-0.1)
    with pytest.raises(ConfigError, match="velocity_fusion_time_constant_s"):
        LegOdometry(model, velocity_fusion_time_constant_s=float("nan"))
    first, second = standing_angles(com_x_m=0.0), standing_angles(com_x_m=0.002)
    base, _ = placed(model, first, LEFT, pin.SE3.Identity())
    imu = quaternion_wxyz(base.rotation)
    odometry = LegOdometry(model, velocity_fusion_time_constant_s=0.05)
    a = odometry.update(0.0, first, imu, contact(50.0), contact(20.0))
    b = odometry.update(0.010, second, imu, contact(50.0), contact(20.0), None, np.full(3, np.nan))
    np.testing.assert_allclose(  # no usable accelerometer: odometry's difference
        b.com_velocity_mps, (b.com_position_m - a.com_position_m) / 0.010, atol=1e-12
    )


def test_on_the_pushed_body_the_fused_velocity_has_no_spike_at_the_landings():
    """A backward pendulum strike the leg odometry's difference misreads at a support switch.

    The campaign's draw that failed with STA on the plain estimator (doc/campaign.md): the
    landing foot bounces and slides under a light load for a packet; the backward difference
    read -0.32 m/s against the body's -0.1, the fused velocity stays within 0.05 m/s.
    """
    from ismpc_ros.research import campaign as cp
    from ismpc_ros.sim.body_loop import run_body_walk

    spec = cp.CampaignSpec(
        direction="back",
        pendulum=(2.0, 0.6),
        pendulum_angles_deg=(14.0,),
        trials=7,
        engine="offline",
        sta_modes=(True,),
    )
    trial = cp.aligned_trial(cp.draw_trials(spec)[6], "offline")
    errors = {}
    for tau in (0.0, 0.05):
        settings = cp.body_walk_settings(trial, 3.6)
        walk = run_body_walk(replace(settings, velocity_fusion_time_constant_s=tau))
        errors[tau] = np.abs(np.array(walk["series"]["estimator_velocity_error"])[:, 0]).max()
    assert errors[0.0] > 0.2, errors  # the spike (the plain estimator's, as traced)
    assert errors[0.05] < 0.06, errors


def test_an_imu_message_says_whether_it_has_an_accelerometer():
    # state_estimator_node's reading: sensor_msgs/Imu's "no estimate" (covariance[0] = -1)
    # and a non-finite reading give none, and the fusion then takes odometry's difference
    from msg_adapters.sensors import imu_accelerometer, imu_message

    msg = imu_message(0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.1, -0.2, 9.8))
    np.testing.assert_array_equal(imu_accelerometer(msg), [0.1, -0.2, 9.8])
    msg.linear_acceleration_covariance[0] = -1.0
    assert imu_accelerometer(msg) is None
    msg = imu_message(0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.1, float("nan"), 9.8))
    assert imu_accelerometer(msg) is None

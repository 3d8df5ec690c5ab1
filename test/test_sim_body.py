"""The MuJoCo body (ismpc_ros.sim.mujoco_body) with NAO's constants: outputs, physics, limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from ismpc_ros.robots.nao.body import nao_body_constants, nao_urdf_path  # noqa: E402
from ismpc_ros.robots.nao.bridge import NaoBridge, gait_reference  # noqa: E402
from ismpc_ros.robots.nao.joints import JOINT_STATE_NAMES, POSITION_LIMITS  # noqa: E402
from ismpc_ros.sim.mujoco_body import (  # noqa: E402
    BodyError,
    MujocoBody,
    Pendulum,
    SimOptions,
    Wrench,
)

PUBLIC_URDF = "/work/shared/reference/nao/nao_v50.urdf"


@pytest.fixture(scope="module")
def standing_posture() -> dict[str, float]:
    """What the bridge commands standing at the start of a walk (feet at +-5 cm)."""
    bridge = NaoBridge()
    table = np.array([[0.0, 0.0, 0.245], [0.0, 0.0, 0.0], [0.0, 0.05, 0.0], [0.0, -0.05, 0.0]])
    bridge.add_reference(
        gait_reference(0, 50_000_000, table, np.zeros((4, 3)), table, np.zeros((4, 3))),
        wall_time_s=0.0,
    )
    return bridge.due_commands(0, wall_time_s=0.0)[0].positions


@pytest.fixture(scope="module")
def body() -> MujocoBody:
    return MujocoBody(nao_urdf_path(), nao_body_constants())


def test_model_mass_soles_and_servos(body):
    assert body.total_mass_kg == pytest.approx(5.305402, abs=1e-6)  # boxes add no mass
    assert len(body.driven) == 11 and "RHipYawPitch" not in body.driven
    assert set(body.held) == set(JOINT_STATE_NAMES) - {
        n for n in JOINT_STATE_NAMES if n[1:4] in ("Hip", "Kne", "Ank")
    }


def test_outputs_shapes_names_units(body, standing_posture):
    body.reset(standing_posture)
    body.step(0.3)
    o = body.observe()
    assert o.joint_names == JOINT_STATE_NAMES and o.joint_positions_rad.shape == (26,)
    assert o.joint_velocities_radps.shape == (26,)
    assert o.joint_position("RHipYawPitch") == pytest.approx(
        o.joint_position("LHipYawPitch"), abs=1e-4
    )
    assert o.joint_position("LElbowRoll") == POSITION_LIMITS["LElbowRoll"][1]  # held
    assert np.linalg.norm(o.imu_quaternion_wxyz) == pytest.approx(1.0)
    assert o.imu_linear_acceleration_mps2 == pytest.approx([0, 0, 9.81], abs=0.05)
    assert np.abs(o.imu_angular_velocity_radps).max() < 0.05
    weight = body.total_mass_kg * 9.81
    assert o.left_sole.force_n[2] + o.right_sole.force_n[2] == pytest.approx(weight, rel=1e-3)
    for wrench in (o.left_sole, o.right_sole):  # about the sole origin, in the sole frame
        assert wrench.force_n.shape == (3,) and wrench.torque_nm.shape == (3,)
        assert np.abs(wrench.cop_m()).max() < 0.02
    assert body.zmp() == pytest.approx(o.com_position_m[:2], abs=1e-3)  # statics
    assert o.com_position_m[2] == pytest.approx(0.265, abs=2e-3)  # the bridge's CoM height
    assert o.torso_position_m.shape == (3,) and o.torso_quaternion_wxyz.shape == (4,)


def test_standing_three_seconds_drifts_under_a_millimetre(body, standing_posture):
    body.reset(standing_posture)
    body.step(0.5)
    start = body.com()[0]
    body.step(2.5)
    assert not body.fallen
    assert np.linalg.norm(body.com()[0] - start) < 1e-3


def test_lock_step_determinism(standing_posture):
    options = SimOptions(gyro_noise_radps=0.01, accel_noise_mps2=0.05, seed=7)
    runs = []
    for _ in range(2):
        b = MujocoBody(nao_urdf_path(), nao_body_constants(), options)
        b.reset(standing_posture)
        b.apply_wrench(Wrench((6.0, -3.0, 0.0), 0.1, 0.1))
        out = []
        for i in range(25):
            b.set_joint_commands({"LHipRoll": 0.002 * i, "RHipRoll": 0.002 * i})
            b.step(0.012)
            o = b.observe()
            out.append(
                np.concatenate(
                    [
                        o.joint_positions_rad,
                        o.imu_angular_velocity_radps,
                        o.imu_linear_acceleration_mps2,
                        o.com_position_m,
                        o.left_sole.force_n,
                        o.right_sole.torque_nm,
                    ]
                )
            )
        runs.append(np.array(out))
    assert np.array_equal(runs[0], runs[1])


def test_fall_detector(body, standing_posture):
    body.reset(standing_posture, stiffness=0.0)  # limp: it collapses
    body.step(2.0)
    assert body.fallen and body.fall_time_s is not None and body.observe().fallen
    body.reset(standing_posture)
    body.step(1.0)
    assert not body.fallen


def test_free_fall_matches_gravity_and_conserves_momentum(standing_posture):
    b = MujocoBody(nao_urdf_path(), nao_body_constants())
    b.reset(standing_posture)
    b.data.qpos[2] += 1.0  # 1 m up: in flight
    b.data.qvel[0:3] = [0.3, -0.2, 0.0]
    b.data.qvel[3:6] = [0.0, 0.5, 0.2]
    b._stale = True
    z0 = b.com()[0][2]
    momentum0 = b.linear_momentum()
    t = 0.3
    b.step(t)
    momentum = b.linear_momentum()
    # horizontal momentum is conserved; the vertical one grows by M g t
    assert momentum[:2] == pytest.approx(momentum0[:2], rel=1e-5)
    assert momentum[2] - momentum0[2] == pytest.approx(-b.total_mass_kg * 9.81 * t, rel=1e-3)
    vz0 = momentum0[2] / b.total_mass_kg
    dt = b.options.timestep_s  # semi-implicit Euler: velocity first, z_n = sum of v_1..v_n
    n = round(t / dt)
    assert b.com()[0][2] - z0 == pytest.approx(vz0 * t - 9.81 * dt**2 * n * (n + 1) / 2, rel=1e-4)


def test_pendulum_momentum_transfer(standing_posture):
    pendulum = Pendulum(
        mass_kg=0.5,
        length_m=0.5,
        angle_rad=math.radians(30.0),
        direction_xy=(1.0, 0.0),
        release_s=0.2,
    )
    b = MujocoBody(nao_urdf_path(), nao_body_constants(), SimOptions(friction=0.0), pendulum)
    b.reset(standing_posture)  # frictionless floor: the ground gives no horizontal impulse
    b.step(0.19)
    before = b.linear_momentum()[0]
    b.step(0.6)
    strike = b.pendulum_strike
    assert {"release_s", "contact_s", "end_s"} <= set(strike)
    speed = pendulum.impact_speed_mps()
    assert strike["bob_speed_before_mps"] == pytest.approx(speed, rel=0.05)
    bob_loss = pendulum.mass_kg * (strike["bob_speed_before_mps"] - strike["bob_speed_after_mps"])
    gained = b.linear_momentum()[0] - before
    assert gained == pytest.approx(bob_loss, rel=0.1)
    assert 0.5 * pendulum.mass_kg * speed < gained < 2 * pendulum.mass_kg * speed


def test_bad_commands_are_refused_or_clamped(body, standing_posture):
    body.reset(standing_posture)
    before = body.joint_commands()
    with pytest.raises(BodyError, match="unknown joint"):
        body.set_joint_commands({"LKneePitch": 1.0, "Tail": 0.0})
    with pytest.raises(BodyError, match="not finite"):
        body.set_joint_commands({"LKneePitch": float("nan")})
    with pytest.raises(BodyError, match="one motor"):
        body.set_joint_commands({"LHipYawPitch": 0.1, "RHipYawPitch": -0.1})
    assert body.joint_commands() == before  # nothing of a refused call applies
    clamped = body.set_joint_commands({"LKneePitch": 5.0})
    assert clamped == {"LKneePitch": POSITION_LIMITS["LKneePitch"][1]}
    assert body.joint_commands()["LKneePitch"] == POSITION_LIMITS["LKneePitch"][1]
    body.set_joint_commands({"LHipYawPitch": 0.05, "RHipYawPitch": 0.05, "HeadYaw": 0.3})
    with pytest.raises(BodyError):
        body.set_stiffness(float("inf"))
    body.set_stiffness(3.0)  # clamped to 1
    assert body.model.actuator_gainprm[0, 0] == pytest.approx(
        nao_body_constants().servos[body.driven[0]].kp_nm_per_rad
    )
    with pytest.raises(BodyError):
        body.step(-1.0)


def test_public_urdf_loads_and_stands(standing_posture):
    b = MujocoBody(PUBLIC_URDF, nao_body_constants())
    assert b.total_mass_kg == pytest.approx(5.305, abs=2e-3)
    assert len(b.driven) == 25 and not b.held  # every joint but RHipYawPitch has a servo
    assert any(name.startswith("LFinger") for name in b.welded)
    b.reset(standing_posture)
    b.step(0.5)
    start = b.com()[0]
    b.step(1.0)
    assert not b.fallen and np.linalg.norm(b.com()[0] - start) < 1e-3


def test_servo_torque_is_the_stall_torque_not_the_urdf_effort(body):
    # MuJoCo's URDF reader caps joints at <limit effort> (3.02 N m on NAO's pitch joints)
    for name in body.driven:
        joint = body.model.joint(name)
        assert not body.model.jnt_actfrclimited[joint.id], name
    knee = body.model.actuator("LKneePitch")
    assert knee.forcerange[1] == pytest.approx(59.5e-3 * 130.85)


def test_short_closed_loop_walk_keeps_up():
    from ismpc_ros.sim.body_loop import BodyWalkSettings, run_body_walk

    result = run_body_walk(BodyWalkSettings(duration_s=3.0))
    assert not result["fell"], result["failure"]
    assert result["walked_s"] == pytest.approx(3.0)
    assert 0.07 < result["mean_speed_mps"] < 0.13
    assert result["com_error_mm"]["p99"] < 10.0  # measured from the support sole
    assert result["slip_mm"]["max"] < 5.0
    assert result["joint_error_deg"]["p99"] < 2.0


def test_the_accelerometer_integrates_to_the_imu_sites_velocity_change(body, standing_posture):
    # a push sets the torso moving; read every 12 ms, the accelerometer's mean accelerations
    # (turned to the world, gravity removed) add up to the IMU site's velocity change, here
    # measured independently by differencing the site's positions over one physics step
    body.reset(standing_posture)
    body.apply_wrench(Wrench((12.0, -6.0, 0.0), 0.05, 0.1))
    site = body.model.site("imu").id
    gravity = np.array([0.0, 0.0, 9.81])
    integral = np.zeros(3)
    body.observe()
    t = body.time_s
    for _ in range(40):
        body.step(0.012)
        o = body.observe()
        rotation = body.data.site_xmat[site].reshape(3, 3)
        integral += (rotation @ o.imu_linear_acceleration_mps2 - gravity) * (body.time_s - t)
        t = body.time_s
    dt = body.options.timestep_s
    before = body.data.site_xpos[site].copy()
    body.step(dt)
    body.observe()
    velocity = (body.data.site_xpos[site] - before) / dt  # at mid-step: O(a dt) off
    assert np.linalg.norm(velocity[:2]) > 0.01  # the push moved it
    np.testing.assert_allclose(integral, velocity, atol=3e-3)
    # asked again at the same instant: the same reading
    again = body.observe().imu_linear_acceleration_mps2
    np.testing.assert_array_equal(body.observe().imu_linear_acceleration_mps2, again)

"""Footstep orientations (issue 19): the yaw planned before IS-MPC, the twist, its limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from factories import ROBOTS, robot_config
from hypothesis import given
from hypothesis import strategies as st

from ismpc_ros.core.candidate_generator import CandidateFootstep, VelocityFootstepGenerator
from ismpc_ros.core.errors import PlanError
from ismpc_ros.core.footsteps import LEFT, RIGHT, make_plan, wrap_angle, wrap_angles
from ismpc_ros.core.gait import GaitSchedule
from ismpc_ros.core.plan_checks import check_plan_against_window, clamp_command


def chain(cfg, velocity, yaw_rate, count, start=None):
    """`count` footsteps after `start` (default: a right foot at the origin, yaw 0)."""
    generator = VelocityFootstepGenerator(cfg, velocity, yaw_rate)
    last = start or CandidateFootstep(0.0, -0.5 * cfg.foot_separation_m, RIGHT, 0.0, 0.2)
    out = [last]
    for _ in range(count):
        last = generator.following(last)
        out.append(last)
    return out


def base_point(cfg, fs: CandidateFootstep) -> np.ndarray:
    """The point ell / 2 inward of a footstep, in its frame (the base the feet straddle)."""
    half = -0.5 * fs.side * cfg.foot_separation_m
    return np.array([fs.x_m - math.sin(fs.yaw_rad) * half, fs.y_m + math.cos(fs.yaw_rad) * half])


def local_step(before: CandidateFootstep, fs: CandidateFootstep) -> np.ndarray:
    """R(theta_{j-1})^T (p_j - p_{j-1})."""
    c, s = math.cos(before.yaw_rad), math.sin(before.yaw_rad)
    dx, dy = fs.x_m - before.x_m, fs.y_m - before.y_m
    return np.array([c * dx + s * dy, -s * dx + c * dy])


@pytest.mark.parametrize("robot", ROBOTS)
def test_without_yaw_rate_the_planner_is_the_straight_one_bit_for_bit(robot):
    cfg = robot_config(robot)
    vx, vy = 0.07, -0.02
    steps = chain(cfg, (vx, vy), 0.0, 12)
    for before, fs in zip(steps, steps[1:]):
        assert fs.yaw_rad == 0.0
        assert fs.x_m == before.x_m + vx * cfg.step_duration_s
        assert fs.y_m == before.y_m + vy * cfg.step_duration_s + fs.side * cfg.foot_separation_m


@pytest.mark.parametrize("robot", ROBOTS)
def test_turning_in_place_rotates_the_feet_about_a_fixed_point(robot):
    cfg = robot_config(robot)
    limit = cfg.max_step_yaw_rad
    steps = chain(cfg, (0.0, 0.0), 10.0, 24)  # far beyond the limit: clipped per step
    center = base_point(cfg, steps[0])
    for j, fs in enumerate(steps):
        assert fs.yaw_rad == pytest.approx(j * limit, abs=1e-12)
        np.testing.assert_allclose(base_point(cfg, fs), center, atol=1e-12)
    assert steps[-1].yaw_rad > 2.0 * math.pi  # a full turn and more


@pytest.mark.parametrize("robot", ROBOTS)
def test_a_constant_twist_walks_a_circle(robot):
    cfg = robot_config(robot)
    radius = 1.0
    wz = 0.2
    v = radius * wz
    steps = chain(cfg, (v, 0.0), wz, 40)
    # the base starts at (0, 0) facing x: the circle's centre is (0, radius)
    points = np.array([base_point(cfg, fs) for fs in steps])
    np.testing.assert_allclose(points[0], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(np.hypot(points[:, 0], points[:, 1] - radius), radius, atol=1e-12)
    # the base faces along the circle: its yaw is the angle travelled
    for fs, p in zip(steps, points):
        angle = math.atan2(p[0], radius - p[1])
        assert wrap_angle(fs.yaw_rad - angle) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize(
    "command",
    [((5.0, 0.0), 0.2), ((-5.0, 3.0), -0.4), ((0.0, -5.0), 9.0), ((0.05, 0.01), 0.1)],
)
def test_clamped_twists_step_within_the_kinematic_limits(robot, command):
    cfg = robot_config(robot)
    velocity, wz = command
    (vx, vy), wz_c, changed = clamp_command(cfg, velocity, wz)
    assert abs(wz_c) <= cfg.max_step_yaw_rad / cfg.step_duration_s + 1e-12
    hx, hy = 0.5 * cfg.admissible_x_m, 0.5 * cfg.admissible_y_m
    worst = 0.0
    for first in (RIGHT, LEFT):
        start = CandidateFootstep(0.3, 0.1, first, 0.0, 0.2, yaw_rad=1.0)
        steps = chain(cfg, (vx, vy), wz_c, 8, start)
        for before, fs in zip(steps, steps[1:]):
            dx, dy = local_step(before, fs)
            assert abs(dx) <= hx + 1e-12
            assert abs(dy - fs.side * cfg.foot_separation_m) <= hy + 1e-12
            worst = max(worst, abs(dx) / hx, abs(dy - fs.side * cfg.foot_separation_m) / hy)
    if changed and abs(wz) * cfg.step_duration_s <= cfg.max_step_yaw_rad:
        assert worst == pytest.approx(1.0, abs=1e-9)  # clamped onto the limit, not inside
    if not changed:
        assert ((vx, vy), wz_c) == (tuple(velocity), wz)


def test_clamp_without_rotation_is_the_straight_clamp():
    from ismpc_ros.core.plan_checks import clamp_velocity

    cfg = robot_config("hrp4")
    for velocity in ((0.1, 0.0), (3.0, -2.0), (-0.49, 0.1)):
        v, wz, changed = clamp_command(cfg, velocity, 0.0)
        assert (v, changed) == clamp_velocity(cfg, velocity) and wz == 0.0
    with pytest.raises(PlanError, match="yaw rate"):
        clamp_command(cfg, (0.1, 0.0), math.nan)


def turning_schedule(cfg):
    schedule = GaitSchedule.standing_start(cfg)
    schedule.generator = None
    return schedule


def plan_of(cfg, yaws):
    """A plan from rest that turns left by `yaws` (absolute, per footstep)."""
    steps = []
    half = 0.5 * cfg.foot_separation_m
    for j, yaw in enumerate(yaws, start=1):
        side = LEFT if j % 2 else RIGHT
        landing = cfg.step_duration_s * j
        steps.append(
            CandidateFootstep(
                -math.sin(yaw) * side * half,
                math.cos(yaw) * side * half,
                side,
                landing,
                landing + cfg.double_support_duration_s,
                yaw,
            )
        )
    return steps


@pytest.mark.parametrize("robot", ROBOTS)
def test_external_plans_turn_within_the_rotation_limit(robot):
    cfg = robot_config(robot)
    limit = cfg.max_step_yaw_rad
    ok = plan_of(cfg, [limit, 2 * limit, 3 * limit])
    check_plan_against_window(cfg, turning_schedule(cfg), 0.0, ok, True)
    bad = plan_of(cfg, [limit, 2 * limit + 0.01, 3 * limit])
    with pytest.raises(PlanError, match="max_step_yaw_rad") as caught:
        check_plan_against_window(cfg, turning_schedule(cfg), 0.0, bad, True)
    assert caught.value.index == 1
    not_finite = [CandidateFootstep(**{**ok[0].__dict__, "yaw_rad": math.nan}), *ok[1:]]
    with pytest.raises(PlanError, match="yaw_rad"):
        check_plan_against_window(cfg, turning_schedule(cfg), 0.0, not_finite, True)


def test_the_kinematic_check_reads_steps_in_the_frame_of_the_footstep_before():
    cfg = robot_config("hrp4")
    yaw = 0.25
    steps = plan_of(cfg, [yaw, yaw])
    # step 2 goes 0.24 m forward along the turned feet: fine in their frame (d_a,x / 2 = 0.25)
    forward = 0.24
    second = steps[1]
    moved = CandidateFootstep(
        second.x_m + forward * math.cos(yaw),
        second.y_m + forward * math.sin(yaw),
        second.side,
        second.landing_time_s,
        second.ds_end_time_s,
        yaw,
    )
    check_plan_against_window(cfg, turning_schedule(cfg), 0.0, [steps[0], moved], True)
    # read in the world frame the same step is 0.28 m forward: refused when the footstep before
    # it is not turned
    straight = [CandidateFootstep(**{**steps[0].__dict__, "yaw_rad": 0.0}), moved]
    with pytest.raises(PlanError, match="dx = 0.28"):
        check_plan_against_window(cfg, turning_schedule(cfg), 0.0, straight, True)


def test_plans_carry_yaws_and_refuse_bad_ones():
    plan = make_plan(
        [[0, -0.1], [0, 0.1], [0, -0.1]], [RIGHT, LEFT, RIGHT], [-0.5, 0, 0.5], [-0.3, 0.2, 0.7]
    )
    assert plan.yaws_in_world_rad is None and not plan.has_yaw
    np.testing.assert_array_equal(plan.yaws_rad, np.zeros(3))
    turned = make_plan(
        [[0, -0.1], [0, 0.1], [0, -0.1]],
        [RIGHT, LEFT, RIGHT],
        [-0.5, 0, 0.5],
        [-0.3, 0.2, 0.7],
        [0.0, 0.1, 0.2],
    )
    assert turned.has_yaw
    assert turned.retimed(0.6, False).yaws_in_world_rad is turned.yaws_in_world_rad
    with pytest.raises(PlanError, match="yaw"):
        make_plan([[0, -0.1], [0, 0.1]], [RIGHT, LEFT], [-0.5, 0], [-0.3, 0.2], [0.0, math.inf])
    with pytest.raises(PlanError, match="same footsteps"):
        make_plan([[0, -0.1], [0, 0.1]], [RIGHT, LEFT], [-0.5, 0], [-0.3, 0.2], [0.0])


@pytest.mark.parametrize("robot", ROBOTS)
def test_a_finite_turned_plan_closes_parallel_and_stands_between_the_feet(robot):
    cfg = robot_config(robot)
    limit = cfg.max_step_yaw_rad
    schedule = turning_schedule(cfg)
    schedule.set_candidates(plan_of(cfg, [limit, 2 * limit]), keep_next=False)
    window = schedule.window(0.0)
    *_, last, closing, standing = (schedule.previous, schedule.support, *schedule.upcoming)
    assert closing.side == -last.side and closing.yaw_rad == last.yaw_rad
    # beside the last footstep at ell, in its frame
    dx, dy = local_step(last, closing)
    assert dx == pytest.approx(0.0, abs=1e-12)
    assert dy == pytest.approx(closing.side * cfg.foot_separation_m, abs=1e-12)
    assert standing.yaw_rad == pytest.approx(last.yaw_rad, abs=1e-12)
    assert window.has_yaw and window.ends_standing
    np.testing.assert_allclose(window.yaws_rad[-3:], [2 * limit] * 3, atol=1e-12)


@given(st.floats(-100.0, 100.0, allow_nan=False))
def test_wrap_angle_lands_in_one_turn_and_keeps_the_angle_modulo_two_pi(angle):
    wrapped = wrap_angle(angle)
    assert -math.pi <= wrapped < math.pi
    turns = (angle - wrapped) / (2.0 * math.pi)
    assert turns == pytest.approx(round(turns), abs=1e-9)
    assert math.cos(wrapped) == pytest.approx(math.cos(angle), abs=1e-12)
    assert math.sin(wrapped) == pytest.approx(math.sin(angle), abs=1e-12)
    assert wrap_angles(np.array([angle, angle]))[1] == wrapped  # the array form: the same


def test_wrap_angle_at_known_values():
    assert wrap_angle(0.0) == 0.0
    assert wrap_angle(2 * math.pi + 0.25) == pytest.approx(0.25, abs=1e-15)
    assert wrap_angle(-7 * math.pi / 2) == pytest.approx(math.pi / 2, abs=1e-15)
    assert wrap_angle(math.pi) == -math.pi  # [-pi, pi)

"""Turning walks in closed loop on the LIP (issue 19): in place, a 1 m circle, yawed plans, a push.

Judged by the walk's own records: the feet's final poses, the CoM's distance to the circle's
centre, the landed footsteps against the plan, the fall without STA and the recovery with it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from factories import ROBOTS, robot_config

from ismpc_ros.core.candidate_generator import CandidateFootstep
from ismpc_ros.core.gait import turn_in_place_footsteps, twist_footsteps
from ismpc_ros.core.simulation import ClosedLoop, Push, simulate
from ismpc_ros.core.sta import StepTimingAdapter


def run(loop: ClosedLoop, seconds: float, push: Push | None = None) -> list[dict]:
    records = []
    for _ in range(int(round(seconds / loop.config.sampling_time_s))):
        record = loop.step(push)
        records.append(record)
        assert "fell" not in record, (record["t"], record["fell"])
    return records


@pytest.mark.parametrize("robot", ROBOTS)
def test_turn_in_place_by_90_degrees(robot):
    cfg = robot_config(robot)
    quarter = 0.5 * math.pi
    plan = turn_in_place_footsteps(cfg, quarter)
    assert len(plan) == math.ceil(quarter / cfg.max_step_yaw_rad)
    loop = ClosedLoop(cfg, footstep_plan=plan)
    records = run(loop, cfg.step_duration_s * (len(plan) + 4))
    assert records[-1].get("standing")
    # both feet at 90 degrees, where the plan put them, the other foot closed beside
    for side in (1, -1):
        assert loop.gait.foot_yaws[side] == pytest.approx(quarter, abs=1e-9)
    left, right = loop.gait.feet[1][:2], loop.gait.feet[-1][:2]
    np.testing.assert_allclose(left - right, [-cfg.foot_separation_m, 0.0], atol=0.01)
    np.testing.assert_allclose(0.5 * (left + right), [0.0, 0.0], atol=0.01)
    # the CoM comes to rest over the midpoint's ZMP region
    half = 0.5 * np.array([cfg.footprint_x_m, cfg.footprint_y_m])
    assert np.all(np.abs(records[-1]["com"]) <= half)
    assert np.all(np.abs(records[-1]["com_velocity"]) < 0.02)
    # the swing yaw turned smoothly: a cubic of zero end rates over the single support peaks at
    # 1.5 dtheta / T_ss
    # each foot turns by two steps' rotation per swing (from footstep j - 2 to j)
    step = 2.0 * quarter / len(plan)
    bound = 1.5 * step / cfg.single_support_duration_s * cfg.sampling_time_s
    changes = [
        abs(b["swing_foot_yaw"] - a["swing_foot_yaw"])
        for a, b in zip(records, records[1:])
        if "landed" not in b
    ]
    assert max(changes) <= bound * (1.0 + 1e-6)
    assert max(changes) > 0.5 * bound


@pytest.mark.parametrize("robot", ROBOTS)
def test_a_full_turn_in_place_by_yaw_rate(robot):
    cfg = robot_config(robot)
    rate = cfg.max_step_yaw_rad / cfg.step_duration_s
    loop = ClosedLoop(cfg, (0.0, 0.0), yaw_rate_rad_s=rate)
    records = run(loop, 2.0 * math.pi / rate + 1.0)
    assert records[-1]["footstep_yaws"][1] > 2.0 * math.pi
    com = np.array([r["com"] for r in records])
    # on the spot: the CoM sways between the feet and does not drift
    assert np.max(np.hypot(com[:, 0], com[:, 1])) < 0.5 * cfg.foot_separation_m
    assert np.hypot(*com.mean(axis=0)) < 0.01


@pytest.mark.parametrize(("robot", "turns"), [("hrp4", 0.5), ("nao", 1.0)])
def test_a_circle_of_1_m_radius(robot, turns):
    cfg = robot_config(robot)
    radius, speed = 1.0, 0.1
    rate = speed / radius
    loop = ClosedLoop(cfg, (speed, 0.0), yaw_rate_rad_s=rate)
    records = run(loop, turns * 2.0 * math.pi / rate)
    com = np.array([r["com"] for r in records])
    distance = np.hypot(com[:, 0], com[:, 1] - radius)
    walking = distance[int(2.0 / cfg.sampling_time_s) :]  # after the start from rest
    assert np.max(np.abs(walking - radius)) < 0.03
    travelled = math.atan2(com[-1, 0], radius - com[-1, 1]) % (2.0 * math.pi)
    heading = records[-1]["footstep_yaws"][1]
    assert heading == pytest.approx(turns * 2.0 * math.pi, abs=0.35)
    if turns < 1.0:
        assert travelled == pytest.approx(turns * 2.0 * math.pi, abs=0.35)


def follow(cfg, yaw_rate: float):
    """A 10-step plan from elsewhere (another step timing, yaws as given), walked in closed loop.

    Returns the plan, the landings (t, position, yaw) and the loop.
    """
    extra = cfg.sampling_time_s * math.ceil(0.02 / cfg.sampling_time_s - 1e-9)
    plan = [
        CandidateFootstep(
            fs.x_m,
            fs.y_m,
            fs.side,
            fs.landing_time_s + extra * j,
            fs.ds_end_time_s + extra * j,
            fs.yaw_rad,
        )
        for j, fs in enumerate(twist_footsteps(cfg, (0.05, 0.0), yaw_rate, 10))
    ]
    loop = ClosedLoop(cfg, footstep_plan=plan)
    records = run(loop, plan[-1].landing_time_s + 1.5)
    landed = [
        (r["t"], r["support_footstep"], r["footstep_yaws"][1]) for r in records if "landed" in r
    ]
    return plan, landed, loop


@pytest.mark.parametrize("robot", ROBOTS)
def test_an_external_plan_with_yawed_footsteps_is_followed(robot):
    cfg = robot_config(robot)
    plan, landed, loop = follow(cfg, 0.4)
    assert max(abs(fs.yaw_rad) for fs in plan) > 1.0
    assert len(landed) >= len(plan)
    offsets = []
    for fs, (t, position, yaw) in zip(plan, landed):
        assert t == pytest.approx(fs.landing_time_s, abs=1e-9)  # timing exact
        assert abs(yaw - fs.yaw_rad) < math.radians(1.0)
        offsets.append(math.hypot(position[0] - fs.x_m, position[1] - fs.y_m))
    side = plan[-1].side
    assert loop.gait.foot_yaws[side] == pytest.approx(plan[-1].yaw_rad, abs=math.radians(1.0))
    # positions: IS-MPC adapts footsteps (mu ||X_f - X_f_hat||^2) as much as on the same plan
    # without yaw (HRP-4's steps from rest move by about 1 cm there), within a millimetre
    straight_plan, straight, _ = follow(cfg, 0.0)
    reference = [
        math.hypot(p[0] - fs.x_m, p[1] - fs.y_m) for fs, (_, p, _) in zip(straight_plan, straight)
    ]
    assert max(offsets) <= max(max(reference) + 1e-3, 0.01)


@pytest.mark.parametrize("yaw_rate", [0.1, -0.1])
def test_the_va_push_on_a_curve_fails_without_sta_and_is_recovered_with_it(yaw_rate):
    cfg = robot_config("hrp4")
    push = Push((97.5, -136.5), 2.7, 0.1)  # Sect. V-A's push, at the same instant
    without = simulate(cfg, 6.0, (0.1, 0.0), push=push, yaw_rate_rad_s=yaw_rate)
    assert without.fell and without.failure_time_s < 3.0
    assert "infeasible" in without.failure_reason
    adapter = StepTimingAdapter(cfg)
    with_sta = simulate(
        cfg, 6.0, (0.1, 0.0), push=push, timing_adapter=adapter, yaw_rate_rad_s=yaw_rate
    )
    assert not with_sta.fell
    statuses = [t.get("sta_status") for t in with_sta.ticks]
    assert "adapted" in statuses
    # the walk was turning when pushed: the feasibility region was read in the support's frame
    pushed = next(t for t in with_sta.ticks if t["t"] >= 2.7)
    assert abs(pushed["feasibility_frame_yaw_rad"]) > 0.1
    # and it goes on along its curve after the push
    last = with_sta.ticks[-1]
    assert last["footstep_yaws"][1] == pytest.approx(yaw_rate * 6.0, abs=0.4)


def test_without_a_push_sta_leaves_a_turning_walk_alone():
    cfg = robot_config("hrp4")
    result = simulate(
        cfg, 5.0, (0.1, 0.0), timing_adapter=StepTimingAdapter(cfg), yaw_rate_rad_s=0.3
    )
    assert not result.fell
    assert {t["sta_status"] for t in result.ticks} <= {"nominal"}

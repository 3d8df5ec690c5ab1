"""IS-MPC with each footstep's constraints in its own frame (issue 19).

The oracles: the per-axis QPs of the paper (the coupled QP of a straight plan must be them), the
rotation of the whole world (the solution must rotate with it), the one-yaw path (the split in
the footsteps' frame must be the coupled QP), and the constraints re-read independently, one
footstep and one sample at a time, from the region's definition in doc/turning.md.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
from factories import ROBOTS, robot_config

from ismpc_ros.core.footsteps import FootstepPlan
from ismpc_ros.core.ismpc import IsMpc, common_yaw
from ismpc_ros.core.simulation import ClosedLoop

#: (velocity (vx, vy) [m/s] in the base frame, yaw rate [rad/s]) of the turning walks
TURNING = {"in_place": ((0.0, 0.0), 0.6), "circle": ((0.1, 0.0), 0.1)}


@cache
def ticks(robot: str, walk: str, seconds: float = 3.0) -> tuple:
    """(t, plan, state, solution) of every tick of a closed-loop turning walk."""
    cfg = robot_config(robot)
    velocity, yaw_rate = TURNING[walk]
    loop = ClosedLoop(cfg, velocity, yaw_rate_rad_s=yaw_rate)
    out = []
    for _ in range(int(round(seconds / cfg.sampling_time_s))):
        t, state = loop.time_s, loop.state.copy()
        record = loop.step()
        assert "fell" not in record, record["fell"]
        out.append((t, loop.schedule.window(t), state, loop.last_solution))
    return tuple(out)


def rotate(vectors: np.ndarray, angle: float) -> np.ndarray:
    """Rows (x, y) rotated by angle [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return np.asarray(vectors) @ np.array([[c, s], [-s, c]])


def rotated_plan(plan: FootstepPlan, angle: float) -> FootstepPlan:
    return FootstepPlan(
        rotate(plan.positions_in_world, angle),
        plan.sides,
        plan.landing_times_s,
        plan.ds_end_times_s,
        plan.yaws_rad + angle,
    )


def rotated_state(state: np.ndarray, angle: float) -> np.ndarray:
    return rotate(state.T, angle).T


def compare(a, b, atol: float) -> None:
    assert a.found and b.found
    np.testing.assert_allclose(a.zmp_velocities_mps, b.zmp_velocities_mps, atol=atol)
    f = max(a.num_footsteps_in_horizon, 1)
    np.testing.assert_allclose(a.footsteps_in_world[:f], b.footsteps_in_world[:f], atol=atol)


@pytest.mark.parametrize("robot", ROBOTS)
def test_the_coupled_qp_of_a_straight_plan_is_the_papers_per_axis_qps(robot):
    cfg = robot_config(robot)
    loop = ClosedLoop(cfg, (0.1, 0.02))
    split, coupled = IsMpc(cfg), IsMpc(cfg)
    checked = 0
    for _ in range(int(round(2.0 / cfg.sampling_time_s))):
        t, state = loop.time_s, loop.state.copy()
        assert "fell" not in loop.step()
        plan = loop.schedule.window(t)
        assert not plan.has_yaw
        compare(split.solve(t, plan, state), coupled.solve_coupled(t, plan, state), 1e-7)
        checked += 1
    assert checked >= 40


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("walk", sorted(TURNING))
def test_rotating_the_world_rotates_the_solution(robot, walk):
    cfg = robot_config(robot)
    mpc = IsMpc(cfg)
    angle = 2.1
    turning = 0
    for t, plan, state, solution in ticks(robot, walk)[::3]:
        turned = mpc.solve(t, rotated_plan(plan, angle), rotated_state(state, angle))
        assert turned.found
        np.testing.assert_allclose(
            turned.zmp_velocities_mps, rotate(solution.zmp_velocities_mps, angle), atol=1e-7
        )
        f = max(solution.num_footsteps_in_horizon, 1)
        np.testing.assert_allclose(
            turned.footsteps_in_world[:f],
            rotate(solution.footsteps_in_world[:f], angle),
            atol=1e-7,
        )
        turning += common_yaw(plan) is None
    assert turning > 10  # the coupled QP was met, not only one-yaw windows


@pytest.mark.parametrize("robot", ROBOTS)
def test_one_yaw_for_every_footstep_splits_exactly_in_their_frame(robot):
    cfg = robot_config(robot)
    loop = ClosedLoop(cfg, (0.1, -0.02))
    split, coupled = IsMpc(cfg), IsMpc(cfg)
    angle = -0.8
    for _ in range(int(round(2.0 / cfg.sampling_time_s))):
        t, state = loop.time_s, loop.state.copy()
        assert "fell" not in loop.step()
        plan = rotated_plan(loop.schedule.window(t), angle)
        assert common_yaw(plan) == angle
        state = rotated_state(state, angle)
        compare(split.solve(t, plan, state), coupled.solve_coupled(t, plan, state), 1e-7)


def region_point(positions, yaws, landing, ds_end, t: float, z: np.ndarray) -> np.ndarray:
    """u with z = (1 - sigma)(p_a + R_a u) + sigma (p_b + R_b u) at time t (doc/turning.md).

    The footsteps a, b of the ramp under way at t (the last one started); sigma of eq. (2).
    """
    i = max(k for k in range(1, len(landing)) if landing[k] <= t + 1e-12)
    sigma = min(max((t - landing[i]) / (ds_end[i] - landing[i]), 0.0), 1.0)
    a, b = i - 1, i
    center = (1.0 - sigma) * positions[a] + sigma * positions[b]
    m = np.zeros((2, 2))
    for row, weight in ((a, 1.0 - sigma), (b, sigma)):
        c, s = math.cos(yaws[row]), math.sin(yaws[row])
        m += weight * np.array([[c, -s], [s, c]])
    return np.linalg.solve(m, z - center)


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("walk", sorted(TURNING))
def test_zmp_and_footsteps_keep_to_each_footsteps_frame(robot, walk):
    cfg = robot_config(robot)
    half_zmp = 0.5 * np.array([cfg.footprint_x_m, cfg.footprint_y_m])
    half_kin = 0.5 * np.array([cfg.admissible_x_m, cfg.admissible_y_m])
    worst_zmp = worst_kin = 0.0
    for t, plan, _, solution in ticks(robot, walk):
        f = solution.num_footsteps_in_horizon
        positions = plan.positions_in_world.copy()
        positions[2 : 2 + f] = solution.footsteps_in_world[:f]
        yaws = plan.yaws_rad
        zmp = solution.zmp_trajectory_in_world
        for k in range(cfg.horizon_steps):
            u = region_point(
                positions,
                yaws,
                plan.landing_times_s,
                plan.ds_end_times_s,
                t + (k + 1) * cfg.sampling_time_s,
                zmp[k],
            )
            worst_zmp = max(worst_zmp, float(np.max(np.abs(u) - half_zmp)))
        for j in range(2, 2 + f):
            c, s = math.cos(yaws[j - 1]), math.sin(yaws[j - 1])
            d = positions[j] - positions[j - 1]
            local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
            local[1] -= plan.sides[j] * cfg.foot_separation_m
            worst_kin = max(worst_kin, float(np.max(np.abs(local) - half_kin)))
    assert worst_zmp <= 1e-8 and worst_kin <= 1e-8
    # the constraints were met at their limit somewhere: the check is not vacuous
    assert worst_zmp > -1e-3

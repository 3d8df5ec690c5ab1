"""The feasibility region under rotation (issue 19, doc/turning.md): F_est inside the true region.

The chain of oracles: (a) the inner boxes fit inside the rotated boxes (dense angles and
double-support fractions, corners mapped back); (b) the closed form equals a quadrature of the
inner ZMP bounds, at the plan's time-to-step and at shifted ones; (c) with one yaw for every
footstep it is the straight region of the plan read in their frame; (d) the QP itself: at the
four corners of F_est (1 mm inside, QP-MPC's discretization), across QP-STA's interval, the
coupled QP-MPC is feasible, so F_est (convex, inside a convex region) lies inside the region.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
from factories import region_center_eq1, robot_config, state_with, weighted_integral

from ismpc_ros.core.feasibility import (
    InnerBoxes,
    conservative_estimate,
    feasibility_coefficients,
    inner_box_scale,
    sliding_region_scale,
)
from ismpc_ros.core.footsteps import FootstepPlan
from ismpc_ros.core.ismpc import IsMpc, common_yaw
from ismpc_ros.core.simulation import ClosedLoop

TURNING = {"in_place": ((0.0, 0.0), 0.6), "circle": ((0.1, 0.0), 0.1)}


def configs():
    return {
        "hrp4": robot_config("hrp4"),
        # NAO sampled like HRP-4, as in test_core_feasibility: the 1 mm margin applies
        "nao-fine": robot_config("nao").replace(sampling_time_s=0.01, horizon_steps=100),
    }


@cache
def windows(setup: str, walk: str) -> tuple:
    """(t, plan, state) of the ticks of a closed-loop turning walk whose window turns."""
    cfg = configs()[setup]
    velocity, yaw_rate = TURNING[walk]
    loop = ClosedLoop(cfg, velocity, yaw_rate_rad_s=yaw_rate)
    out = []
    for _ in range(int(round(3.0 / cfg.sampling_time_s))):
        t, state = loop.time_s, loop.state.copy()
        assert "fell" not in loop.step()
        plan = loop.schedule.window(t)
        if common_yaw(plan) is None:
            out.append((t, plan, state))
    return tuple(out)


def corners(hx: float, hy: float) -> np.ndarray:
    return np.array([[hx, hy], [hx, -hy], [-hx, hy], [-hx, -hy]])


def rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


# --- (a) the inner boxes ----------------------------------------------------------------------
def test_inner_boxes_fit_and_are_tight():
    rng = np.random.default_rng(3)
    for _ in range(300):
        hx, hy = rng.uniform(0.01, 0.3, 2)
        a = rng.uniform(-4.0, 4.0)
        b = a + rng.uniform(-1.2, 1.2)
        kappa = inner_box_scale(a, b, hx, hy)
        grid = np.linspace(a, b, 2001)
        # brute force: the exact scale at each angle, its minimum over the interval
        c, s = np.abs(np.cos(grid)), np.abs(np.sin(grid))
        exact = np.minimum(hx / (c * hx + s * hy), hy / (s * hx + c * hy))
        assert kappa <= exact.min() + 1e-12
        assert kappa >= exact.min() - 2e-5  # tight: the maximum is found, not bounded
        for phi in grid[::100]:  # the corners, read in the rotated box's frame
            local = corners(kappa * hx, kappa * hy) @ rot(phi)  # R(phi)^T v, per row
            assert np.all(np.abs(local) <= np.array([hx, hy]) + 1e-12)


def test_the_inner_box_fits_the_sliding_region_between_two_rotated_feet():
    rng = np.random.default_rng(4)
    for _ in range(200):
        hx, hy = rng.uniform(0.01, 0.1, 2)
        a = rng.uniform(-3.0, 3.0)
        b = a + rng.uniform(-0.8, 0.8)
        frame = a + rng.uniform(-1.0, 1.0)
        kappa = sliding_region_scale(a, b, frame, hx, hy)
        assert 0.0 < kappa <= 1.0
        box = corners(kappa * hx, kappa * hy) @ rot(frame).T  # the frame's box in the world
        for sigma in np.linspace(0.0, 1.0, 41):
            m = (1.0 - sigma) * rot(a) + sigma * rot(b)
            u = np.linalg.solve(m, box.T).T  # the region: c + M u, u in the footprint box
            assert np.all(np.abs(u) <= np.array([hx, hy]) + 1e-12), (sigma, u)


# --- (b) the closed form against quadrature ---------------------------------------------------
def quadrature(cfg, t: float, plan: FootstepPlan) -> np.ndarray:
    """Bounds (x^m, x^M, y^m, y^M) by quadrature of the inner ZMP bounds, in the frame.

    The inner problem (doc/turning.md): the center of eq. (1) on the positions read in the
    frame, -+ the step's ZMP half-size, plus sum_j D_j sigma_j with each footstep's own
    kinematic extremes; the tail integrates the center from T_c on.
    """
    boxes = InnerBoxes(plan, cfg)
    positions = np.array(boxes.positions)
    landing, ds_end = plan.landing_times_s, plan.ds_end_times_s
    eta, horizon = cfg.eta, cfg.horizon_s
    starts, ends = landing[1:] - t, ds_end[1:] - t
    kinks = [float(k) for k in (*starts, *ends)]
    last = max(horizon, *kinks)
    standing = len(landing) - 1 if plan.num_steps < plan.num_candidates else None
    out = np.empty(4)
    for axis in range(2):

        def center(tau, axis=axis):
            return region_center_eq1(positions, landing, ds_end, t + tau)[axis]

        tail = weighted_integral(eta, center, horizon, last, kinks)
        tail += math.exp(-eta * last) * positions[-1, axis]
        for k, sign in enumerate((-1.0, 1.0)):
            row = 2 * axis + k

            def bound(tau, axis=axis, sign=sign, row=row):
                step = max(i for i in range(1, len(landing)) if landing[i] - t <= tau)
                value = positions[0, axis] + sign * boxes.zmp[max(step, 1)][axis]
                value += (positions[1, axis] - positions[0, axis]) * ramp(tau, 0)
                for i in range(2, len(landing)):
                    if starts[i - 1] >= horizon:
                        continue
                    if i == standing:
                        height = positions[i, axis] - positions[i - 1, axis]
                    else:
                        height = boxes.kinematic[i][row]
                    value += height * ramp(tau, i - 1)
                return value

            def ramp(tau, j):
                return min(max((tau - starts[j]) / (ends[j] - starts[j]), 0.0), 1.0)

            out[row] = weighted_integral(eta, bound, 0.0, horizon, kinks) + tail
    return out


def shifted(plan: FootstepPlan, t: float, shift: float) -> FootstepPlan:
    first = 1 if plan.is_double_support(t) else 2
    landing, ds_end = plan.landing_times_s.copy(), plan.ds_end_times_s.copy()
    landing[first:] += shift
    ds_end[first:] += shift
    return FootstepPlan(plan.positions_in_world, plan.sides, landing, ds_end, plan.yaws_rad)


@pytest.mark.parametrize("setup", sorted(configs()))
def test_the_closed_form_under_rotation_matches_quadrature(setup):
    cfg = configs()[setup]
    eta = cfg.eta
    cases = [c for walk in TURNING for c in windows(setup, walk)[::12]]
    assert len(cases) > 20
    phases = set()
    for t, plan, _ in cases:
        coefficients = feasibility_coefficients(t, plan, cfg)
        assert coefficients.frame_yaw_rad == plan.yaws_rad[1]
        np.testing.assert_allclose(coefficients.bounds(), quadrature(cfg, t, plan), atol=1e-9)
        phases.add(coefficients.in_double_support)
        # a small shift of t_s^1 (no ramp boundary crossing t or t + T_c): the coefficients
        # predict the shifted plan's bounds
        t1 = plan.landing_times_s[2] - t
        for shift in (-0.004, 0.004):
            moved = shifted(plan, t, shift)
            boundaries = np.concatenate([moved.landing_times_s[1:], moved.ds_end_times_s[1:]])
            near = np.minimum(np.abs(boundaries - t), np.abs(boundaries - t - cfg.horizon_s))
            if np.min(near) < 0.006:
                continue
            np.testing.assert_allclose(
                coefficients.bounds(math.exp(-eta * (t1 + shift))),
                quadrature(cfg, t, moved),
                atol=1e-9,
            )
    assert phases == {True, False}


# --- (c) one yaw: the straight region in the footsteps' frame ---------------------------------
@pytest.mark.parametrize("setup", sorted(configs()))
def test_with_one_yaw_the_region_is_the_straight_one_in_the_footsteps_frame(setup):
    cfg = configs()[setup]
    loop = ClosedLoop(cfg, (0.1, 0.02))
    yaw = 1.1
    for _ in range(150):
        t = loop.time_s
        assert "fell" not in loop.step()
        if loop.tick % 7:
            continue
        plan = loop.schedule.window(t)
        turned = FootstepPlan(
            plan.positions_in_world @ rot(yaw).T,
            plan.sides,
            plan.landing_times_s,
            plan.ds_end_times_s,
            np.full(plan.sides.shape, yaw),
        )
        straight = feasibility_coefficients(t, plan, cfg)
        rotated = feasibility_coefficients(t, turned, cfg)
        assert rotated.frame_yaw_rad == yaw
        for name in ("alpha", "beta", "gamma"):
            np.testing.assert_allclose(
                getattr(rotated, name), getattr(straight, name), rtol=0, atol=1e-12
            )


# --- (d) F_est inside the true region: the QP itself --------------------------------------------
@pytest.mark.parametrize("setup", sorted(configs()))
@pytest.mark.parametrize("walk", sorted(TURNING))
def test_f_est_corners_are_feasible_for_the_coupled_qp(setup, walk):
    cfg = configs()[setup]
    eta = cfg.eta
    mpc = IsMpc(cfg)
    margin = 1e-3
    cases = windows(setup, walk)[::18]  # the coupled QP at C = 100 is the costly part
    assert len(cases) > 10
    checked = 0
    for t, plan, _ in cases:
        coefficients = feasibility_coefficients(t, plan, cfg)
        t1 = plan.landing_times_s[2] - t
        # an interval of time-to-step as QP-STA sees, its ends and its middle
        earliest, latest = max(t1 - 0.08, 0.02), t1 + 0.08
        dl_min, dl_max = math.exp(-eta * latest), math.exp(-eta * earliest)
        estimate = conservative_estimate(coefficients, dl_min, dl_max)
        frame = rot(coefficients.frame_yaw_rad)
        for time_to_step in (earliest, t1, latest):
            moved = shifted(plan, t, time_to_step - t1)
            if moved.is_double_support(t) != plan.is_double_support(t) or (
                moved.landing_times_s[1] > t
            ):
                continue  # the phase changes, or the current ramp would start after t_k
            center = moved.sliding_region_center(t)
            lo_x, hi_x, lo_y, hi_y = estimate.bounds(math.exp(-eta * time_to_step))
            for xu_local in corners(1.0, 1.0):
                local = np.array(
                    [
                        lo_x + margin if xu_local[0] < 0 else hi_x - margin,
                        lo_y + margin if xu_local[1] < 0 else hi_y - margin,
                    ]
                )
                xu = frame @ local
                solution = mpc.solve(t, moved, state_with(center, xu, eta))
                assert solution.found, (t, time_to_step, local, solution.status)
                checked += 1
    assert checked > 100

"""The feasibility region of Prop. 1 in closed form (14)-(17) and its estimate F_est (Sect. IV).

The oracles are independent of the closed form: the bounds (6)-(11) are integrated numerically
(scipy quad, split at every kink) from a direct reading of the extreme ZMP trajectories and of
the anticipative tail; Prop. 1 is checked against QP-MPC itself (feasible 1 mm inside, infeasible
1 mm outside) and against the exact feasible interval of the QP's constraints, found with two
linear programs (scipy linprog). F_est is compared with F on a dense grid of Delta lambda.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
from factories import (
    DIAGONAL_VELOCITY,
    ROBOTS,
    discretization_margins,
    feasibility_bounds_quadrature,
    perturbed_plan_arrays,
    plan_arrays,
    random_time_in_phase,
    robot_config,
    schedule_of,
    state_with,
    walk_windows,
)
from scipy.optimize import linprog

from ismpc_ros.core.feasibility import (
    BOUND_ROWS,
    conservative_estimate,
    feasibility_coefficients,
)
from ismpc_ros.core.footsteps import LEFT, RIGHT, make_plan
from ismpc_ros.core.ismpc import IsMpc
from ismpc_ros.core.qp_backends import INFINITE_BOUND

WALK_S = 3.0


# --- plans ------------------------------------------------------------------------------------
@cache
def windows(robot: str) -> tuple:
    """(t_k, plan, state) of every tick of two walks: forward (right first), diagonal (left)."""
    cfg = robot_config(robot)
    forward = walk_windows(cfg, WALK_S, None, first_support_side=RIGHT)
    diagonal = walk_windows(cfg, WALK_S, DIAGONAL_VELOCITY[robot], first_support_side=LEFT)
    return tuple(forward + diagonal)


def realistic_cases(robot: str, count: int):
    """(t_k, plan) of `count` ticks spread over the walks (t_k on the grid, landing ticks too)."""
    source = windows(robot)
    picks = sorted({int(i) for i in np.linspace(0, len(source) - 1, count)})
    return [source[i][:2] for i in picks]


def random_cases(robot: str, count: int, seed: int, config=None):
    """(t_k, plan) of perturbed walk plans, t_k alternately in double and single support."""
    cfg = config or robot_config(robot)
    rng = np.random.default_rng(seed)
    source = windows(robot)
    out = []
    for i in range(count):
        _, plan, _ = source[int(rng.integers(len(source)))]
        arrays = perturbed_plan_arrays(rng, cfg, plan)
        t = random_time_in_phase(rng, arrays[2], arrays[3], double_support=i % 2 == 0)
        out.append((t, make_plan(*arrays)))
    return out


def coverage(cases):
    """{(double support?, support side)} met by the cases."""
    return {(plan.is_double_support(t), int(plan.sides[1])) for t, plan in cases}


ALL_PHASES = {(True, LEFT), (True, RIGHT), (False, LEFT), (False, RIGHT)}


# --- (a) closed form = quadrature of (6)-(11) -------------------------------------------------
@pytest.mark.parametrize("robot_name", ROBOTS)
def test_closed_form_matches_quadrature(robot_name):
    cfg = robot_config(robot_name)
    cases = realistic_cases(robot_name, 60) + random_cases(robot_name, 90, seed=11)
    assert coverage(cases) == ALL_PHASES
    assert len(cases) > 140
    worst = 0.0
    for t, plan in cases:
        coefficients = feasibility_coefficients(t, plan, cfg)
        expected = feasibility_bounds_quadrature(cfg, t, *plan_arrays(plan))
        got = coefficients.bounds()
        worst = max(worst, float(np.max(np.abs(got - expected))))
        np.testing.assert_allclose(
            got, expected, rtol=0, atol=1e-9, err_msg=f"t = {t:.4f}, rows {BOUND_ROWS}"
        )
        assert coefficients.in_double_support == bool(t < plan.ds_end_times_s[1])
        assert coefficients.delta_lambda == pytest.approx(
            math.exp(-cfg.eta * (plan.landing_times_s[2] - t)), rel=1e-12
        )
        assert np.all(got[[0, 2]] < got[[1, 3]])  # a non-empty rectangle
    assert worst < 1e-9


def test_closed_form_with_a_hand_made_plan():
    # one plan written out by hand: HRP-4, left support since t = 0, the right foot lands at 0.5
    cfg = robot_config("hrp4")
    positions = [[0.0, -0.1], [0.05, 0.1], [0.15, -0.1], [0.25, 0.1], [0.35, -0.1]]
    sides = [RIGHT, LEFT, RIGHT, LEFT, RIGHT]
    landing = [-0.5, 0.0, 0.5, 1.0, 1.5]
    ds_end = [-0.3, 0.2, 0.7, 1.2, 1.7]
    plan = make_plan(positions, sides, landing, ds_end)
    for t in (0.0, 0.05, 0.1999, 0.2, 0.33, 0.49):
        expected = feasibility_bounds_quadrature(cfg, t, *plan_arrays(plan))
        np.testing.assert_allclose(
            feasibility_coefficients(t, plan, cfg).bounds(),
            expected,
            atol=1e-9,
            err_msg=f"t = {t}",
        )


def test_needs_a_candidate_footstep():
    cfg = robot_config("hrp4")
    plan = make_plan([[0.0, -0.1], [0.0, 0.1]], [RIGHT, LEFT], [-0.5, 0.0], [-0.3, 0.2])
    with pytest.raises(ValueError, match="candidate"):
        feasibility_coefficients(0.1, plan, cfg)


# --- (b) the dependence on the time-to-step ---------------------------------------------------
def moving_boundaries(plan, t: float) -> np.ndarray:
    """Ramp boundaries (relative to t) that move with t_s^1 under the timing convention."""
    first = 1 if plan.is_double_support(t) else 2
    return np.concatenate([plan.landing_times_s[first:], plan.ds_end_times_s[first:]]) - t


def shifted_arrays(plan, t: float, shift: float):
    """Plan arrays with t_s^1 moved by `shift`: later timestamps too, and the DS ramp in DS."""
    positions, sides, landing, ds_end = plan_arrays(plan)
    first = 1 if plan.is_double_support(t) else 2
    landing[first:] += shift
    ds_end[first:] += shift
    return positions, sides, landing, ds_end


def safe_shift(plan, t: float, horizon: float) -> float:
    """The largest |shift| for which no moving ramp boundary crosses t_k or t_k + T_c."""
    boundaries = moving_boundaries(plan, t)
    distance = np.min(np.minimum(np.abs(boundaries), np.abs(boundaries - horizon)))
    return float(min(0.9 * distance, 0.05))


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_coefficients_predict_the_shifted_plan(robot_name):
    cfg = robot_config(robot_name)
    eta = cfg.eta
    cases = random_cases(robot_name, 40, seed=23) + realistic_cases(robot_name, 20)
    assert coverage(cases) == ALL_PHASES
    moved = 0.0
    checked = 0
    for t, plan in cases:
        limit = safe_shift(plan, t, cfg.horizon_s)
        if limit < 1e-4:
            continue
        coefficients = feasibility_coefficients(t, plan, cfg)
        t1 = plan.landing_times_s[2] - t
        for shift in (-limit, -0.3 * limit, 0.5 * limit, limit):
            arrays = shifted_arrays(plan, t, shift)
            make_plan(*arrays)  # still a valid plan
            expected = feasibility_bounds_quadrature(cfg, t, *arrays)
            dl = math.exp(-eta * (t1 + shift))
            np.testing.assert_allclose(
                coefficients.bounds(dl),
                expected,
                rtol=0,
                atol=1e-9,
                err_msg=f"t = {t:.4f}, shift {shift:+.4f} s, DS {plan.is_double_support(t)}",
            )
            moved = max(moved, float(np.max(np.abs(expected - coefficients.bounds()))))
            checked += 1
    assert checked > 200
    assert moved > 5e-3  # the shifts do move the bounds: the check is not vacuous


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_shift_next_landing_follows_the_timing_convention(robot_name):
    # GaitSchedule.shift_next_landing moves exactly what the coefficients assume
    cfg = robot_config(robot_name)
    eta = cfg.eta
    cases = realistic_cases(robot_name, 60)
    assert coverage(cases) == ALL_PHASES
    checked = 0
    for t, plan in cases:
        limit = safe_shift(plan, t, cfg.horizon_s)
        if limit < 1e-4:
            continue
        checked += 1
        coefficients = feasibility_coefficients(t, plan, cfg)
        shift = -0.7 * limit if int(round(t / cfg.sampling_time_s)) % 2 else 0.7 * limit
        schedule = schedule_of(cfg, plan)
        np.testing.assert_array_equal(schedule.window(t).landing_times_s, plan.landing_times_s)
        new_landing = plan.next_landing_time_s + shift
        applied = schedule.shift_next_landing(new_landing, plan.is_double_support(t))
        assert applied == pytest.approx(shift, abs=1e-12)
        shifted = schedule.window(t)
        for got, want in zip(plan_arrays(shifted), shifted_arrays(plan, t, shift)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        expected = feasibility_bounds_quadrature(cfg, t, *plan_arrays(shifted))
        dl = math.exp(-eta * (new_landing - t))
        np.testing.assert_allclose(coefficients.bounds(dl), expected, atol=1e-9)
        np.testing.assert_allclose(
            feasibility_coefficients(t, shifted, cfg).bounds(), expected, atol=1e-9
        )
    assert checked > 20


def touchdown_cases(robot: str, count: int, seed: int):
    """(t_k, plan) with t_k = t_s^0 (the tick the support foot lands) on random plans.

    Apart from the current ramp's start (at t_k), every ramp boundary that moves with t_s^1 is
    at least 0.06 s away from t_k and t_k + T_c, and no ramp straddles t_k + T_c.
    """
    cfg = robot_config(robot)
    rng = np.random.default_rng(seed)
    source = windows(robot)
    out = []
    while len(out) < count:
        _, plan, _ = source[int(rng.integers(len(source)))]
        arrays = perturbed_plan_arrays(rng, cfg, plan)
        t = float(arrays[2][1])
        candidate = make_plan(*arrays)
        others = np.concatenate([arrays[2][2:], arrays[3][1:]]) - t
        far = np.min(np.minimum(np.abs(others), np.abs(others - cfg.horizon_s))) > 0.06
        if far and not straddles_horizon_end(candidate, t, cfg.horizon_s):
            out.append((t, candidate))
    return out


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_double_support_form_holds_at_the_touchdown_tick(robot_name):
    # At t_k = t_s^0 the robot is in double support (t_s^0 <= t_k < t_s^0 + T_ds^0) and the
    # bounds must take the form (14)-(15), beta_ds = (x^0 - x^{-1}) / (eta T_ds^0) as in the
    # paper. QP-STA may only land earlier at that tick (the re-timed ramp may not start after
    # t_k), which moves the ramp's start before t_k: the coefficients must predict those bounds.
    cfg = robot_config(robot_name)
    eta = cfg.eta
    cases = touchdown_cases(robot_name, 12, seed=61)
    failures = []
    for t, plan in cases:
        assert plan.is_double_support(t)
        coefficients = feasibility_coefficients(t, plan, cfg)
        increments = plan.positions_in_world[1] - plan.positions_in_world[0]
        width = plan.ds_end_times_s[1] - plan.landing_times_s[1]
        paper_beta = np.repeat(increments, 2) / (eta * width)
        t1 = plan.landing_times_s[2] - t
        worst = 0.0
        for shift in (-0.001, -0.01, -0.05):
            arrays = shifted_arrays(plan, t, shift)
            expected = feasibility_bounds_quadrature(cfg, t, *arrays)
            got = coefficients.bounds(math.exp(-eta * (t1 + shift)))
            worst = max(worst, float(np.max(np.abs(got - expected))))
        if not np.allclose(coefficients.beta, paper_beta, rtol=1e-9, atol=1e-12) or worst > 1e-9:
            failures.append(
                f"t_k = t_s^0 = {t:.4f}: beta {coefficients.beta.round(5).tolist()}"
                f" (paper {paper_beta.round(5).tolist()}), bounds after landing up"
                f" to 50 ms earlier off by {worst * 1e3:.2f} mm"
            )
    assert not failures, "\n".join(failures)


# --- (c) Prop. 1: QP-MPC is feasible iff (x_u, y_u) is in F ----------------------------------
def qp_interval(mpc: IsMpc, t: float, plan, state: np.ndarray, axis: int) -> tuple:
    """[min, max] of x_u over QP-MPC's constraints (rows 1..), by two LPs on IsMpc.build."""
    problem = mpc.build(t, plan, state)[axis]
    a = np.array(problem.a)
    lower, upper = np.array(problem.lower), np.array(problem.upper)
    xu = state[axis, 0] + state[axis, 1] / mpc.eta
    offset = lower[0] - xu  # row 0: stability_row . x = x_u + offset
    rows, lo, hi = a[1:], lower[1:], upper[1:]
    has_hi, has_lo = hi < 0.5 * INFINITE_BOUND, lo > -0.5 * INFINITE_BOUND
    a_ub = np.vstack([rows[has_hi], -rows[has_lo]])
    b_ub = np.concatenate([hi[has_hi], -lo[has_lo]])
    free = [(None, None)] * a.shape[1]
    extremes = []
    for sense in (1.0, -1.0):  # min, then max
        result = linprog(sense * a[0], A_ub=a_ub, b_ub=b_ub, bounds=free, method="highs")
        assert result.status == 0, result.message
        extremes.append(float(a[0] @ result.x) - offset)
    return extremes[0], extremes[1]


def prop1_configs():
    return {
        "hrp4": robot_config("hrp4"),
        "nao": robot_config("nao"),
        # NAO sampled like HRP-4: the same 1 mm test applies
        "nao-fine": robot_config("nao").replace(sampling_time_s=0.01, horizon_steps=100),
    }


@pytest.mark.parametrize("setup", ["hrp4", "nao", "nao-fine"])
def test_prop1_qp_feasible_inside_infeasible_outside(setup):
    robot = setup.split("-")[0]
    cfg = prop1_configs()[setup]
    eta = cfg.eta
    mpc = IsMpc(cfg)
    cases = random_cases(robot, 48, seed=31, config=cfg) + realistic_cases(robot, 24)
    assert coverage(cases) == ALL_PHASES
    one_mm = 1e-3
    worst_first = 0.0
    for t, plan in cases:
        bounds = feasibility_coefficients(t, plan, cfg).bounds()
        center = plan.sliding_region_center(t)
        middle = np.array([bounds[0] + bounds[1], bounds[2] + bounds[3]]) / 2.0
        first, kinks = discretization_margins(cfg, t, plan, center)
        worst_first = max(worst_first, float(np.max(first)))
        for row in range(4):
            axis, sign = row // 2, (-1.0, 1.0)[row % 2]
            if setup == "nao":
                # delta = 0.05 s: the gap reaches several mm; use the derived bound instead
                inside = first[row] + kinks[row] + 1e-4
                outside = kinks[row] + 1e-4
            else:
                inside = outside = one_mm
            for offset, feasible in ((-inside, True), (outside, False)):
                xu = middle.copy()  # the other axis at the middle of its interval
                xu[axis] = bounds[row] + sign * offset
                solution = mpc.solve(t, plan, state_with(center, xu, eta))
                assert solution.found is feasible, (
                    f"{BOUND_ROWS[row]} {'inside' if feasible else 'outside'} by "
                    f"{abs(offset) * 1e3:.2f} mm, t = {t:.4f}, DS "
                    f"{plan.is_double_support(t)}: {solution.status}"
                )
    # the gap of the first interval (ZMP at the center of the region), ~ eta delta / 2 * d_z / 2
    x = eta * cfg.sampling_time_s
    expected_gap = (
        (1.0 - (1.0 - math.exp(-x)) / x) * 0.5 * max(cfg.footprint_x_m, cfg.footprint_y_m)
    )
    assert worst_first == pytest.approx(expected_gap, rel=1e-9)
    assert expected_gap < (0.8e-3 if setup != "nao" else 4e-3)


@pytest.mark.parametrize("setup", ["hrp4", "nao", "nao-fine"])
def test_prop1_against_the_exact_interval_of_the_qp(setup):
    robot = setup.split("-")[0]
    cfg = prop1_configs()[setup]
    eta = cfg.eta
    mpc = IsMpc(cfg)
    cases = random_cases(robot, 24, seed=41, config=cfg) + realistic_cases(robot, 16)
    assert coverage(cases) == ALL_PHASES
    gaps = []
    for t, plan in cases:
        bounds = feasibility_coefficients(t, plan, cfg).bounds()
        center = plan.sliding_region_center(t)
        middle = np.array([bounds[0] + bounds[1], bounds[2] + bounds[3]]) / 2.0
        first, kinks = discretization_margins(cfg, t, plan, center)
        for axis in range(2):
            state = state_with(center, middle, eta)
            lp_min, lp_max = qp_interval(mpc, t, plan, state, axis)
            # how much smaller the QP's interval is than F, per bound
            shrink = np.array([lp_min - bounds[2 * axis], bounds[2 * axis + 1] - lp_max])
            rows = [2 * axis, 2 * axis + 1]
            assert np.all(shrink >= -kinks[rows] - 1e-7), (t, shrink, kinks[rows])
            assert np.all(shrink <= first[rows] + kinks[rows] + 1e-7), (t, shrink, first[rows])
            gaps.extend(shrink.tolist())
            # QP-MPC's own verdict flips exactly at the LP's interval ends
            for value, feasible in (
                (lp_min + 1e-5, True),
                (lp_min - 1e-5, False),
                (lp_max - 1e-5, True),
                (lp_max + 1e-5, False),
            ):
                xu = middle.copy()
                xu[axis] = value
                solution = mpc.solve(t, plan, state_with(center, xu, eta))
                assert solution.found is feasible, (t, axis, value - lp_min, solution.status)
    gaps = np.array(gaps)
    # the gap is of the order of eta delta / 2 * d_z / 2 (the ZMP starts at the region center)
    scale = 0.5 * eta * cfg.sampling_time_s * 0.5 * cfg.footprint_x_m
    assert 0.4 * scale < np.min(gaps) and np.max(gaps) < 1.6 * scale
    if setup != "nao":
        assert np.max(gaps) < 1e-3


# --- (d) F_est is inside F --------------------------------------------------------------------
def straddles_horizon_end(plan, t: float, horizon: float) -> bool:
    """Whether a ramp that moves with t_s^1 (j >= 1 in SS) is under way at t + T_c."""
    starts = plan.landing_times_s[2:] - t
    ends = plan.ds_end_times_s[2:] - t
    return bool(np.any((starts < horizon) & (horizon < ends)))


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_estimate_is_inside_the_region(robot_name):
    cfg = robot_config(robot_name)
    eta = cfg.eta
    rng = np.random.default_rng(5)
    cases = random_cases(robot_name, 120, seed=53) + realistic_cases(robot_name, 60)
    assert coverage(cases) == ALL_PHASES
    exact_single_support = straddling = 0
    for t, plan in cases:
        coefficients = feasibility_coefficients(t, plan, cfg)
        t1 = plan.landing_times_s[2] - t
        # an interval of time-to-step around the plan's, as QP-STA would see
        earliest = max(t1 - rng.uniform(0.0, 0.3), 1e-3)
        latest = t1 + rng.uniform(0.0, 0.3)
        dl_min, dl_max = math.exp(-eta * latest), math.exp(-eta * earliest)
        estimate = conservative_estimate(coefficients, dl_min, dl_max)
        grid = np.linspace(dl_min, dl_max, 201)
        region = np.array([coefficients.bounds(dl) for dl in grid])
        inner = np.array([estimate.bounds(dl) for dl in grid])
        assert np.all(inner[:, [0, 2]] >= region[:, [0, 2]] - 1e-12), t
        assert np.all(inner[:, [1, 3]] <= region[:, [1, 3]] + 1e-12), t
        # the tangent touches at the midpoint, the chord at the ends: F_est is not loose
        mid = 0.5 * (dl_min + dl_max)
        for row in range(4):
            touch = [mid] if (coefficients.beta[row] > 0) == (row % 2 == 0) else [dl_min, dl_max]
            for dl in touch:
                assert estimate.bounds(dl)[row] == pytest.approx(
                    coefficients.bounds(dl)[row], abs=1e-12
                )
        straddles = straddles_horizon_end(plan, t, cfg.horizon_s)
        if coefficients.in_double_support:
            if not straddles and t > plan.landing_times_s[1]:
                # the ramp of the current double support makes the bounds nonlinear (14)-(15)
                increments = plan.positions_in_world[1] - plan.positions_in_world[0]
                assert np.all((coefficients.beta[[0, 1]] != 0.0) == (increments[0] != 0.0))
                assert np.all(coefficients.beta[[2, 3]] != 0.0)
        elif not straddles:
            # (16)-(17): linear in Delta lambda, F_est = F
            assert np.all(coefficients.beta == 0.0)
            np.testing.assert_array_equal(estimate.alpha_bar, coefficients.alpha)
            np.testing.assert_array_equal(estimate.gamma_bar, coefficients.gamma)
            np.testing.assert_array_equal(inner, region)
            exact_single_support += 1
        else:
            assert np.any(coefficients.beta != 0.0)
            straddling += 1
    assert exact_single_support > 10 and straddling > 3


def test_estimate_of_a_degenerate_interval_is_the_tangent():
    cfg = robot_config("hrp4")
    t, plan = realistic_cases("hrp4", 600)[3]  # in the first double support
    coefficients = feasibility_coefficients(t, plan, cfg)
    assert coefficients.in_double_support
    dl = coefficients.delta_lambda
    estimate = conservative_estimate(coefficients, dl, dl)
    np.testing.assert_allclose(estimate.bounds(dl), coefficients.bounds(dl), atol=1e-12)
    # and the slope is the tangent's: d/d dl (alpha dl + beta log dl) = alpha + beta / dl
    np.testing.assert_allclose(
        estimate.alpha_bar, coefficients.alpha + coefficients.beta / dl, rtol=1e-12
    )


# --- (e) a finite plan's standing footstep ------------------------------------------------------
def standing_cases(cfg) -> list:
    """(t_k, window) of a finite plan's closed-loop walk while its window ends standing."""
    from ismpc_ros.core.candidate_generator import CandidateFootstep
    from ismpc_ros.core.simulation import ClosedLoop

    half = 0.5 * cfg.foot_separation_m
    plan = []
    for j in range(1, 4):
        side = LEFT if j % 2 else RIGHT
        landing = cfg.step_duration_s * j
        plan.append(
            CandidateFootstep(
                0.04 * j, side * half, side, landing, landing + cfg.double_support_duration_s
            )
        )
    loop = ClosedLoop(cfg, footstep_plan=plan)
    out = []
    for _ in range(int(round(3.0 / cfg.sampling_time_s))):
        t = loop.time_s
        assert "fell" not in loop.step()
        window = loop.schedule.window(t)
        if window.ends_standing and window.num_candidates >= 1:
            out.append((t, window))
    return out


@pytest.mark.parametrize("setup", ["hrp4", "nao-fine"])
def test_the_standing_footstep_is_fixed_in_f_as_in_the_qp(setup):
    # F holds the standing footstep where the plan has it relative to the footstep before it,
    # as IS-MPC's QP does: F's bounds are the QP's exact interval (LPs) but for the
    # discretization margins
    cfg = prop1_configs()[setup]
    mpc = IsMpc(cfg)
    cases = standing_cases(cfg)[::6]
    assert len(cases) > 10
    assert {plan.num_candidates for _, plan in cases} >= {1, 2}
    assert {plan.is_double_support(t) for t, plan in cases} == {True, False}
    for t, plan in cases:
        bounds = feasibility_coefficients(t, plan, cfg).bounds()
        center = plan.sliding_region_center(t)
        middle = np.array([bounds[0] + bounds[1], bounds[2] + bounds[3]]) / 2.0
        first, kinks = discretization_margins(cfg, t, plan, center)
        for axis in range(2):
            state = state_with(center, middle, cfg.eta)
            lp_min, lp_max = qp_interval(mpc, t, plan, state, axis)
            shrink = np.array([lp_min - bounds[2 * axis], bounds[2 * axis + 1] - lp_max])
            rows = [2 * axis, 2 * axis + 1]
            assert np.all(shrink >= -kinks[rows] - 1e-7), (t, shrink, kinks[rows])
            assert np.all(shrink <= first[rows] + kinks[rows] + 1e-7), (t, shrink, first[rows])

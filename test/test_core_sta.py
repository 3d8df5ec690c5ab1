"""QP-STA (Sect. IV-C), its fallback (Sect. V-C) and the push recovery of Sect. V-A.

The oracles are independent of sta.py: QP-STA is solved by a generic QP solver (qpsolvers with
quadprog) and its least-violation fallback by a linear program (scipy linprog); the timing limits
and eps_t are recomputed from the paper's formulas; the adapted timing is checked against F_est
(recomputed from the coefficients of F), against the bounds of F integrated numerically on the
re-timed plan, and against QP-MPC itself on the re-timed plan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cache

import numpy as np
import pytest
import qpsolvers
from factories import (
    DIAGONAL_VELOCITY,
    ROBOTS,
    discretization_margins,
    feasibility_bounds_quadrature,
    plan_arrays,
    region_center_eq1,
    robot_config,
    schedule_of,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from ismpc_ros.core import sta as sta_module
from ismpc_ros.core.feasibility import conservative_estimate, feasibility_coefficients
from ismpc_ros.core.footsteps import LEFT, RIGHT, FootstepPlan
from ismpc_ros.core.ismpc import IsMpc
from ismpc_ros.core.simulation import ClosedLoop, Push, simulate
from ismpc_ros.core.sta import (
    STATUS_ADAPTED,
    STATUS_LEAST_VIOLATION,
    STATUS_NOMINAL,
    STATUS_STEP_EARLY,
    STATUS_TIMING,
    StaProblem,
    StepTimingAdapter,
    least_violation,
    solve_sta,
)
from ismpc_ros.core.timing import TimingContext, TimingDecision
from ismpc_ros.robots import load_robot


# --- (a) the one-variable QP ------------------------------------------------------------------
def random_problem(rng: np.random.Generator) -> StaProblem:
    """A random QP-STA: some rows zero, candidate inside or outside, timing sometimes empty."""
    lo, hi = np.sort(rng.uniform(0.0, 1.0, 2))
    if rng.random() < 0.05:
        lo, hi = hi, lo  # no timing interval at all
    a = rng.normal(0.0, 1.0, 4) * (rng.random(4) > 0.2)
    point = rng.uniform(min(lo, hi), max(lo, hi))  # feasible by construction about half the time
    noise = rng.normal(0.0, 0.1, 4)
    b = a * point + (np.abs(noise) if rng.random() < 0.5 else noise)
    candidate = float(rng.uniform(-0.2, 1.2))
    return StaProblem(candidate, tuple(a.tolist()), tuple(b.tolist()), float(lo), float(hi))


def generic_qp(problem: StaProblem):
    """min (dl - dl_hat)^2 s.t. a dl <= b, dl_min <= dl <= dl_max by quadprog; None: infeasible."""
    if problem.delta_lambda_min > problem.delta_lambda_max:
        return None
    x = qpsolvers.solve_qp(
        np.array([[2.0]]),
        np.array([-2.0 * problem.delta_lambda_candidate]),
        np.asarray(problem.a, dtype=float).reshape(-1, 1),
        np.asarray(problem.b, dtype=float),
        lb=np.array([problem.delta_lambda_min]),
        ub=np.array([problem.delta_lambda_max]),
        solver="quadprog",
    )
    return None if x is None else float(x[0])


def test_solve_sta_matches_a_generic_qp_solver():
    rng = np.random.default_rng(2024)
    feasible = infeasible = moved = 0
    for _ in range(3000):
        problem = random_problem(rng)
        ours = solve_sta(problem)
        reference = generic_qp(problem)
        assert ours.feasible is (reference is not None), problem
        if reference is None:
            infeasible += 1
            continue
        feasible += 1
        assert ours.delta_lambda == pytest.approx(reference, abs=1e-9), problem
        moved += ours.delta_lambda != problem.delta_lambda_candidate
        # the interval reported is the feasible set: its ends meet every constraint
        lo, hi = ours.interval
        assert problem.delta_lambda_min <= lo <= hi <= problem.delta_lambda_max
        a, b = np.asarray(problem.a), np.asarray(problem.b)
        for end in (lo, hi):
            assert np.all(a * end <= b + 1e-12)
    assert feasible > 500 and infeasible > 500 and moved > 300


def test_solve_sta_keeps_a_feasible_candidate_exactly():
    problem = StaProblem(0.4, (1.0, -1.0, 0.0, 0.0), (0.5, -0.1, 0.0, 1.0), 0.2, 0.9)
    solution = solve_sta(problem)
    assert solution.feasible and solution.delta_lambda == 0.4
    assert solution.interval == (pytest.approx(0.2), pytest.approx(0.5))
    # a zero row with a negative right-hand side can never be met
    problem = replace(problem, b=(0.5, -0.1, -1e-9, 1.0))
    assert solve_sta(problem).feasible is False
    assert generic_qp(problem) is None


def worst_violation(problem: StaProblem, dl: float) -> float:
    return max(ai * dl - bi for ai, bi in zip(problem.a, problem.b))


def minimax_lp(problem: StaProblem) -> tuple[float, float]:
    """min over dl in [dl_min, dl_max] of max_i (a_i dl - b_i), by linprog on (dl, s)."""
    a = np.asarray(problem.a, dtype=float)
    a_ub = np.column_stack([a, -np.ones(4)])
    result = linprog(
        [0.0, 1.0],
        A_ub=a_ub,
        b_ub=np.asarray(problem.b, dtype=float),
        bounds=[(problem.delta_lambda_min, problem.delta_lambda_max), (None, None)],
        method="highs",
    )
    assert result.status == 0, result.message
    return float(result.x[0]), float(result.fun)


def test_least_violation_minimizes_the_worst_violation():
    rng = np.random.default_rng(77)
    checked = 0
    for _ in range(500):
        problem = random_problem(rng)
        lo, hi = problem.delta_lambda_min, problem.delta_lambda_max
        chosen = least_violation(problem)
        if lo > hi:
            assert chosen == hi
            continue
        assert lo <= chosen <= hi
        grid = np.linspace(lo, hi, 4001)
        a, b = np.asarray(problem.a)[:, None], np.asarray(problem.b)[:, None]
        on_grid = float(np.min(np.max(a * grid - b, axis=0)))
        _, optimum = minimax_lp(problem)
        assert worst_violation(problem, chosen) == pytest.approx(optimum, abs=1e-9)
        assert worst_violation(problem, chosen) <= on_grid + 1e-12
        checked += 1
    assert checked > 330


# --- closed-loop ticks as QP-STA sees them ----------------------------------------------------
@dataclass
class StaTick:
    t_s: float
    plan: FootstepPlan
    state: np.ndarray
    context: TimingContext
    decision: TimingDecision


def capture_sta(
    config,
    duration_s: float,
    velocity=None,
    first_support_side: int = RIGHT,
    push: Push | None = None,
) -> list[StaTick]:
    """Every (t, plan, state, context, decision) that the STA of a closed loop saw."""
    adapter = StepTimingAdapter(config)
    captured: list[StaTick] = []
    adapt = adapter.adapt

    def recording(t_s, plan, state, context):
        decision = adapt(t_s, plan, state, context)
        captured.append(StaTick(float(t_s), plan, np.array(state, dtype=float), context, decision))
        return decision

    adapter.adapt = recording
    loop = ClosedLoop(config, velocity, adapter, first_support_side=first_support_side)
    for _ in range(int(round(duration_s / config.sampling_time_s))):
        record = loop.step(push)
        assert "fell" not in record, record["fell"]
    return captured


@cache
def walk_ticks(robot: str, swing_bound: bool) -> tuple:
    cfg = setup_config(robot, swing_bound)
    return tuple(
        capture_sta(cfg, 2.5, DIAGONAL_VELOCITY[robot], RIGHT) + capture_sta(cfg, 2.5, None, LEFT)
    )


SETUPS = [(robot, swing) for robot in ROBOTS for swing in (False, True)]


def setup_config(robot: str, swing_bound: bool):
    """The paper's QP-STA (margins eps only; test_first_interval.py checks NAO's extra one)."""
    return robot_config(robot).replace(
        sta_swing_time_bound=swing_bound, sta_first_interval_margin=False
    )


# --- independent QP-STA data ------------------------------------------------------------------
def timing_limits(cfg, tick_t: float, plan: FootstepPlan, context: TimingContext):
    """(dl_min, dl_max, eps_t) from the paper: T_s_min/max from t_s^0, eps_t, the ramp."""
    eta = cfg.eta
    positions, _, landing, ds_end = plan_arrays(plan)
    touchdown = context.support_touchdown_time_s
    if context.in_double_support:
        center = region_center_eq1(positions, landing, ds_end, tick_t)
        eps_t = (landing[2] - ds_end[1]) + np.max(np.abs(center - positions[1])) / (
            cfg.zmp_velocity_max_mps
        )
    elif cfg.sta_swing_time_bound:
        target = (
            positions[2]
            if context.previous_target_in_world is None
            else np.asarray(context.previous_target_in_world)[:2]
        )
        swing = np.asarray(context.swing_foot_position_in_world)[:2]
        eps_t = np.max(np.abs(swing - target)) / cfg.swing_velocity_max_mps
    else:
        eps_t = 0.0
    earliest = max(touchdown + cfg.step_duration_min_s, tick_t + eps_t)
    latest = touchdown + cfg.step_duration_max_s
    if context.in_double_support:
        # the re-timed double support ramp must not start after t_k
        latest = min(latest, landing[2] + (tick_t - landing[1]))
    return math.exp(-eta * (latest - tick_t)), math.exp(-eta * (earliest - tick_t)), eps_t


def estimate_for(cfg, tick_t: float, plan: FootstepPlan, context: TimingContext):
    """F_est linearized over the timing interval (widened to hold the candidate)."""
    coefficients = feasibility_coefficients(tick_t, plan, cfg)
    dl_min, dl_max, _ = timing_limits(cfg, tick_t, plan, context)
    candidate = coefficients.delta_lambda
    lo, hi = min(dl_min, dl_max, candidate), max(dl_min, dl_max, candidate)
    return coefficients, conservative_estimate(coefficients, lo, hi)


def margins_left(bounds: np.ndarray, xu: np.ndarray) -> np.ndarray:
    """How far (x_u, y_u) is inside each bound [m]: (x - x^m, x^M - x, y - y^m, y^M - y)."""
    return np.array([xu[0] - bounds[0], bounds[1] - xu[0], xu[1] - bounds[2], bounds[3] - xu[1]])


def divergent(state: np.ndarray, eta: float) -> np.ndarray:
    return state[:, 0] + state[:, 1] / eta


def with_divergent(state: np.ndarray, xu: np.ndarray, eta: float) -> np.ndarray:
    """The state with the CoM velocity changed so that x_c + xdot_c / eta = xu."""
    out = np.array(state, dtype=float)
    out[:, 1] = eta * (np.asarray(xu) - out[:, 0])
    return out


def eps_of(cfg) -> np.ndarray:
    return np.repeat([cfg.feasibility_margin_x_m, cfg.feasibility_margin_y_m], 2)


def retimed(
    plan: FootstepPlan, config, tick_t: float, landing_s: float, in_double_support: bool
) -> FootstepPlan:
    schedule = schedule_of(config, plan)
    schedule.shift_next_landing(landing_s, in_double_support)
    return schedule.window(tick_t)


# --- (b) StepTimingAdapter.adapt --------------------------------------------------------------
@pytest.mark.parametrize("robot_name, swing_bound", SETUPS)
def test_candidate_kept_inside_the_estimate(robot_name, swing_bound):
    cfg = setup_config(robot_name, swing_bound)
    eta = cfg.eta
    adapter = StepTimingAdapter(cfg)
    rng = np.random.default_rng(3)
    statuses = {STATUS_NOMINAL: 0}
    ticks = walk_ticks(robot_name, swing_bound)[::2]
    for tick in ticks:
        coefficients, estimate = estimate_for(cfg, tick.t_s, tick.plan, tick.context)
        candidate = coefficients.delta_lambda
        bounds = estimate.bounds(candidate)
        slack = eps_of(cfg) + 1e-3
        lows, highs = bounds[[0, 2]] + slack[[0, 2]], bounds[[1, 3]] - slack[[1, 3]]
        assert np.all(lows < highs), tick.t_s
        xu = lows + (highs - lows) * rng.uniform(0.0, 1.0, 2)
        state = with_divergent(tick.state, xu, eta)
        decision = adapter.adapt(tick.t_s, tick.plan, state, tick.context)
        dl_min, dl_max, _ = timing_limits(cfg, tick.t_s, tick.plan, tick.context)
        np.testing.assert_allclose(decision.report["sta_interval"], [dl_min, dl_max], rtol=1e-12)
        if dl_min <= candidate <= dl_max:
            assert decision.status == STATUS_NOMINAL, (tick.t_s, decision.report)
            assert decision.landing_time_s is None
            report = decision.report
            np.testing.assert_allclose(
                [report["xu_min"], report["xu_max"], report["yu_min"], report["yu_max"]],
                bounds,
                atol=1e-12,
            )
        else:
            # the timing limits alone exclude the candidate: it cannot be kept
            assert decision.status != STATUS_NOMINAL
            check_decision(cfg, tick, state, decision)
        statuses[decision.status] = statuses.get(decision.status, 0) + 1
    assert statuses[STATUS_NOMINAL] > 0.7 * len(ticks), statuses


def satisfied(estimate, dl: float, xu: np.ndarray, eps: np.ndarray, tol: float) -> bool:
    return bool(np.all(margins_left(estimate.bounds(dl), xu) >= eps - tol))


def violations_on(estimate, grid: np.ndarray, xu: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """max over the rows of eps - margin of (x_u, y_u) in F_est, at each dl of the grid."""
    bounds = (
        np.asarray(estimate.alpha_bar)[:, None] * grid + np.asarray(estimate.gamma_bar)[:, None]
    )
    left = np.array([xu[0] - bounds[0], bounds[1] - xu[0], xu[1] - bounds[2], bounds[3] - xu[1]])
    return np.max(eps[:, None] - left, axis=0)


def check_decision(cfg, tick: StaTick, state: np.ndarray, decision: TimingDecision) -> str:
    """Check one adapt() outcome against the independent QP-STA data; returns the status."""
    eta = cfg.eta
    eps = eps_of(cfg)
    xu = divergent(state, eta)
    coefficients, estimate = estimate_for(cfg, tick.t_s, tick.plan, tick.context)
    candidate = coefficients.delta_lambda
    dl_min, dl_max, eps_t = timing_limits(cfg, tick.t_s, tick.plan, tick.context)
    report = decision.report
    dl = report["sta_delta_lambda"]
    where = f"t = {tick.t_s:.3f}, DS {tick.context.in_double_support}, {decision.status}"
    np.testing.assert_allclose(report["sta_interval"], [dl_min, dl_max], rtol=1e-12, err_msg=where)
    assert report["sta_eps_t_s"] == pytest.approx(eps_t, abs=1e-12), where
    assert report["sta_delta_lambda_candidate"] == pytest.approx(candidate, rel=1e-12)
    reported = np.array([report["xu_min"], report["xu_max"], report["yu_min"], report["yu_max"]])
    np.testing.assert_allclose(reported, estimate.bounds(dl), atol=1e-12, err_msg=where)
    if decision.landing_time_s is None:
        assert dl == candidate, where
    else:
        assert decision.landing_time_s == pytest.approx(
            tick.t_s + math.log(1.0 / dl) / eta, abs=1e-12
        ), where
    if decision.status in (STATUS_NOMINAL, STATUS_ADAPTED):
        landing = tick.t_s - math.log(dl) / eta
        touchdown = tick.context.support_touchdown_time_s
        assert landing - touchdown >= cfg.step_duration_min_s - 1e-9, where
        assert landing - touchdown <= cfg.step_duration_max_s + 1e-9, where
        assert landing - tick.t_s >= eps_t - 1e-9, where
        if tick.context.in_double_support:
            moved_start = tick.plan.landing_times_s[1] + (landing - tick.plan.next_landing_time_s)
            assert moved_start <= tick.t_s + 1e-9, where
        assert satisfied(estimate, dl, xu, eps, 1e-9), where
        # F_est is inside F
        assert np.all(margins_left(coefficients.bounds(dl), xu) >= eps - 1e-9), where
        # the nearest such dl to the candidate: nothing strictly between them is feasible
        if decision.status == STATUS_ADAPTED:
            between = np.linspace(candidate, dl, 102)[1:-1]
            between = between[np.abs(between - dl) > 1e-9 * dl]
            ok = (
                (dl_min <= between)
                & (between <= dl_max)
                & (violations_on(estimate, between, xu, eps) <= 0.0)
            )
            assert not np.any(ok), (where, between[ok])
    elif decision.status == STATUS_STEP_EARLY:
        assert not tick.context.in_double_support, where
        assert dl == pytest.approx(dl_max, rel=1e-12), where
        assert dl_min <= dl_max
        grid = np.linspace(dl_min, dl_max, 301)
        assert np.all(violations_on(estimate, grid, xu, eps) > -1e-9), where
    elif decision.status == STATUS_LEAST_VIOLATION:
        assert tick.context.in_double_support, where
        assert dl_min * (1 - 1e-12) <= dl <= dl_max * (1 + 1e-12), where
        grid = np.linspace(dl_min, dl_max, 301)
        on_grid = violations_on(estimate, grid, xu, eps)
        assert np.all(on_grid > -1e-9), where
        assert violations_on(estimate, np.array([dl]), xu, eps)[0] <= np.min(on_grid) + 1e-9
    elif decision.status == STATUS_TIMING:
        assert dl_min > dl_max, where
        assert dl == pytest.approx(dl_max, rel=1e-12), where
    else:
        raise AssertionError(f"unexpected status: {where}")
    return decision.status


def pushed_states(cfg, tick: StaTick, rng: np.random.Generator, count: int):
    """States whose (x_u, y_u) leave F_est (with margins) at the candidate timing."""
    eta = cfg.eta
    coefficients, estimate = estimate_for(cfg, tick.t_s, tick.plan, tick.context)
    bounds = estimate.bounds(coefficients.delta_lambda)
    eps = eps_of(cfg)
    middle = np.array([bounds[0] + bounds[1], bounds[2] + bounds[3]]) / 2.0
    scale = 0.03 if cfg.robot_name == "hrp4" else 0.012
    for _ in range(count):
        row = int(rng.integers(4))
        axis, sign = row // 2, (-1.0, 1.0)[row % 2]
        xu = middle.copy()
        if rng.random() < 0.3:  # the other axis anywhere inside
            other = 1 - axis
            xu[other] = rng.uniform(
                bounds[2 * other] + eps[2 * other], bounds[2 * other + 1] - eps[2 * other]
            )
        xu[axis] = bounds[row] - sign * eps[row] + sign * rng.uniform(1e-4, scale)
        yield with_divergent(tick.state, xu, eta)


@pytest.mark.parametrize("robot_name, swing_bound", SETUPS)
def test_adapted_timing_restores_the_estimate(robot_name, swing_bound):
    cfg = setup_config(robot_name, swing_bound)
    adapter = StepTimingAdapter(cfg)
    rng = np.random.default_rng(17)
    counts: dict = {}
    for tick in walk_ticks(robot_name, swing_bound)[::3]:
        for state in pushed_states(cfg, tick, rng, 3):
            decision = adapter.adapt(tick.t_s, tick.plan, state, tick.context)
            status = check_decision(cfg, tick, state, decision)
            assert status != STATUS_NOMINAL
            key = (tick.context.in_double_support, status)
            counts[key] = counts.get(key, 0) + 1
    # every rule acted, in its phase
    assert counts.get((True, STATUS_ADAPTED), 0) > 10, counts
    assert counts.get((False, STATUS_ADAPTED), 0) > 10, counts
    assert counts.get((False, STATUS_STEP_EARLY), 0) > 5, counts
    assert counts.get((True, STATUS_LEAST_VIOLATION), 0) > 5, counts


@pytest.mark.parametrize("swing_bound", [False, True])
def test_eps_t_binds_in_single_support(swing_bound):
    # a swing foot far from its target: with the bound, QP-STA keeps enough time to get there
    cfg = setup_config("nao", swing_bound)
    adapter = StepTimingAdapter(cfg)
    checked = extended = 0
    for tick in walk_ticks("nao", swing_bound):
        if tick.context.in_double_support or tick.context.previous_target_in_world is None:
            continue
        target = np.asarray(tick.context.previous_target_in_world)
        remaining = tick.plan.next_landing_time_s - tick.t_s
        gap = 1.5 * remaining * cfg.swing_velocity_max_mps + 0.01
        swing = np.array([target[0] - gap, target[1], 0.02])
        context = replace(tick.context, swing_foot_position_in_world=swing)
        decision = adapter.adapt(tick.t_s, tick.plan, tick.state, context)
        check_decision(cfg, replace(tick, context=context), tick.state, decision)
        landing = (
            tick.plan.next_landing_time_s
            if decision.landing_time_s is None
            else decision.landing_time_s
        )
        latest = context.support_touchdown_time_s + cfg.step_duration_max_s
        eps_t = gap / cfg.swing_velocity_max_mps
        if swing_bound:
            assert decision.report["sta_eps_t_s"] == pytest.approx(eps_t, rel=1e-12)
            assert decision.status != STATUS_NOMINAL  # the candidate leaves too little time
            if decision.status == STATUS_ADAPTED:
                assert landing - tick.t_s >= eps_t - 1e-9
                assert landing > tick.plan.next_landing_time_s  # the step is extended
                assert landing <= latest + 1e-9
                extended += 1
        else:
            # without the bound the swing foot does not matter
            assert decision.report["sta_eps_t_s"] == 0.0
            assert decision.status == tick.decision.status
            assert decision.landing_time_s == tick.decision.landing_time_s
        checked += 1
    assert checked > 10
    assert extended > 5 or not swing_bound


def test_eps_t_uses_the_next_footstep_without_a_previous_target():
    cfg = setup_config("nao", True)
    adapter = StepTimingAdapter(cfg)
    tick = next(
        t for t in walk_ticks("nao", True) if not t.context.in_double_support and t.t_s > 0.5
    )
    swing = np.array([*tick.plan.positions_in_world[2] - [0.12, 0.0], 0.02])
    context = replace(
        tick.context, previous_target_in_world=None, swing_foot_position_in_world=swing
    )
    decision = adapter.adapt(tick.t_s, tick.plan, tick.state, context)
    assert decision.report["sta_eps_t_s"] == pytest.approx(0.12 / cfg.swing_velocity_max_mps)
    check_decision(cfg, replace(tick, context=context), tick.state, decision)


# --- the adapted timing against F on the re-timed plan and QP-MPC ----------------------------
def retimed_checks(cfg, ticks, rng, per_tick: int):
    """Adapted decisions with the margins of (x_u, y_u) in F of the re-timed plan.

    F by quadrature; also the discretization margin of that state and QP-MPC's verdict.
    """
    adapter = StepTimingAdapter(cfg)
    mpc = IsMpc(cfg)
    out = []
    for tick in ticks:
        for state in pushed_states(cfg, tick, rng, per_tick):
            decision = adapter.adapt(tick.t_s, tick.plan, state, tick.context)
            if decision.status != STATUS_ADAPTED:
                continue
            plan = retimed(
                tick.plan, cfg, tick.t_s, decision.landing_time_s, tick.context.in_double_support
            )
            oracle = feasibility_bounds_quadrature(cfg, tick.t_s, *plan_arrays(plan))
            left = margins_left(oracle, divergent(state, cfg.eta))
            first, kinks = discretization_margins(cfg, tick.t_s, plan, state[:, 2])
            solution = mpc.solve(tick.t_s, plan, state)
            out.append((tick, decision, left, first + kinks, solution.found))
    return out


def is_touchdown_tick(tick: StaTick) -> bool:
    """The tick the support foot lands on (t_k = t_s^0, in double support)."""
    return tick.context.in_double_support and abs(tick.t_s - tick.plan.landing_times_s[1]) < 1e-9


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_adapted_timing_keeps_qp_mpc_feasible(robot_name):
    # Prop. 1 on the re-timed plan: (x_u, y_u) stays inside F (numerical quadrature) by about
    # eps, and QP-MPC is feasible wherever that margin exceeds the discretization gap
    cfg = setup_config(robot_name, robot_name == "nao")
    rng = np.random.default_rng(29)
    ticks = [
        t for t in walk_ticks(robot_name, robot_name == "nao")[::4] if not is_touchdown_tick(t)
    ]
    results = retimed_checks(cfg, ticks, rng, 3)
    assert len(results) > 40
    eps = eps_of(cfg)
    gap_limited = 0
    for tick, _, left, discretization, found in results:
        where = f"t = {tick.t_s:.3f}, DS {tick.context.in_double_support}, {left}"
        # F_est is linearized around the candidate: the re-timed F keeps all but a sliver
        assert np.all(left >= eps - 1e-3), where
        if np.all(left > discretization + 1e-6):
            assert found, where
        else:
            gap_limited += 1
    if robot_name == "hrp4":
        # eps = 5 mm dwarfs HRP-4's gap (< 1 mm): QP-MPC always feasible after QP-STA
        assert gap_limited == 0
        assert all(found for *_, found in results)


def test_adapted_timing_at_the_touchdown_tick_keeps_qp_mpc_feasible():
    # the tick the support foot lands, with (x_u, y_u) pushed out of F_est: QP-STA shortens the
    # step and reports (x_u, y_u) inside F_est with eps = 5 mm margins, so QP-MPC must be feasible
    cfg = setup_config("hrp4", False)
    rng = np.random.default_rng(37)
    ticks = [t for t in walk_ticks("hrp4", False) if is_touchdown_tick(t)]
    assert len(ticks) >= 8
    results = retimed_checks(cfg, ticks, rng, 12)
    assert len(results) > 20
    failures = [
        f"t = {tick.t_s:.2f}: step shortened by "
        f"{tick.plan.next_landing_time_s - decision.landing_time_s:.3f} s, margins in F "
        f"of the re-timed plan {np.round(left * 1e3, 2).tolist()} mm, QP-MPC feasible "
        f"{found}"
        for tick, decision, left, _, found in results
        if not (found and np.all(left >= eps_of(cfg) - 1e-3))
    ]
    assert not failures, "\n".join(failures)


# --- (c) the fallback of Sect. V-C ------------------------------------------------------------
def toward_support(cfg, tick: StaTick, distance: float) -> np.ndarray:
    """The state with y_u moved beyond the support footstep, by `distance` toward its side."""
    eta = cfg.eta
    xu = divergent(tick.state, eta)
    support = tick.plan.positions_in_world[1]
    xu[1] = support[1] + int(tick.plan.sides[1]) * distance
    return with_divergent(tick.state, xu, eta)


@pytest.mark.parametrize("robot_name, swing_bound", SETUPS)
def test_step_early_when_single_support_cannot_recover(robot_name, swing_bound):
    cfg = setup_config(robot_name, swing_bound)
    adapter = StepTimingAdapter(cfg)
    distance = 3.0 * cfg.foot_separation_m
    sides = set()
    checked = 0
    for tick in walk_ticks(robot_name, swing_bound):
        if tick.context.in_double_support:
            continue
        state = toward_support(cfg, tick, distance)
        decision = adapter.adapt(tick.t_s, tick.plan, state, tick.context)
        dl_min, dl_max, eps_t = timing_limits(cfg, tick.t_s, tick.plan, tick.context)
        if dl_min > dl_max:
            assert decision.status == STATUS_TIMING
            continue
        assert decision.status == STATUS_STEP_EARLY, (tick.t_s, decision.status)
        check_decision(cfg, tick, state, decision)
        # the earliest landing the timing constraints allow
        earliest = max(
            tick.context.support_touchdown_time_s + cfg.step_duration_min_s, tick.t_s + eps_t
        )
        landing = (
            tick.plan.next_landing_time_s
            if decision.landing_time_s is None
            else decision.landing_time_s
        )
        assert landing == pytest.approx(earliest, abs=1e-9)
        if not swing_bound and tick.t_s >= earliest:
            assert landing == pytest.approx(tick.t_s, abs=1e-12)  # put the foot down now
        sides.add(int(tick.plan.sides[1]))
        checked += 1
    assert checked > 20 and sides == {LEFT, RIGHT}


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_least_violation_when_double_support_cannot_recover(robot_name):
    cfg = setup_config(robot_name, robot_name == "nao")
    adapter = StepTimingAdapter(cfg)
    distance = 3.0 * cfg.foot_separation_m
    checked = 0
    for tick in walk_ticks(robot_name, robot_name == "nao"):
        if not tick.context.in_double_support:
            continue
        state = toward_support(cfg, tick, distance)
        decision = adapter.adapt(tick.t_s, tick.plan, state, tick.context)
        assert decision.status == STATUS_LEAST_VIOLATION, (tick.t_s, decision.status)
        check_decision(cfg, tick, state, decision)
        # against the minimax LP on F_est with margins
        _, estimate = estimate_for(cfg, tick.t_s, tick.plan, tick.context)
        dl_min, dl_max, _ = timing_limits(cfg, tick.t_s, tick.plan, tick.context)
        xu = divergent(state, cfg.eta)
        ab, gb = np.asarray(estimate.alpha_bar), np.asarray(estimate.gamma_bar)
        eps = eps_of(cfg)
        # violations: lower bound ab dl + gb + eps - xu, upper bound xu - (ab dl + gb - eps)
        a = np.array([ab[0], -ab[1], ab[2], -ab[3]])
        b = np.array(
            [
                xu[0] - gb[0] - eps[0],
                gb[1] - eps[1] - xu[0],
                xu[1] - gb[2] - eps[2],
                gb[3] - eps[3] - xu[1],
            ]
        )
        problem = StaProblem(0.0, tuple(a), tuple(b), dl_min, dl_max)
        _, optimum = minimax_lp(problem)
        assert worst_violation(problem, decision.report["sta_delta_lambda"]) == pytest.approx(
            optimum, abs=1e-9
        )
        checked += 1
    assert checked > 20


# --- (d) closed loop: the push recovery of Sect. V-A ------------------------------------------
PAPER_PUSH = Push((97.5, -136.5), 2.7, 0.1)


@pytest.mark.slow
def test_push_recovery_of_sect_5a():
    cfg = load_robot("hrp4")
    without = simulate(
        cfg, 8.0, push=PAPER_PUSH, timing_adapter=StepTimingAdapter(cfg, enabled=False)
    )
    assert without.fell is True
    assert 2.7 <= without.failure_time_s < 3.5
    assert {r["sta_status"] for r in without.ticks} == {"disabled"}

    result = simulate(cfg, 8.0, push=PAPER_PUSH, timing_adapter=StepTimingAdapter(cfg))
    assert result.fell is False, (result.failure_reason, result.failure_time_s)
    assert len(result.ticks) == 800
    before = [r for r in result.ticks if r["t"] < PAPER_PUSH.start_s - 1e-9]
    assert {r["sta_status"] for r in before} == {STATUS_NOMINAL}
    # the current step was due at 3.0 s; STA shortens it by about 0.13 s
    at_push = next(r for r in result.ticks if r["t"] >= PAPER_PUSH.start_s - 1e-9)
    assert at_push["candidate_next_landing_s"] == pytest.approx(3.0, abs=1e-9)
    assert at_push["double_support"] is False
    landing = next(r["t"] for r in result.ticks if r["t"] > PAPER_PUSH.start_s and "landed" in r)
    assert 2.82 <= landing <= 2.90
    assert any(
        r["sta_status"] == STATUS_ADAPTED
        for r in result.ticks
        if PAPER_PUSH.start_s <= r["t"] <= PAPER_PUSH.end_s + 1e-9
    )


@pytest.mark.slow
@pytest.mark.parametrize("robot_name", ROBOTS)
def test_nominal_walks_with_sta_do_not_fall(robot_name):
    cfg = load_robot(robot_name)
    result = simulate(cfg, 20.0, timing_adapter=StepTimingAdapter(cfg))
    assert result.fell is False, (result.failure_reason, result.failure_time_s)
    assert len(result.ticks) == int(round(20.0 / cfg.sampling_time_s))
    statuses = {r["sta_status"] for r in result.ticks}
    assert statuses <= {STATUS_NOMINAL, STATUS_ADAPTED}
    # the step durations stay within the limits
    landings = [r["t"] for r in result.ticks if "landed" in r]
    durations = np.diff(landings)
    assert len(landings) > 30
    assert np.all(durations >= cfg.step_duration_min_s - cfg.sampling_time_s - 1e-9)
    assert np.all(durations <= cfg.step_duration_max_s + cfg.sampling_time_s + 1e-9)


# --- (e) Sect. V-C: landing at once and adapting the next step --------------------------------
V_B_X_PUSH = Push((250.0, 0.0), 3.2, 0.1)  # d_z = 0.01 m: lost by landing at once alone


def v_b_config(adapt_next_step: bool = True):
    cfg = load_robot("hrp4")
    return cfg.replace(footprint_x_m=0.01, footprint_y_m=0.01, sta_adapt_next_step=adapt_next_step)


NEXT_STEP_RUNS = {  # config, push: runs where the rule re-times the next step
    "hrp4 V-B": (lambda: v_b_config(), V_B_X_PUSH),
    "nao": (lambda: load_robot("nao"), Push((16.0, 0.0), 2.7, 0.1)),
}


@cache
def next_step_ticks(run: str) -> tuple:
    """The ticks of a run where the rule re-timed the next step."""
    config, push = NEXT_STEP_RUNS[run]
    ticks = capture_sta(config(), 4.5, push=push)
    return tuple(t for t in ticks if t.decision.following_step_s is not None)


def with_following_step(cfg, tick: StaTick, duration_s: float, double_support_s: float):
    """The tick's plan re-timed by its decision, the next step resized (through the schedule)."""
    schedule = schedule_of(cfg, tick.plan)
    landing = (
        tick.plan.next_landing_time_s
        if tick.decision.landing_time_s is None
        else tick.decision.landing_time_s
    )
    schedule.shift_next_landing(
        landing, tick.context.in_double_support, (duration_s, double_support_s)
    )
    return schedule.window(tick.t_s)


@pytest.mark.slow
def test_adapting_the_next_step_recovers_where_landing_at_once_cannot():
    # Sect. V-B's footprint, a 250 N forward push at the start of a single support: x needs an
    # early landing, y then leaves F unless the step after it is shorter
    alone = simulate(
        v_b_config(False),
        9.0,
        push=V_B_X_PUSH,
        timing_adapter=StepTimingAdapter(v_b_config(False)),
    )
    assert alone.fell is True and 3.2 < alone.failure_time_s < 3.4
    result = simulate(
        v_b_config(), 9.0, push=V_B_X_PUSH, timing_adapter=StepTimingAdapter(v_b_config())
    )
    assert result.fell is False, (result.failure_reason, result.failure_time_s)
    rule = [r for r in result.ticks if "sta_following_step_s" in r]
    assert rule and rule[0]["sta_status"] == STATUS_STEP_EARLY
    assert rule[0]["sta_following_step_recovers"] is True
    assert rule[0]["sta_following_step_s"][0] < 0.5 - 0.05  # a quicker next step
    # the plan the gait generator used holds the re-timed step
    tick = next(r for r in result.ticks if r["t"] == rule[0]["t"])
    duration, double_support = rule[0]["sta_following_step_s"]
    landings = [c[3] for c in tick["candidates"]]
    assert landings[1] - landings[0] == pytest.approx(duration, abs=1e-9)
    assert tick["candidates"][0][4] - landings[0] == pytest.approx(double_support, abs=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("run", NEXT_STEP_RUNS)
def test_adapted_next_step_against_quadrature_and_qp_mpc(run):
    cfg = NEXT_STEP_RUNS[run][0]()
    ticks = next_step_ticks(run)
    assert len(ticks) >= 2
    recovered = 0
    for tick in ticks:
        where = f"{cfg.robot_name} t = {tick.t_s:.2f} {tick.decision.status}"
        duration, double_support = tick.decision.following_step_s
        landing = tick.plan.landing_times_s
        share = cfg.double_support_duration_s / cfg.step_duration_s  # the gait's nu
        target = np.asarray(tick.context.previous_target_in_world)[:2]
        transfer = np.max(np.abs(target - tick.plan.positions_in_world[1]))
        assert tick.decision.status in (
            STATUS_STEP_EARLY,
            STATUS_LEAST_VIOLATION,
            STATUS_TIMING,
        ), where
        assert cfg.step_duration_min_s - 1e-9 <= duration <= cfg.step_duration_max_s + 1e-9
        # the double support is the gait's share, long enough for the ZMP at v_z_max, and the
        # single support lasts at least one tick
        assert double_support == pytest.approx(
            max(share * duration, transfer / cfg.zmp_velocity_max_mps), abs=1e-9
        )
        assert duration - double_support >= cfg.sampling_time_s - 1e-9
        if cfg.sta_swing_time_bound:
            travel = np.max(
                np.abs(tick.plan.positions_in_world[3] - tick.plan.positions_in_world[1])
            )
            assert duration - double_support >= travel / cfg.swing_velocity_max_mps - 1e-9
        if not tick.decision.report["sta_following_step_recovers"]:
            continue
        xu = divergent(tick.state, cfg.eta)
        # F by quadrature on the re-timed plan holds (x_u, y_u) with the margins...
        plan = with_following_step(cfg, tick, duration, double_support)
        left = margins_left(feasibility_bounds_quadrature(cfg, tick.t_s, *plan_arrays(plan)), xu)
        assert np.all(left >= eps_of(cfg) - 1e-9), (where, left)
        # ... so QP-MPC is feasible there (margins beyond its discretization gap) ...
        first, kinks = discretization_margins(cfg, tick.t_s, plan, tick.state[:, 2])
        if np.all(left > first + kinks + 1e-6):
            assert IsMpc(cfg).solve(tick.t_s, plan, tick.state).found, where
        # ... and no duration on the grid nearer the candidate's would do
        candidate = landing[3] - landing[2]
        for nearer in np.arange(cfg.step_duration_min_s, cfg.step_duration_max_s + 1e-9, 0.01):
            if abs(nearer - candidate) >= abs(duration - candidate) - 1e-9:
                continue
            ds = max(share * nearer, transfer / cfg.zmp_velocity_max_mps)
            if nearer - ds < cfg.sampling_time_s - 1e-9 or (
                cfg.sta_swing_time_bound
                and nearer - ds < travel / cfg.swing_velocity_max_mps - 1e-9
            ):
                continue
            other = with_following_step(cfg, tick, nearer, ds)
            bounds = feasibility_bounds_quadrature(cfg, tick.t_s, *plan_arrays(other))
            assert np.any(margins_left(bounds, xu) < eps_of(cfg) - 1e-9), (where, nearer)
        recovered += 1
    assert recovered >= 1


@settings(max_examples=300, deadline=None)
@given(st.integers(min_value=2, max_value=60), st.data())
def test_coarse_to_fine_search_matches_a_full_scan(size, data):
    # violations monotone between coarse values (piecewise linear with knots there): the
    # coarse-to-fine search returns what scanning every grid value returns
    grid = [0.2 + 0.01 * i for i in range(size)]
    target = grid[data.draw(st.integers(0, size - 1))]
    knots = sorted(
        {0, size - 1, grid.index(target), *range(0, size - 1, sta_module.FOLLOWING_STEP_COARSE)}
    )
    values = data.draw(st.lists(st.floats(-1.0, 1.0), min_size=len(knots), max_size=len(knots)))
    table = np.interp(range(size), knots, values)
    calls = []

    def violation(d):
        calls.append(d)
        return float(table[grid.index(d)])

    got, recovers = sta_module._nearest_feasible(grid, target, violation)
    feasible = [d for d in grid if table[grid.index(d)] <= 0.0]
    assert recovers == bool(feasible)
    if feasible:
        want = min(feasible, key=lambda d: (abs(d - target), d))
        assert abs(got - target) == pytest.approx(abs(want - target), abs=1e-12)
        assert table[grid.index(got)] <= 0.0
    else:
        assert table[grid.index(got)] == pytest.approx(table.min(), abs=1e-12)
    assert len(set(calls)) == len(calls)  # each value evaluated once

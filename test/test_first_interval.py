"""QP-MPC's first sampling interval and QP-STA's margin for it (sta_first_interval_margin).

F (Prop. 1) lets the extreme ZMP trajectory start at the edge of the ZMP region at t_k; QP-MPC
starts from the state's ZMP and moves it linearly to t_{k+1}. feasibility.first_interval_shrink
says how much of F the QP loses there. The oracles: scipy's quadrature of the lost weight,
QP-MPC's exact feasible interval (two linear programs on its own constraint rows, as in
test_core_feasibility), and a push on the NAO LIP that only the margin lets STA absorb.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from factories import discretization_margins, robot_config
from scipy.integrate import quad
from test_core_feasibility import prop1_configs, qp_interval, random_cases, realistic_cases

from ismpc_ros.core.feasibility import feasibility_coefficients, first_interval_shrink
from ismpc_ros.core.footsteps import make_plan
from ismpc_ros.core.ismpc import IsMpc
from ismpc_ros.core.simulation import Push, simulate
from ismpc_ros.core.sta import StepTimingAdapter
from ismpc_ros.core.timing import TimingContext


def state_of(center: np.ndarray, zmp: np.ndarray, xu: np.ndarray, eta: float) -> np.ndarray:
    """LIP state (2, 3): CoM at `center`, the ZMP at `zmp`, x_c + xdot_c / eta = xu."""
    state = np.zeros((2, 3))
    state[:, 0] = center
    state[:, 2] = zmp
    state[:, 1] = eta * (np.asarray(xu, dtype=float) - center)
    return state


@pytest.mark.parametrize("robot", ["nao", "hrp4"])
def test_the_lost_weight_is_the_quadrature(robot):
    cfg = robot_config(robot)
    eta, delta = cfg.eta, cfg.sampling_time_s
    expected, _ = quad(lambda tau: eta * math.exp(-eta * tau) * (1.0 - tau / delta), 0.0, delta)
    t, plan = realistic_cases(robot, 1)[0]
    center = plan.sliding_region_center(t)
    half = 0.5 * np.array([cfg.footprint_x_m, cfg.footprint_y_m])
    # the ZMP on the lower corner: nothing lost toward it, the whole width toward the other
    shrink = first_interval_shrink(t, plan, cfg, center - half)
    assert shrink[0] == pytest.approx(0.0, abs=1e-15)
    assert shrink[2] == pytest.approx(0.0, abs=1e-15)
    assert shrink[1] == pytest.approx(expected * cfg.footprint_x_m, rel=1e-12)
    assert shrink[3] == pytest.approx(expected * cfg.footprint_y_m, rel=1e-12)
    # NAO's 50 ms sampling loses more than its 5 mm margin; HRP-4's 10 ms under 1.5 mm
    worst = expected * max(cfg.footprint_x_m, cfg.footprint_y_m)
    assert (worst > cfg.feasibility_margin_x_m) is (robot == "nao")
    assert worst < (7.2e-3 if robot == "nao" else 1.5e-3)


@pytest.mark.parametrize("setup", ["nao", "hrp4"])
def test_the_shrink_is_what_the_qp_loses(setup):
    """QP-MPC's exact interval is F shrunk by the formula, up to the kinks' second-order term."""
    cfg = prop1_configs()[setup]
    eta = cfg.eta
    mpc = IsMpc(cfg)
    rng = np.random.default_rng(17)
    half = 0.5 * np.array([cfg.footprint_x_m, cfg.footprint_y_m])
    cases = random_cases(setup, 16, seed=23, config=cfg) + realistic_cases(setup, 10)
    largest = 0.0
    for t, plan in cases:
        bounds = feasibility_coefficients(t, plan, cfg).bounds()
        center = plan.sliding_region_center(t)
        zmp = center + rng.uniform(-1.0, 1.0, 2) * half
        shrink = np.array(first_interval_shrink(t, plan, cfg, zmp))
        largest = max(largest, float(shrink.max()))
        _, kinks = discretization_margins(cfg, t, plan, zmp)
        middle = np.array([bounds[0] + bounds[1], bounds[2] + bounds[3]]) / 2.0
        for axis in range(2):
            lp_min, lp_max = qp_interval(mpc, t, plan, state_of(center, zmp, middle, eta), axis)
            lost = np.array([lp_min - bounds[2 * axis], bounds[2 * axis + 1] - lp_max])
            rows = slice(2 * axis, 2 * axis + 2)
            assert np.all(np.abs(lost - shrink[rows]) <= kinks[rows] + 1e-7), (
                setup,
                t,
                axis,
                (lost * 1e3).round(3).tolist(),
                (shrink[rows] * 1e3).round(3).tolist(),
            )
    assert largest > (4e-3 if setup == "nao" else 4e-4)  # the cases reach the edges


def test_the_shrink_is_read_in_the_frame_of_a_turned_plan():
    """A straight plan turned as a whole: F's frame turns with it, the shrink does not change."""
    cfg = robot_config("nao")
    t, plan = realistic_cases("nao", 7)[3]
    theta = 0.6
    c, s = math.cos(theta), math.sin(theta)
    rotation = np.array([[c, -s], [s, c]])
    turned = make_plan(
        plan.positions_in_world @ rotation.T,
        plan.sides,
        plan.landing_times_s,
        plan.ds_end_times_s,
        np.full(len(plan.sides), theta),
    )
    zmp = plan.sliding_region_center(t) + np.array([0.011, -0.007])
    straight = first_interval_shrink(t, plan, cfg, zmp)
    assert first_interval_shrink(t, turned, cfg, rotation @ zmp) == pytest.approx(
        straight, abs=1e-12
    )


def test_qp_sta_rows_move_by_the_shrink_and_only_when_asked():
    cfg = robot_config("nao")
    assert cfg.sta_first_interval_margin  # NAO's parameters ask for it
    t, plan = realistic_cases("nao", 9)[4]
    center = plan.sliding_region_center(t)
    zmp = center + np.array([-0.02, 0.015])
    state = state_of(center, zmp, center, cfg.eta)
    context = TimingContext(
        support_touchdown_time_s=float(plan.landing_times_s[1]),
        swing_foot_position_in_world=np.array([*plan.positions_in_world[0], 0.0]),
        previous_target_in_world=None,
        in_double_support=plan.is_double_support(t),
    )
    with_margin, _, _ = StepTimingAdapter(cfg).problem(t, plan, state, context)
    paper = cfg.replace(sta_first_interval_margin=False)
    without, _, _ = StepTimingAdapter(paper).problem(t, plan, state, context)
    shrink = np.array(first_interval_shrink(t, plan, cfg, zmp))
    eps = np.repeat([cfg.feasibility_margin_x_m, cfg.feasibility_margin_y_m], 2)
    assert with_margin.a == without.a
    # each row keeps the larger of eps and the shrink from F_est's bound
    moved = np.array(without.b) - np.array(with_margin.b)
    assert np.allclose(moved, np.maximum(eps, shrink) - eps, atol=1e-15)
    assert np.any(shrink > eps)  # this ZMP, 2 cm behind the center, costs more than eps
    assert StepTimingAdapter(paper).margins(t, plan, zmp) == tuple(eps)
    assert StepTimingAdapter(cfg).margins(t, plan, zmp) == tuple(np.maximum(eps, shrink))


@pytest.mark.parametrize("push_s", [2.80, 3.35])
def test_nao_lip_push_that_needs_the_margin(push_s):
    """1.2 N s forward over 0.04 s (single support): STA absorbs it only with the margin.

    Without the margin QP-STA takes a timing that F_est holds but QP-MPC, its ZMP starting
    behind the edge of the foot, cannot: IS-MPC is x-infeasible at the next tick.
    """
    cfg = robot_config("nao")
    push = Push((30.0, 0.0), push_s, 0.04)
    paper = cfg.replace(sta_first_interval_margin=False)
    without_sta = simulate(cfg, 6.0, (0.1, 0.0), push)
    paper_sta = simulate(paper, 6.0, (0.1, 0.0), push, StepTimingAdapter(paper))
    with_margin = simulate(cfg, 6.0, (0.1, 0.0), push, StepTimingAdapter(cfg))
    assert without_sta.fell and "x: infeasible" in without_sta.failure_reason
    assert paper_sta.fell and "x: infeasible" in paper_sta.failure_reason
    assert not with_margin.fell, with_margin.failure_reason
    shifts = [
        tick["adapted_next_landing_s"] - tick["candidate_next_landing_s"]
        for tick in with_margin.ticks
    ]
    assert min(shifts) < -0.05  # the step after the push is shortened

"""The coupled QP of a turning walk, built fast and started from the shifted active set.

IsMpc.build_coupled writes the coupled QP through block views and per-plan data; solve_coupled
starts DAQP from the previous tick's active rows moved with the horizon. Neither may change
what is solved: the oracles here are the coupled QP written out again from its definition
(doc/turning.md, section 2), one sample and one footstep at a time with plain Python, and that
QP solved by another solver (quadprog through qpsolvers) and by DAQP from scratch. Costs are
printed by `python -m ismpc_ros bench`, never asserted here.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
from factories import ROBOTS, robot_config

from ismpc_ros.core.footsteps import FootstepPlan
from ismpc_ros.core.gait import turn_in_place_footsteps, twist_footsteps
from ismpc_ros.core.ismpc import IsMpc, common_yaw
from ismpc_ros.core.qp_backends import (
    INFINITE_BOUND,
    WORKING_SET_INACTIVE,
    WORKING_SET_LOWER,
    WORKING_SET_UPPER,
    DaqpBackend,
    make_backend,
)
from ismpc_ros.core.simulation import ClosedLoop

#: (velocity (vx, vy) [m/s], yaw rate [rad/s]) of the walks, or a finite 90-degree turn
WALKS = {
    "circle": ((0.1, 0.0), 0.1),
    "tight circle": ((0.1, 0.0), 0.3),
    "in place": ((0.0, 0.0), 0.6),
    "quarter turn": None,
}


@cache
def walk_ticks(robot: str, walk: str, seconds: float = 4.0) -> tuple:
    """(t, plan, state) of every tick of a closed-loop walk."""
    cfg = robot_config(robot)
    command = WALKS[walk]
    if command is None:
        loop = ClosedLoop(cfg, footstep_plan=turn_in_place_footsteps(cfg, math.pi / 2))
    else:
        loop = ClosedLoop(cfg, command[0], yaw_rate_rad_s=command[1])
    out = []
    for _ in range(int(round(seconds / cfg.sampling_time_s))):
        t, state = loop.time_s, loop.state.copy()
        record = loop.step()
        assert "fell" not in record, record["fell"]
        out.append((t, loop.schedule.window(t), state))
    return tuple(out)


def reference_problem(mpc: IsMpc, t: float, plan: FootstepPlan, state: np.ndarray):
    """The coupled QP at t, written out from doc/turning.md without IsMpc's caches.

    Returns (hessian diagonal, f, A, lower, upper): variables per axis, x then y, its ZMP
    velocities (C) and footsteps (cap, relative to footstep 0); rows: the stability
    equalities x, y, the ZMP rows along the region's first axis, along its second, the
    kinematic rows along the previous footstep's x axis, along its y axis.
    """
    cfg = mpc.config
    c, cap, delta = cfg.horizon_steps, mpc.max_footsteps, cfg.sampling_time_s
    n, m = 2 * c + 2 * cap, 2 + 2 * c + 2 * cap
    columns = c + cap  # per axis: velocity i at axis * columns + i, then footstep j

    def velocity(axis: int, i: int) -> int:
        return axis * columns + i

    def footstep(axis: int, j: int) -> int:
        return axis * columns + c + j

    pos = plan.positions_in_world.tolist()
    yaws = plan.yaws_rad.tolist()
    landing = plan.landing_times_s.tolist()
    ds_end = plan.ds_end_times_s.tolist()
    rows = len(pos)  # footstep rows: -1, 0 (realized), 1.. (candidates)
    o = (float(state[0, 2]), float(state[1, 2]))
    origin = pos[1]  # footsteps relative to footstep 0
    horizon_end = t + c * delta
    # footstep row r >= 2 is variable r - 2; those landing inside the horizon are constrained
    inside = [r for r in range(2, rows) if landing[r] < horizon_end - 1e-12]
    f_in = min(len(inside), cap)
    a = np.zeros((m, n))
    lower = np.zeros(m)
    upper = np.zeros(m)

    # stability: x_u - o - (tail - o e^{-eta T_c}) = b' Xdot
    eta = cfg.eta
    tail = mpc.anticipative_tail(t, plan)
    decay = math.exp(-eta * c * delta)
    for axis in range(2):
        a[axis, velocity(axis, 0) : velocity(axis, c)] = mpc.stability_row
        value = (float(state[axis, 0]) + float(state[axis, 1]) / eta - o[axis] - tail[axis]) + o[
            axis
        ] * decay
        lower[axis] = upper[axis] = value

    # ZMP rows: z_k - c_k = M_k u, u in the footprint box, M = (1 - s) R_a + s R_b
    half = (cfg.footprint_x_m / 2, cfg.footprint_y_m / 2)
    for k in range(c):
        tk = t + (k + 1) * delta
        ramp = max(i for i in range(1, rows) if landing[i] <= tk + 1e-12)
        width = max(ds_end[ramp] - landing[ramp], 1e-12)
        s = min(max((tk - landing[ramp]) / width, 0.0), 1.0)
        weights = {ramp - 1: 1.0 - s, ramp: s}
        mc = (1 - s) * math.cos(yaws[ramp - 1]) + s * math.cos(yaws[ramp])
        ms = (1 - s) * math.sin(yaws[ramp - 1]) + s * math.sin(yaws[ramp])
        scale2 = mc * mc + ms * ms
        for axis, (qx, qy) in enumerate(((mc, ms), (-ms, mc))):
            row = 2 + axis * c + k
            for i in range(k + 1):
                a[row, velocity(0, i)] = qx * delta
                a[row, velocity(1, i)] = qy * delta
            # M^T (o + L Xdot - c_k) with c_k = sum_r w_r p_r, p_r = origin + x'_r if variable
            const_x = o[0]
            const_y = o[1]
            for r, w in weights.items():
                if r >= 2:
                    a[row, footstep(0, r - 2)] -= qx * w
                    a[row, footstep(1, r - 2)] -= qy * w
                    const_x -= w * origin[0]
                    const_y -= w * origin[1]
                else:
                    const_x -= w * pos[r][0]
                    const_y -= w * pos[r][1]
            center = -(qx * const_x + qy * const_y)
            lower[row] = center - scale2 * half[axis]
            upper[row] = center + scale2 * half[axis]

    # kinematic rows: R(theta_{r-1})^T (p_r - p_{r-1}) in its box (standing footstep: fixed)
    kin = 2 + 2 * c
    ell = cfg.foot_separation_m
    box = (cfg.admissible_x_m / 2, cfg.admissible_y_m / 2)
    standing = plan.num_steps + 2 if plan.num_steps < rows - 2 else None  # its row
    for j in range(cap):
        r = j + 2
        # (the rows of footsteps beyond the horizon, or beyond the plan, are free)
        cp, sp = math.cos(yaws[min(r - 1, rows - 1)]), math.sin(yaws[min(r - 1, rows - 1)])
        for axis, (qx, qy) in enumerate(((cp, sp), (-sp, cp))):
            row = kin + axis * cap + j
            a[row, footstep(0, j)] = qx
            a[row, footstep(1, j)] = qy
            if j:
                a[row, footstep(0, j - 1)] = -qx
                a[row, footstep(1, j - 1)] = -qy
            if j >= f_in:
                lower[row], upper[row] = -INFINITE_BOUND, INFINITE_BOUND
            elif r == standing:
                d = (pos[r][0] - pos[r - 1][0], pos[r][1] - pos[r - 1][1])
                lower[row] = upper[row] = qx * d[0] + qy * d[1]
            else:
                nominal = plan.sides[r] * ell if axis else 0.0
                lower[row] = nominal - box[axis]
                upper[row] = nominal + box[axis]

    # cost ||Xdot||^2 + mu ||X_f - X_f_hat||^2 (targets beyond the plan: its last footstep)
    mu = cfg.footstep_weight
    hessian = np.array(([2.0] * c + [2.0 * mu] * cap) * 2)
    f = np.zeros(n)
    for j in range(cap):
        target = pos[min(j + 2, rows - 1)]
        f[footstep(0, j)] = -2.0 * mu * (target[0] - origin[0])
        f[footstep(1, j)] = -2.0 * mu * (target[1] - origin[1])
    return hessian, f, a, lower, upper


def stacked(solution, c: int) -> np.ndarray:
    """The coupled QP's variables (per axis, x then y: ZMP velocities, footsteps)."""
    sx, sy = solution._solutions
    return np.concatenate([sx, sy])


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("walk", sorted(WALKS))
def test_the_coupled_qp_built_is_the_one_written_out_from_its_definition(robot, walk):
    mpc = IsMpc(robot_config(robot))
    coupled = 0
    stride = 4 if robot == "hrp4" else 1  # HRP-4's written-out QP (C = 100) is the costly part
    for t, plan, state in walk_ticks(robot, walk)[::stride]:
        problem, f_in = mpc.build_coupled(t, plan, state)
        hessian, f, a, lower, upper = reference_problem(mpc, t, plan, state)
        np.testing.assert_allclose(problem.a, a, rtol=0, atol=1e-12)
        np.testing.assert_allclose(problem.lower, lower, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(problem.upper, upper, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(problem.f, f, rtol=0, atol=1e-12)
        coupled += common_yaw(plan) is None
    assert coupled > 20  # turning windows were met, not only straight or one-yaw ones


@pytest.mark.parametrize("robot", ROBOTS)
def test_plans_that_take_turns_in_one_gait_generator_keep_their_own_kinematic_rows(robot):
    # the kinematic block of A belongs to a plan: two walks solved alternately by one IsMpc
    mpc = IsMpc(robot_config(robot))
    first, second = walk_ticks(robot, "circle"), walk_ticks(robot, "in place")
    for (t1, p1, s1), (t2, p2, s2) in list(zip(first, second))[::4]:
        for t, plan, state in ((t1, p1, s1), (t2, p2, s2)):
            problem, _ = mpc.build_coupled(t, plan, state)
            _, _, a, _, _ = reference_problem(mpc, t, plan, state)
            np.testing.assert_allclose(problem.a, a, rtol=0, atol=1e-12)


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("walk", sorted(WALKS))
def test_the_warm_started_coupled_solution_is_the_qp_solved_by_other_solvers(robot, walk):
    cfg = robot_config(robot)
    c = cfg.horizon_steps
    mpc = IsMpc(cfg)
    m = 2 + 2 * c + 2 * mpc.max_footsteps
    checked = 0
    for i, (t, plan, state) in enumerate(walk_ticks(robot, walk)):
        solution = mpc.solve_coupled(t, plan, state)  # every tick: the guess follows the walk
        assert solution.found, solution.status
        if i % (15 if robot == "hrp4" else 5):
            continue
        hessian, f, a, lower, upper = reference_problem(mpc, t, plan, state)
        cold = make_backend("daqp", hessian, m, num_equalities=2, warm_start=False)
        other = make_backend("quadprog", hessian, m, num_equalities=2)
        by_cold, by_other = cold.solve(f, a, lower, upper), other.solve(f, a, lower, upper)
        assert by_cold.found and by_other.found
        x = stacked(solution, c)
        np.testing.assert_allclose(x, by_cold.x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(x, by_other.x, rtol=0, atol=1e-7)
        checked += 1
    assert checked >= 10


@pytest.mark.parametrize("robot", ROBOTS)
def test_the_shifted_working_set_saves_iterations_and_nothing_else(robot):
    # the same walk solved with the guess and with DAQP's own warm start (the rows active at
    # the previous solution, unshifted): equal solutions, fewer iterations with the guess
    cfg = robot_config(robot)
    c = cfg.horizon_steps
    guessed, unguessed = IsMpc(cfg), IsMpc(cfg)
    with_guess = without = 0
    for t, plan, state in walk_ticks(robot, "circle"):
        a = guessed.solve_coupled(t, plan, state)
        with_guess += guessed._coupled.backend.iterations
        problem, _ = unguessed.build_coupled(t, plan, state)
        backend = unguessed._coupled.backend
        result = backend.solve(problem.f, problem.a, problem.lower, problem.upper)
        without += backend.iterations
        assert a.found and result.found
        np.testing.assert_allclose(stacked(a, c), result.x, rtol=0, atol=1e-9)
    assert with_guess < 0.7 * without, (with_guess, without)


def small_qp() -> tuple[np.ndarray, ...]:
    """Hessian diagonal, f, A, lower, upper of a QP whose solution is known (row 0 an equality).

    min (x0 - 2)^2 + (x1 + 3)^2 + x2^2 s.t. x0 + x1 + x2 = 0, x0 <= 1, x1 >= -1, |x2| <= 5:
    x = (1, -1, 0).
    """
    h = np.array([2.0, 2.0, 2.0])
    f = np.array([-4.0, 6.0, 0.0])
    a = np.array([[1.0, 1.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    lower = np.array([0.0, -INFINITE_BOUND, -1.0, -5.0])
    upper = np.array([0.0, 1.0, INFINITE_BOUND, 5.0])
    return h, f, a, lower, upper


def test_daqp_reports_and_takes_working_sets():
    h, f, a, lower, upper = small_qp()
    backend = DaqpBackend(h, 4, num_equalities=1)
    reference = backend.solve(f, a, lower, upper)
    np.testing.assert_allclose(reference.x, [1.0, -1.0, 0.0], atol=1e-12)
    codes = backend.working_set()
    assert codes.dtype == np.int32
    assert codes[1:].tolist() == [WORKING_SET_UPPER, WORKING_SET_LOWER, WORKING_SET_INACTIVE]
    # any guess, good or bad, gives the same solution
    for guess in ([0, 0, 0, 0], [0, 1, 3, 1], [0, 3, 1, 3], codes.tolist()):
        fresh = DaqpBackend(h, 4, num_equalities=1)
        for backend_ in (fresh, backend):
            result = backend_.solve(f, a, lower, upper, working_set=np.array(guess, np.int32))
            assert result.found
            np.testing.assert_allclose(result.x, reference.x, atol=1e-12)
    other = make_backend("quadprog", h, 4)
    assert other.working_set() is None
    np.testing.assert_allclose(
        other.solve(f, a, lower, upper, working_set=codes).x, reference.x, atol=1e-9
    )


def solved_ticks(robot: str, command, seconds: float = 3.0) -> list:
    """(t, plan, state) exactly as a closed loop's IS-MPC was given them (plan objects kept)."""
    cfg = robot_config(robot)
    return recorded_ticks(ClosedLoop(cfg, command[0], yaw_rate_rad_s=command[1]), seconds)


def recorded_ticks(loop: ClosedLoop, seconds: float) -> list:
    """(t, plan, state) as this closed loop's IS-MPC is given them, over `seconds` of walk."""
    given = []
    solve = loop.mpc.solve

    def record(t, plan, state):
        given.append((t, plan, np.array(state)))
        return solve(t, plan, state)

    loop.mpc.solve = record
    for _ in range(int(round(seconds / loop.config.sampling_time_s))):
        assert "fell" not in loop.step()
    return given


def with_common_yaw(ticks: list, yaw: float) -> list:
    """A straight walk's ticks turned by `yaw`: every footstep of every plan at that yaw."""
    c, s = math.cos(yaw), math.sin(yaw)
    rotation = np.array([[c, -s], [s, c]])
    turned: dict[int, FootstepPlan] = {}
    out = []
    for t, plan, state in ticks:
        if id(plan) not in turned:
            turned[id(plan)] = FootstepPlan(
                plan.positions_in_world @ rotation.T,
                plan.sides,
                plan.landing_times_s,
                plan.ds_end_times_s,
                np.full(len(plan.sides), yaw),
            )
        out.append((t, turned[id(plan)], rotation @ state))
    return out


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("walk", ["forward", "circle", "in place", "common yaw"])
def test_a_prepared_plan_leaves_its_ticks_no_per_plan_work_and_the_same_solutions(
    robot, walk, monkeypatch
):
    # IsMpc.prepare (the gait generator node's, on the candidate timing) builds what a plan's
    # first tick paid for: with it, no tick builds a plan cache, turning data, a tail sum or
    # kinematic bounds, and every solution is the unprepared one to the bit
    from ismpc_ros.core import ismpc

    cfg = robot_config(robot)
    if walk == "forward" or walk == "common yaw":
        ticks = solved_ticks(robot, ((0.1, 0.0), 0.0))
        if walk == "common yaw":
            ticks = with_common_yaw(ticks, 0.7)
    else:
        ticks = solved_ticks(robot, WALKS[walk])
    plain, prepared = IsMpc(cfg), IsMpc(cfg)
    in_tick = [False]
    built: list[str] = []

    def counted(cls, name):
        original = getattr(cls, name)

        def wrapper(self, *args):
            if in_tick[0]:
                memo = {"tail_suffix": "_suffix", "kinematic_bounds": "_kin_by_f_in"}.get(name)
                if memo is None or args[0] not in getattr(self, memo):
                    built.append(name)
            return original(self, *args)

        monkeypatch.setattr(cls, name, wrapper)

    counted(ismpc._PlanCache, "__init__")
    counted(ismpc._TurningData, "__init__")
    counted(ismpc._PlanCache, "tail_suffix")
    counted(ismpc._TurningData, "kinematic_bounds")
    plans = set()
    for t, plan, state in ticks:
        expected = plain.solve(t, plan, state)
        prepared.prepare(plan)
        in_tick[0] = True
        got = prepared.solve(t, plan, state)
        in_tick[0] = False
        assert expected.found and got.found
        assert np.array_equal(got.zmp_velocities_mps, expected.zmp_velocities_mps)
        assert np.array_equal(got.footsteps_in_world, expected.footsteps_in_world)
        plans.add(id(plan))
    assert built == []
    assert len(plans) >= 5  # landings, each a new plan to prepare
    coupled = plain._coupled is not None
    assert coupled == (walk in ("circle", "in place"))


def quarter_turn_ticks(robot: str) -> list:
    """(t, plan, state) as the closed loop's IS-MPC got them, turning 90 degrees in place."""
    cfg = robot_config(robot)
    loop = ClosedLoop(cfg, footstep_plan=turn_in_place_footsteps(cfg, math.pi / 2))
    return recorded_ticks(loop, 4.0)


def prepared_walk_ticks(robot: str, walk: str) -> list:
    """The ticks of a walk as the closed loop's IS-MPC got them (plan objects kept)."""
    if walk == "quarter turn":
        return quarter_turn_ticks(robot)
    if walk in ("forward", "common yaw"):
        ticks = solved_ticks(robot, ((0.1, 0.0), 0.0))
        return with_common_yaw(ticks, 0.7) if walk == "common yaw" else ticks
    return solved_ticks(robot, WALKS[walk])


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("walk", ["forward", "common yaw", "circle", "in place", "quarter turn"])
def test_a_prepared_tick_is_the_unprepared_tick_to_the_bit(robot, walk):
    # prepare(plan, t) builds the tick's QP matrices and costs (and the coupled QP's guess) and
    # hands them to DAQP before the state comes; the tick then writes the bounds and DAQP
    # finishes. Oracle: the same ticks through an IsMpc that prepares nothing (itself checked
    # against the QP written out and against quadprog above, and the per-axis path against the
    # paper's figures): every solution equal to the bit, and every tick took the prepared path,
    # per-axis, one-yaw and coupled alike, but the first of each path
    cfg = robot_config(robot)
    ticks = prepared_walk_ticks(robot, walk)
    plain, prepared = IsMpc(cfg), IsMpc(cfg)
    taken = 0
    kinds = set()
    for t, plan, state in ticks:
        expected = plain.solve(t, plan, state)
        prepared.prepare(plan, t)
        got = prepared.solve(t, plan, state)
        assert expected.found and got.found
        assert not expected.prepared
        assert np.array_equal(got.zmp_velocities_mps, expected.zmp_velocities_mps)
        assert np.array_equal(got.footsteps_in_world, expected.footsteps_in_world)
        taken += got.prepared
        kinds.add(common_yaw(plan) is None)
    # the first tick of each QP path (per-axis, coupled) has no DAQP workspace to update yet
    assert taken == len(ticks) - len(kinds)
    assert (True in kinds) == (walk in ("circle", "in place", "quarter turn"))


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("walk", ["forward", "circle"])
def test_a_prepared_tick_not_met_is_dropped_and_the_tick_solved_in_full(robot, walk):
    # what a prepared tick does not match (another time, another plan object, a prepare or a
    # solve in between) is built and solved in full, and the solver's workspace, updated by
    # the unused preparation, still gives the unprepared solution to the bit
    cfg = robot_config(robot)
    ticks = prepared_walk_ticks(robot, walk)
    plain, prepared = IsMpc(cfg), IsMpc(cfg)
    delta = cfg.sampling_time_s
    paths = []
    for k, (t, plan, state) in enumerate(ticks):
        case = k % 5
        if case == 1:
            prepared.prepare(plan, t + delta)  # the next tick's time
        elif case == 2:
            copy = FootstepPlan(
                plan.positions_in_world,
                plan.sides,
                plan.landing_times_s,
                plan.ds_end_times_s,
                plan.yaws_in_world_rad,
            )
            prepared.prepare(copy, t)  # an equal plan, another object
        elif case == 3:
            prepared.prepare(plan, t)
            prepared.prepare(plan)  # a later prepare drops the prepared tick
        elif case == 4:
            prepared.prepare(plan, t)
            # a solve in between (the walk's first tick again, given to both IsMpcs alike)
            first_t, first_plan, first_state = ticks[0]
            prepared.solve(first_t, first_plan, first_state)
            plain.solve(first_t, first_plan, first_state)
        else:
            prepared.prepare(plan, t)
        expected = plain.solve(t, plan, state)
        got = prepared.solve(t, plan, state)
        assert expected.found and got.found
        assert np.array_equal(got.zmp_velocities_mps, expected.zmp_velocities_mps), (k, case)
        paths.append((case, got.prepared))
    assert {prepared_ for case, prepared_ in paths if case in (1, 2, 3, 4)} == {False}
    assert sum(prepared_ for case, prepared_ in paths if case == 0) >= len(ticks) // 5 - 1


def test_daqp_solves_a_prepared_problem_as_the_whole_one():
    # the same QP through solve and through prepare + solve_prepared: the same bits; nothing
    # to prepare before DAQP has a workspace, nor for backends without one
    h, f, a, lower, upper = small_qp()
    whole, split = DaqpBackend(h, 4, num_equalities=1), DaqpBackend(h, 4, num_equalities=1)
    assert not split.prepare(f, a)  # no workspace yet
    with pytest.raises(RuntimeError):
        split.solve_prepared(lower, upper)
    rng = np.random.default_rng(3)
    for k in range(40):
        f_k = f + rng.normal(0.0, 2.0, 3)
        a_k = a.copy()
        a_k[1:, :] += np.diag(rng.uniform(-0.5, 0.5, 3))
        a_k[0, :] = 1.0  # the equality row
        shift = rng.normal(0.0, 1.0)
        lower_k, upper_k = lower.copy(), upper.copy()
        lower_k[0] = upper_k[0] = shift
        guess = None if k % 3 == 0 else rng.choice([0, 1, 3], 4).astype(np.int32)
        expected = whole.solve(f_k, a_k, lower_k, upper_k, working_set=guess)
        if k == 0:
            got = split.solve(f_k, a_k, lower_k, upper_k, working_set=guess)
        else:
            assert split.prepare(f_k, a_k, working_set=guess)
            got = split.solve_prepared(lower_k, upper_k)
        assert expected.found and got.found
        assert np.array_equal(got.x, expected.x), k
        assert split.iterations == whole.iterations
    other = make_backend("quadprog", h, 4)
    assert not other.prepare(f, a)


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("walk", ["quarter turn", "finite straight"])
def test_the_next_tick_prepared_before_this_one_is_solved_changes_nothing(robot, walk):
    # a late STA: the candidate timing of t_{k+1} comes (and is prepared) before the adapted
    # timing of t_k. The tick of t_k is then built in full on a DAQP workspace that took the
    # next tick's matrix and, on these finite plans, its kinematic rows, equal bounds among
    # them (a standing footstep entering the horizon): the same bits as without it
    cfg = robot_config(robot)
    if walk == "quarter turn":
        ticks = quarter_turn_ticks(robot)
    else:
        loop = ClosedLoop(cfg, footstep_plan=twist_footsteps(cfg, (0.1, 0.0), 0.0, 6))
        ticks = recorded_ticks(loop, 6.0)
    plain, late = IsMpc(cfg), IsMpc(cfg)
    for k, (t, plan, state) in enumerate(ticks):
        expected = plain.solve(t, plan, state)
        if k + 1 < len(ticks):
            late.prepare(ticks[k + 1][1], ticks[k + 1][0])
        got = late.solve(t, plan, state)
        assert expected.found and got.found and not got.prepared
        assert np.array_equal(got.zmp_velocities_mps, expected.zmp_velocities_mps), k
        assert np.array_equal(got.footsteps_in_world, expected.footsteps_in_world), k

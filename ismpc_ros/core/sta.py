"""QP-STA: feasibility-driven adaptation of the current step's duration (Sect. IV-C).

Before each IS-MPC iteration, the time-to-step Delta lambda = exp(-eta (t_s^1 - t_k)) is chosen
as close as possible to the candidate's while keeping (x_u, y_u) inside the conservative
feasibility region F_est (with margins eps_x, eps_y), within the timing limits T_s_min, T_s_max,
and leaving enough time to finish the current phase (eps_t). QP-STA has one variable: every
constraint is a half-line, so it is solved exactly by intersecting them and projecting.

When no Delta lambda satisfies every constraint, the rule of Sect. V-C acts in single support
(put the swing foot down as soon as allowed and let the next step recover); in double support
the Delta lambda with the least constraint violation is taken. Each tick reports which rule
acted.

Any finite plan and state give a finite decision: a plan or state so far out that the bounds of
F overflow keeps the candidate timing with status StaStatus.OUT_OF_RANGE; a non-finite state or
time raises StateError. A finite plan's standing footstep is no step: it is not timed.

With ``sta_first_interval_margin`` (NAO's parameters) each margin is the larger of eps and what
QP-MPC cannot reach of F over its first sampling interval (feasibility.first_interval_shrink):
at delta = 0.05 s that loss reaches 7 mm, more than NAO's eps of 5 mm, and a timing F_est
admits could leave QP-MPC infeasible.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .config import RobotConfig
from .errors import PlanError, StateError
from .feasibility import (
    LinearBounds,
    feasibility_coefficients,
    first_interval_shrink,
    linearized_bounds,
)
from .footsteps import FootstepPlan
from .lip import divergent_component
from .timing import StaStatus, TimingContext, TimingDecision

# the statuses under their former names, for the modules that import them (see StaStatus)
STATUS_NOMINAL = StaStatus.NOMINAL
STATUS_ADAPTED = StaStatus.ADAPTED
STATUS_STEP_EARLY = StaStatus.STEP_EARLY
STATUS_LEAST_VIOLATION = StaStatus.LEAST_VIOLATION
STATUS_TIMING = StaStatus.TIMING
STATUS_DISABLED = StaStatus.DISABLED
STATUS_NO_STEP = StaStatus.NO_STEP
STATUS_STANDING = StaStatus.STANDING
STATUS_OUT_OF_RANGE = StaStatus.OUT_OF_RANGE

#: Delta lambda = exp(-eta tau) is evaluated with |eta tau| clipped to this, so that it, its
#: log and 1 / Delta lambda stay finite floats whatever the plan's times (|tau| <= 700 / eta,
#: minutes for any robot: only absurd plans reach the clip)
MAX_ETA_TIME = 700.0

#: resolution of the search over the next step's duration in the Sect. V-C rule [s], and the
#: stride of its first, coarse pass (in grid values)
FOLLOWING_STEP_GRID_S = 0.01
FOLLOWING_STEP_COARSE = 5


@dataclass(frozen=True)
class StaProblem:
    """QP-STA data: min (dl - dl_hat)^2 s.t. a_i dl <= b_i and dl_min <= dl <= dl_max."""

    delta_lambda_candidate: float
    a: Sequence[float]  # feasibility rows (4)
    b: Sequence[float]
    delta_lambda_min: float
    delta_lambda_max: float


@dataclass(frozen=True)
class FollowingStep:
    """The re-timed step after t_s^1 (Sect. V-C rule) and whether F then holds (x_u, y_u)."""

    duration_s: float
    double_support_s: float
    recovers: bool


@dataclass(frozen=True)
class StaSolution:
    """QP-STA outcome: the chosen Delta lambda, whether it was feasible, the interval found."""

    delta_lambda: float
    feasible: bool
    interval: tuple[float, float]


def solve_sta(problem: StaProblem) -> StaSolution:
    """Solve QP-STA exactly: intersect the half-lines, project the candidate onto them."""
    lo = problem.delta_lambda_min
    hi = problem.delta_lambda_max
    ok = True
    for a, b in zip(problem.a, problem.b):
        if a > 0.0:
            hi = min(hi, b / a)
        elif a < 0.0:
            lo = max(lo, b / a)
        elif b < 0.0:
            ok = False
    if ok and lo <= hi:
        return StaSolution(min(max(problem.delta_lambda_candidate, lo), hi), True, (lo, hi))
    return StaSolution(problem.delta_lambda_candidate, False, (lo, hi))


def least_violation(problem: StaProblem) -> float:
    """The Delta lambda in the timing interval that minimizes the worst feasibility violation."""
    lo, hi = problem.delta_lambda_min, problem.delta_lambda_max
    if lo > hi:
        return hi
    points = [lo, hi]
    a, b = [float(v) for v in problem.a], [float(v) for v in problem.b]
    for i in range(len(a)):
        for j in range(i + 1, len(a)):
            if a[i] != a[j]:
                x = (b[i] - b[j]) / (a[i] - a[j])
                if lo < x < hi:
                    points.append(x)

    def worst(x: float) -> float:
        return max(ai * x - bi for ai, bi in zip(a, b))

    return min(points, key=worst)


def _delta_lambda(eta: float, time_to_step_s: float) -> float:
    """exp(-eta tau) for a time-to-step tau [s], with eta tau clipped to +-MAX_ETA_TIME."""
    return math.exp(-min(max(eta * time_to_step_s, -MAX_ETA_TIME), MAX_ETA_TIME))


def _all_finite(values) -> bool:
    return all(math.isfinite(v) for v in values)


class StepTimingAdapter:
    """The STA module of Fig. 1: adapts t_s^1 before IS-MPC runs (or only monitors F_est)."""

    def __init__(self, config: RobotConfig, enabled: bool = True) -> None:
        self.config = config
        self.enabled = enabled
        self.last_solve_time_s = 0.0

    def timing_interval(
        self, t_s: float, plan: FootstepPlan, context: TimingContext
    ) -> tuple[float, float, float]:
        """(Delta lambda_min, Delta lambda_max, eps_t) of the timing constraints."""
        cfg = self.config
        eta = cfg.eta
        touchdown = context.support_touchdown_time_s
        next_landing = plan.next_landing_time_s
        ramp_start = float(plan.landing_times_s[1])
        if context.in_double_support:
            # center of the sliding region at t_k: only the current ramp is under way
            ramp_end = float(plan.ds_end_times_s[1])
            sigma = min(max((t_s - ramp_start) / max(ramp_end - ramp_start, 1e-12), 0.0), 1.0)
            (px, py), (sx, sy) = plan.positions_in_world[:2].tolist()
            gap = max(abs((1.0 - sigma) * (px - sx)), abs((1.0 - sigma) * (py - sy)))
            eps_t = (next_landing - ramp_end) + gap / cfg.zmp_velocity_max_mps
        elif cfg.sta_swing_time_bound:
            tx, ty = _swing_target(plan, context).tolist()
            swing = context.swing_foot_position_in_world
            gap = max(abs(float(swing[0]) - tx), abs(float(swing[1]) - ty))
            eps_t = gap / cfg.swing_velocity_max_mps
        else:
            eps_t = 0.0
        dl_min = _delta_lambda(eta, touchdown + cfg.step_duration_max_s - t_s)
        dl_max = min(
            _delta_lambda(eta, touchdown + cfg.step_duration_min_s - t_s),
            _delta_lambda(eta, eps_t),
        )
        if context.in_double_support:
            # the double support ramp moves with t_s^1; it may not start after t_k
            dl_min = max(dl_min, _delta_lambda(eta, next_landing - ramp_start))
        return dl_min, dl_max, eps_t

    def margins(
        self, t_s: float, plan: FootstepPlan, zmp_xy: np.ndarray
    ) -> tuple[float, float, float, float]:
        """QP-STA's margin of each bound (rows as BOUND_ROWS) [m], the ZMP of t_k given.

        The paper's eps_x, eps_y; with sta_first_interval_margin each is the larger of eps
        and feasibility.first_interval_shrink (QP-MPC's loss of F over its first interval):
        eps already covers a loss up to its size, and a nominal walk lives within eps of F.
        """
        cfg = self.config
        ex, ey = cfg.feasibility_margin_x_m, cfg.feasibility_margin_y_m
        if not cfg.sta_first_interval_margin:
            return (ex, ex, ey, ey)
        s0, s1, s2, s3 = first_interval_shrink(t_s, plan, cfg, zmp_xy)
        return (max(ex, s0), max(ex, s1), max(ey, s2), max(ey, s3))

    def problem(
        self, t_s: float, plan: FootstepPlan, state: np.ndarray, context: TimingContext
    ) -> tuple[StaProblem, LinearBounds, float]:
        """Set up QP-STA at t_s; also returns F_est and eps_t [s].

        When the plan turns, F_est and the feasibility rows are in the support footstep's frame
        (FeasibilityCoefficients.frame_yaw_rad): (x_u, y_u) is read in it.

        Raises:
            PlanError: the bounds of F overflow (or are not finite) for this plan and state.

        """
        cfg = self.config
        coefficients = feasibility_coefficients(t_s, plan, cfg)
        dl_min, dl_max, eps_t = self.timing_interval(t_s, plan, context)
        floor, ceiling = _delta_lambda(cfg.eta, math.inf), _delta_lambda(cfg.eta, -math.inf)
        dl_hat = min(max(coefficients.delta_lambda, floor), ceiling)
        lin_lo = min(dl_min, dl_max, dl_hat)
        lin_hi = max(dl_min, dl_max, dl_hat)
        ab, gb = linearized_bounds(
            coefficients.alpha.tolist(),
            coefficients.beta.tolist(),
            coefficients.gamma.tolist(),
            lin_lo,
            lin_hi,
        )
        (xc, xv, xz), (yc, yv, yz) = state.tolist()
        # in the frame of F's bounds: the world, or the support footstep's when turning
        xu, yu = coefficients.in_frame(xc + xv / cfg.eta, yc + yv / cfg.eta)
        m0, m1, m2, m3 = self.margins(t_s, plan, (xz, yz))
        # lower bounds: ab dl + gb + eps <= xu ; upper bounds: xu <= ab dl + gb - eps
        problem = StaProblem(
            dl_hat,
            (ab[0], -ab[1], ab[2], -ab[3]),
            (xu - gb[0] - m0, gb[1] - m1 - xu, yu - gb[2] - m2, gb[3] - m3 - yu),
            dl_min,
            dl_max,
        )
        if not _all_finite((*problem.a, *problem.b, dl_min, dl_max, eps_t)):
            raise PlanError(
                f"at t = {t_s!r} s QP-STA's data overflow (the plan or the state is too far out)"
            )
        return problem, LinearBounds(ab, gb, coefficients.frame_yaw_rad), eps_t

    def adapt(
        self, t_s: float, plan: FootstepPlan, state: np.ndarray, context: TimingContext
    ) -> TimingDecision:
        """Choose t_s^1 for this tick (None keeps the candidate).

        Whatever the finite plan and state, the decision is finite; too far out for the bounds
        of F, it keeps the candidate timing (StaStatus.OUT_OF_RANGE, the reason in the report).

        Raises:
            StateError: t_s, the state's CoM or the swing foot position is not finite.

        """
        if plan.num_candidates < 1:
            return TimingDecision(None, StaStatus.NO_STEP)
        if not plan.next_is_step:
            return TimingDecision(None, StaStatus.STANDING)
        _check_finite_inputs(t_s, state, context)
        try:
            return self._adapt(t_s, plan, state, context)
        except PlanError as exc:
            return TimingDecision(None, StaStatus.OUT_OF_RANGE, {"sta_error": exc.reason})

    def _adapt(
        self, t_s: float, plan: FootstepPlan, state: np.ndarray, context: TimingContext
    ) -> TimingDecision:
        eta = self.config.eta
        problem, estimate, eps_t = self.problem(t_s, plan, state, context)
        frame_yaw = estimate.frame_yaw_rad
        following = None
        started = time.perf_counter()
        solution = solve_sta(problem)
        self.last_solve_time_s = time.perf_counter() - started
        if not self.enabled:
            chosen, status = problem.delta_lambda_candidate, StaStatus.DISABLED
        elif solution.feasible:
            chosen = solution.delta_lambda
            status = (
                StaStatus.NOMINAL
                if chosen == problem.delta_lambda_candidate
                else StaStatus.ADAPTED
            )
        elif problem.delta_lambda_min > problem.delta_lambda_max:
            chosen, status = problem.delta_lambda_max, StaStatus.TIMING
        elif not context.in_double_support:
            chosen, status = problem.delta_lambda_max, StaStatus.STEP_EARLY
        else:
            chosen, status = least_violation(problem), StaStatus.LEAST_VIOLATION
        landing_s = t_s + math.log(1.0 / chosen) / eta
        rule_time_s = None
        if self.enabled and not solution.feasible and self.config.sta_adapt_next_step:
            rule_started = time.perf_counter()
            following = self.following_step(t_s, plan, state, context, landing_s)
            rule_time_s = time.perf_counter() - rule_started
        ab, gb = estimate.alpha_bar, estimate.gamma_bar
        report = {
            "xu_min": ab[0] * chosen + gb[0],
            "xu_max": ab[1] * chosen + gb[1],
            "yu_min": ab[2] * chosen + gb[2],
            "yu_max": ab[3] * chosen + gb[3],
            "sta_delta_lambda": chosen,
            "sta_delta_lambda_candidate": problem.delta_lambda_candidate,
            "sta_interval": [problem.delta_lambda_min, problem.delta_lambda_max],
            "sta_eps_t_s": eps_t,
            "sta_solve_time_s": self.last_solve_time_s,
        }
        if not (
            math.isfinite(landing_s)
            and _all_finite(v for v in report.values() if isinstance(v, float))
        ):
            raise PlanError(f"at t = {t_s!r} s the chosen timing overflows")
        if frame_yaw != 0.0:
            report["feasibility_frame_yaw_rad"] = frame_yaw  # the frame of xu_min .. yu_max
        if rule_time_s is not None:
            report["sta_following_step_time_s"] = rule_time_s
        following_step_s = None
        if following is not None:
            following_step_s = (following.duration_s, following.double_support_s)
            report["sta_following_step_s"] = list(following_step_s)
            report["sta_following_step_recovers"] = following.recovers
        if chosen == problem.delta_lambda_candidate and following is None:
            return TimingDecision(None, status, report)
        return TimingDecision(landing_s, status, report, following_step_s)

    def following_step(
        self,
        t_s: float,
        plan: FootstepPlan,
        state: np.ndarray,
        context: TimingContext,
        landing_s: float,
    ) -> FollowingStep | None:
        """Sect. V-C: the step that starts at t_s^1 = landing_s, re-timed to recover.

        When QP-STA finds no timing of the current step, the step after it is adapted: its
        duration T in [T_s_min, T_s_max] is the one closest to the candidate's whose exact
        region F holds (x_u, y_u) with the margins, or else the one with the least violation.
        Its double support is the candidate gait's share nu of the step, but never shorter
        than the time the ZMP needs to reach footstep j = 1 at v_z_max (the double support eps_t
        of QP-STA); its single support lasts at least one sampling interval and, with the
        swing-time bound, the time the swing foot needs.
        Returns None when the candidate timing is kept.
        """
        current = plan.following_step_s
        if current is None:
            return None
        cfg = self.config
        positions = plan.positions_in_world
        candidate = current[0]
        # the candidate gait's share nu (not the plan's, which an earlier re-timing may hold)
        share = cfg.double_support_ratio
        target = _swing_target(plan, context)
        transfer_s = float(np.abs(target - positions[1]).max()) / cfg.zmp_velocity_max_mps
        swing_s = cfg.sampling_time_s  # at least one tick of single support, to swing in
        if cfg.sta_swing_time_bound and plan.num_steps >= 2:  # j = 2 standing: no swing
            # the support foot swings to footstep j = 2 during the single support of the step
            swing_s = max(
                swing_s,
                float(np.abs(positions[3] - positions[1]).max()) / cfg.swing_velocity_max_mps,
            )
        xu, yu = divergent_component(state, cfg.eta).tolist()
        zmp = np.asarray(state, dtype=float)[:, 2]
        in_ds = context.in_double_support

        def timing(duration_s: float) -> tuple[float, float]:
            return duration_s, max(share * duration_s, transfer_s)

        def violation(duration_s: float) -> float:
            retimed = plan.retimed(landing_s, in_ds, timing(duration_s))
            try:
                coefficients = feasibility_coefficients(t_s, retimed, cfg)
                lo_x, hi_x, lo_y, hi_y = coefficients.bounds()
            except PlanError:
                return math.inf  # beyond what the bounds can represent: never chosen
            px, py = coefficients.in_frame(xu, yu)
            m0, m1, m2, m3 = self.margins(t_s, retimed, zmp)
            return max(lo_x + m0 - px, px - hi_x + m1, lo_y + m2 - py, py - hi_y + m3)

        shortest = cfg.step_duration_min_s
        longest = cfg.step_duration_max_s
        count = int(math.ceil((longest - shortest) / FOLLOWING_STEP_GRID_S)) + 1
        grid = [
            d
            for d in np.linspace(shortest, longest, count).tolist()
            if d - timing(d)[1] >= swing_s - 1e-12
        ]
        if not grid:
            return None
        kept = min(max(candidate, grid[0]), longest)
        grid = sorted({*grid, kept})
        best, recovers = _nearest_feasible(grid, kept, violation)
        if max(abs(a - b) for a, b in zip(timing(best), current)) < 1e-9:
            return None
        return FollowingStep(*timing(best), recovers)


def _check_finite_inputs(t_s: float, state: np.ndarray, context: TimingContext) -> None:
    """Raises StateError unless the time, the CoM state and the swing foot are finite."""
    if not math.isfinite(t_s):
        raise StateError("t_s", t_s, "is not finite")
    com = np.asarray(state, dtype=float)[:, :2]
    if not np.isfinite(com).all():
        raise StateError("state", com.tolist(), "CoM position or velocity is not finite")
    swing = np.asarray(context.swing_foot_position_in_world, dtype=float)
    if not np.isfinite(swing).all():
        raise StateError("swing_foot_position_in_world", swing.tolist(), "is not finite")
    if not (
        math.isfinite(context.support_touchdown_time_s)
        and (
            context.previous_target_in_world is None
            or _all_finite(context.previous_target_in_world)
        )
    ):
        raise StateError("timing context", context, "touchdown or previous target not finite")


def _swing_target(plan: FootstepPlan, context: TimingContext) -> np.ndarray:
    """Where the swing foot is headed: x_f^{1|k-1} of the last IS-MPC, else footstep j = 1."""
    if context.previous_target_in_world is None:
        return plan.positions_in_world[2]
    return np.asarray(context.previous_target_in_world[:2], dtype=float)


def _nearest_feasible(
    grid: list[float], target: float, violation: Callable[[float], float]
) -> tuple[float, bool]:
    """The grid value nearest `target` with violation <= 0, or the least violating one.

    Coarse to fine, to evaluate the bounds a dozen times instead of fifty: every
    FOLLOWING_STEP_COARSE-th value (and both ends and the target) first, then, nearest the target
    first, the values inside coarse intervals with a feasible end that a full scan would prefer
    (or, when no coarse value is feasible, the values around the least violating one). Exact
    when the violation is monotone between coarse values.
    """
    scores: dict[int, float] = {}

    def score(i: int) -> float:
        if i not in scores:
            scores[i] = violation(grid[i])
        return scores[i]

    last = len(grid) - 1
    coarse = sorted({0, last, grid.index(target), *range(0, last, FOLLOWING_STEP_COARSE)})
    feasible = [i for i in coarse if score(i) <= 0.0]
    if not feasible:
        best = min(coarse, key=score)
        around = range(
            max(best - FOLLOWING_STEP_COARSE + 1, 0), min(best + FOLLOWING_STEP_COARSE, last + 1)
        )
        return grid[min(around, key=score)], False
    best = min(feasible, key=lambda i: abs(grid[i] - target))
    reach = abs(grid[best] - target)
    inside = [
        i
        for a, b in zip(coarse, coarse[1:])
        if a in feasible or b in feasible
        for i in range(a + 1, b)
        if abs(grid[i] - target) < reach
    ]
    for i in sorted(inside, key=lambda i: abs(grid[i] - target)):
        if score(i) <= 0.0:
            return grid[i], True
    return grid[best], True

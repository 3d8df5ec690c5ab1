"""The feasibility region of IS-MPC with footstep adaptation (Prop. 1) and its estimate F_est.

At t_k, QP-MPC is feasible iff x_u^{k,m} <= x_u^k <= x_u^{k,M} (and likewise in y), with

    x_u^{k,m/M} = eta int_{t_k}^{t_k+T_c} e^{-eta(tau - t_k)} x_z^{m/M}(tau) d tau + c~_x^k,

x_z^{m/M} the extreme ZMP trajectories (8)-(11) and c~ the anticipative tail. Written in the
time-to-step Delta lambda = exp(-eta (t_s^1 - t_k)), with the later step durations fixed, each
bound takes the form alpha Delta lambda + beta log(Delta lambda) + gamma: (14)-(17) of the paper.
The derivation, for every ramp of the plan and both phases, is in doc/feasibility.md.

Timing convention (the paper's): changing t_s^1 shifts every later timestamp by the same amount
and, in double support, re-times the current double support ramp with it (its duration and the
single support duration of the current step are kept).

A finite plan's standing footstep is fixed (IS-MPC does not move it): its ramp contributes its
increment times H(0), in the bound and the tail alike, like the current ramp.

Turning (doc/turning.md): with footsteps of different yaws the true region is a convex polygon,
no longer a box. F is then replaced by a box inside it, in the frame of the support footstep
(theta_0): every rotated ZMP region and kinematic box is replaced by the largest box aligned
with that frame, centered alike, that fits inside it (a scale kappa of the box, inner_box_scale),
and the per-axis closed form runs on these boxes (per-footstep kinematic extremes, per-step ZMP
half-sizes). Each trajectory Prop. 1's sufficiency proof builds for the inner boxes satisfies
the rotated constraints, so the box is inside the true region; with every yaw equal it is the
true region. FeasibilityCoefficients.frame_yaw_rad says the frame of the bounds (0: the world).
A straight plan takes the paper's closed form, unchanged.

Any finite plan and time give finite coefficients or a PlanError: timings or distances so far
out that the closed form overflows (e^{eta t} beyond the floats) are refused, never returned as
inf or NaN.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .config import RobotConfig
from .errors import PlanError
from .footsteps import FootstepPlan

#: rows of the coefficient arrays: x lower, x upper, y lower, y upper
BOUND_ROWS = ("xu_min", "xu_max", "yu_min", "yu_max")


@dataclass(frozen=True)
class FeasibilityCoefficients:
    """Bounds of F^k as alpha Delta lambda + beta log Delta lambda + gamma.

    Attributes:
        alpha, beta, gamma: shape (4,), rows (x_u^m, x_u^M, y_u^m, y_u^M) [m].
        delta_lambda: the plan's own time-to-step exp(-eta (t_s^1 - t_k)).
        in_double_support: which form (14)-(15) or (16)-(17) applies.
        frame_yaw_rad: the bounds are on R(frame_yaw)^T (x_u, y_u) [rad]: 0 (the world) for a
            straight plan, the support footstep's yaw for a plan with yaws.

    """

    alpha: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray
    delta_lambda: float
    in_double_support: bool
    frame_yaw_rad: float = 0.0

    def in_frame(self, xu: float, yu: float) -> tuple[float, float]:
        """(x_u, y_u) [m] in the frame of the bounds (as given when it is the world's)."""
        yaw = self.frame_yaw_rad
        if yaw == 0.0:
            return xu, yu
        c, s = math.cos(yaw), math.sin(yaw)
        return c * xu + s * yu, c * yu - s * xu

    def bounds(self, delta_lambda: float | None = None) -> np.ndarray:
        """Bounds (x_u^m, x_u^M, y_u^m, y_u^M) of F^k at a time-to-step (default: the plan's).

        Raises:
            PlanError: Delta lambda is not a positive number, or the bounds overflow.

        """
        dl = self.delta_lambda if delta_lambda is None else delta_lambda
        if not (math.isfinite(dl) and dl > 0.0):
            raise PlanError(f"time-to-step Delta lambda = {dl!r} is not in (0, inf)")
        out = self.alpha * dl + self.beta * math.log(dl) + self.gamma
        if not np.isfinite(out).all():
            raise PlanError(f"the feasibility bounds overflow at Delta lambda = {dl!r}")
        return out


@dataclass(frozen=True)
class LinearBounds:
    """Bounds of F_est: alpha_bar Delta lambda + gamma_bar, rows as in BOUND_ROWS.

    frame_yaw_rad: the frame of the bounds, as FeasibilityCoefficients.frame_yaw_rad [rad].
    """

    alpha_bar: Sequence[float]
    gamma_bar: Sequence[float]
    frame_yaw_rad: float = 0.0

    def bounds(self, delta_lambda: float) -> np.ndarray:
        """Bounds (x_u^m, x_u^M, y_u^m, y_u^M) of F_est at a time-to-step."""
        return np.asarray(self.alpha_bar) * delta_lambda + np.asarray(self.gamma_bar)


def _ramp_tail_terms(
    eta: float, x: float, t1: float, a: float, b: float, width: float
) -> tuple[float, float, float]:
    """H(x) = eta int_x^inf e^{-eta tau} sigma(tau) d tau as (alpha, beta, gamma) in Delta lambda.

    The ramp rises over [t1 + a, t1 + b] (width = b - a) with t1 = -log(Delta lambda) / eta; the
    case (x before, inside or after the ramp) is the one at the plan's own t1.
    """
    start = t1 + a
    if x < start:  # x == start: the inside case, same value, slope of an earlier landing
        return math.exp(-eta * a) * (-math.expm1(-eta * width) / (eta * width)), 0.0, 0.0
    if x < t1 + b:
        ex = math.exp(-eta * x)
        return (
            -math.exp(-eta * b) / (eta * width),
            ex / (eta * width),
            ex * (x - a + 1.0 / eta) / width,
        )
    return 0.0, 0.0, math.exp(-eta * x)


def feasibility_coefficients(
    t_s: float, plan: FootstepPlan, config: RobotConfig
) -> FeasibilityCoefficients:
    """Closed-form bounds of the feasibility region F^k at t_s for the plan (both axes).

    This runs before IS-MPC on every tick, so it works on Python floats: for a dozen ramps that
    is several times cheaper than numpy calls.

    Raises:
        PlanError: the plan has no candidate footstep (there is no step to time), or its times
            or positions are so far out that the bounds overflow (or are not finite).

    """
    if plan.num_candidates < 1:
        raise PlanError("the feasibility region needs at least one candidate footstep")
    try:
        coefficients = _coefficients(float(t_s), plan, config)
    except (OverflowError, ZeroDivisionError):  # math.exp beyond the floats
        coefficients = None
    if coefficients is None or not (
        np.isfinite(coefficients.alpha).all()
        and np.isfinite(coefficients.beta).all()
        and np.isfinite(coefficients.gamma).all()
        and math.isfinite(coefficients.delta_lambda)
        and coefficients.delta_lambda > 0.0
    ):
        raise PlanError(
            f"at t = {t_s!r} s the feasibility bounds of the plan overflow or are "
            "not finite (timestamps or positions too far out)"
        )
    return coefficients


def first_interval_shrink(
    t_s: float, plan: FootstepPlan, config: RobotConfig, zmp_xy: Sequence[float]
) -> tuple[float, float, float, float]:
    """How far inside F QP-MPC's own bounds lie because of its first interval, per bound row.

    F lets the extreme ZMP trajectory x_z^{m/M} start at the edge of the ZMP region at t_k.
    QP-MPC cannot: the ZMP of t_k is the state's z_k, and it moves linearly to the first
    sample it constrains, t_{k+1}. Over [t_k, t_{k+1}] the integral of (7) thus misses
    eta int_0^delta e^{-eta tau} (1 - tau / delta) d tau = 1 - (1 - e^{-eta delta}) / (eta delta)
    times |z_k - x_z^{m/M}(t_k)|; exact while x_z^{m/M} is linear over the interval (a landing
    inside it adds a kink, second order in delta). Rows as BOUND_ROWS, in the frame of F's
    bounds (FeasibilityCoefficients.frame_yaw_rad; with yaws, the inner box of the current
    step). About eta delta / 2 of the distance: 0.14 for NAO (delta = 0.05 s), 0.018 for HRP-4.
    See doc/feasibility.md, "The first sampling interval".
    """
    x = config.eta * config.sampling_time_s
    factor = 1.0 + math.expm1(-x) / x
    cx, cy = (float(v) for v in plan.sliding_region_center(t_s))
    zx, zy = float(zmp_xy[0]), float(zmp_xy[1])
    hx, hy = 0.5 * config.footprint_x_m, 0.5 * config.footprint_y_m
    if plan.has_yaw:
        yaws = plan.yaws_rad.tolist()
        frame = yaws[1]
        kappa = sliding_region_scale(yaws[0], yaws[1], frame, hx, hy)
        hx, hy = kappa * hx, kappa * hy
        c, s = math.cos(frame), math.sin(frame)
        cx, cy = c * cx + s * cy, c * cy - s * cx
        zx, zy = c * zx + s * zy, c * zy - s * zx
    return (
        abs(zx - (cx - hx)) * factor,
        abs(zx - (cx + hx)) * factor,
        abs(zy - (cy - hy)) * factor,
        abs(zy - (cy + hy)) * factor,
    )


def _box_reach(angles: Sequence[float], hx: float, hy: float) -> tuple[float, float]:
    """max over the angles of |c| hx + |s| hy and of |s| hx + |c| hy (c, s of each angle)."""
    reach_x = reach_y = 0.0
    for a in angles:
        c, s = abs(math.cos(a)), abs(math.sin(a))
        reach_x = max(reach_x, c * hx + s * hy)
        reach_y = max(reach_y, s * hx + c * hy)
    return reach_x, reach_y


def inner_box_scale(from_rad: float, to_rad: float, hx: float, hy: float) -> float:
    """kappa, the scale of the frame's box (hx, hy) that fits in its turns between two angles.

    The box [-kappa hx, kappa hx] x [-kappa hy, kappa hy] of the reference frame fits inside
    every box R(phi) [-hx, hx] x [-hy, hy], phi between from_rad and to_rad [rad]. It fits in
    R(phi) B iff kappa (|c| hx + |s| hy) <= hx and kappa (|s| hx + |c| hy) <= hy (its corners
    read in the rotated frame). Each left-hand side is A cos(phi - phi_0) on a quadrant, so its
    maximum over the interval is at an end or at a critical angle +-atan2(hy, hx) (resp.
    +-atan2(hx, hy)) + k pi inside it: all are evaluated. The interval is the shorter arc
    (|to - from| < pi).
    """
    lo, hi = min(from_rad, to_rad), max(from_rad, to_rad)
    angles = [lo, hi]
    for critical in (math.atan2(hy, hx), math.atan2(hx, hy)):
        for base in (critical, -critical):
            k = math.ceil((lo - base) / math.pi)
            while base + k * math.pi <= hi:
                angles.append(base + k * math.pi)
                k += 1
    reach_x, reach_y = _box_reach(angles, hx, hy)
    return min(hx / reach_x, hy / reach_y, 1.0)


def sliding_region_scale(
    from_rad: float, to_rad: float, frame_rad: float, hx: float, hy: float
) -> float:
    """kappa of a step: the frame's box kappa (hx, hy) fits in its ZMP region at every time.

    Over the double support the region is the box (1 - sigma) R_a + sigma R_b = s R(psi) of
    half-size (hx, hy) (ismpc.py), psi on the arc from theta_a to theta_b and s >= cos(dtheta /
    2); then the box of footstep b. Relative to the frame: the inner_box_scale of that arc,
    times cos(dtheta / 2).
    """
    turn = to_rad - from_rad
    return math.cos(0.5 * turn) * inner_box_scale(from_rad - frame_rad, to_rad - frame_rad, hx, hy)


class InnerBoxes:
    """The inner, frame-aligned boxes of a plan with yaws (see the module's docstring)."""

    def __init__(self, plan: FootstepPlan, config: RobotConfig) -> None:
        yaws = plan.yaws_rad.tolist()
        frame = self.frame_yaw_rad = yaws[1]
        c, s = math.cos(frame), math.sin(frame)
        #: positions in the frame, R(theta_0)^T p
        self.positions = [[c * x + s * y, c * y - s * x] for x, y in plan.positions_in_world]
        hzx, hzy = 0.5 * config.footprint_x_m, 0.5 * config.footprint_y_m
        hkx, hky = 0.5 * config.admissible_x_m, 0.5 * config.admissible_y_m
        ell = config.foot_separation_m
        sides = plan.sides.tolist()
        n = len(yaws)
        #: per row i (the step of footstep j = i - 1, from ramp i on): ZMP half-sizes
        self.zmp = [(hzx, hzy)] + [
            tuple(
                sliding_region_scale(yaws[i - 1], yaws[i], frame, hzx, hzy) * h for h in (hzx, hzy)
            )
            for i in range(1, n)
        ]
        #: per row i >= 2: the kinematic box of footstep j = i - 1 in the frame, as the
        #: extremes (x_lo, x_hi, y_lo, y_hi) of its step from footstep j - 1
        self.kinematic: list[tuple[float, float, float, float]] = [(0.0,) * 4] * 2
        for i in range(2, n):
            phi = yaws[i - 1] - frame
            kappa = inner_box_scale(phi, phi, hkx, hky)
            nominal = sides[i] * ell
            nx, ny = -math.sin(phi) * nominal, math.cos(phi) * nominal
            kx, ky = kappa * hkx, kappa * hky
            self.kinematic.append((nx - kx, nx + kx, ny - ky, ny + ky))


def _coefficients(t_s: float, plan: FootstepPlan, config: RobotConfig) -> FeasibilityCoefficients:
    eta = config.eta
    horizon = config.horizon_s
    decay = math.exp(-eta * horizon)
    landings = plan.landing_times_s.tolist()
    ds_ends = plan.ds_end_times_s.tolist()
    inner = InnerBoxes(plan, config) if plan.has_yaw else None
    positions = plan.positions_in_world.tolist() if inner is None else inner.positions
    sides = plan.sides.tolist()
    t1 = landings[2] - t_s
    in_ds = t_s < ds_ends[1]
    hzx, hzy = 0.5 * config.footprint_x_m, 0.5 * config.footprint_y_m
    hkx, hky = 0.5 * config.admissible_x_m, 0.5 * config.admissible_y_m
    if inner is not None:
        hzx, hzy = inner.zmp[1]  # the current step's
    ell = config.foot_separation_m
    x_prev, y_prev = positions[0]
    # the standing footstep, fixed, when it is a candidate (row index; 0: none)
    standing = len(landings) - 1 if plan.num_steps < plan.num_candidates else 0
    # accumulators (alpha, beta, gamma) for x_u^m, x_u^M, y_u^m, y_u^M
    acc = [[0.0, 0.0, 0.0] for _ in range(4)]
    beyond_x = beyond_y = 0.0  # ramps wholly beyond the horizon: tail only, alpha only
    for i in range(1, len(landings)):  # ramp j = i - 1
        a = landings[i] - t_s - t1
        b = ds_ends[i] - t_s - t1
        width = max(b - a, 1e-12)
        inc_x = positions[i][0] - positions[i - 1][0]
        inc_y = positions[i][1] - positions[i - 1][1]
        if i > 1 and t1 + a >= horizon:
            weight = math.exp(-eta * a) * (-math.expm1(-eta * width) / (eta * width))
            beyond_x += inc_x * weight
            beyond_y += inc_y * weight
            continue
        if inner is not None and i > 1:
            # the ZMP half-size switches from step j - 1's to step j's at t_s^j = t1 + a:
            # eta int_{t_s^j}^{T_c} e^{-eta tau} d tau = Delta lambda e^{-eta a} - e^{-eta T_c}
            switch = math.exp(-eta * a)
            before, after = inner.zmp[i - 1], inner.zmp[i]
            for row, change in (
                (0, before[0] - after[0]),
                (1, after[0] - before[0]),
                (2, before[1] - after[1]),
                (3, after[1] - before[1]),
            ):
                acc[row][0] += change * switch
                acc[row][2] -= change * decay
        if i == 1 or i == standing:
            # the current ramp: the same in the bound and in the tail, H_0(0) only; over (and
            # fixed in time) in single support. The standing footstep is fixed as well.
            h0 = _ramp_tail_terms(eta, 0.0, t1, a, b, width) if in_ds or i > 1 else (0.0, 0.0, 1.0)
            for row, inc in ((0, inc_x), (1, inc_x), (2, inc_y), (3, inc_y)):
                for k in range(3):
                    acc[row][k] += inc * h0[k]
            continue
        h0 = _ramp_tail_terms(eta, 0.0, t1, a, b, width)
        ht = _ramp_tail_terms(eta, horizon, t1, a, b, width)
        if inner is None:
            nominal_y = sides[i] * ell
            extremes = (-hkx, hkx, nominal_y - hky, nominal_y + hky)  # D_j of (8)-(11)
        else:
            extremes = inner.kinematic[i]
        for row in range(4):
            d = extremes[row]
            inc = inc_x if row < 2 else inc_y
            acc_row = acc[row]
            for k in range(3):
                acc_row[k] += d * (h0[k] - ht[k]) + inc * ht[k]
    acc[0][0] += beyond_x
    acc[1][0] += beyond_x
    acc[2][0] += beyond_y
    acc[3][0] += beyond_y
    constants = ((x_prev - hzx), (x_prev + hzx), (y_prev - hzy), (y_prev + hzy))
    bases = (x_prev, x_prev, y_prev, y_prev)
    for row in range(4):
        acc[row][2] += constants[row] * (1.0 - decay) + bases[row] * decay
    table = np.array(acc)
    return FeasibilityCoefficients(
        table[:, 0],
        table[:, 1],
        table[:, 2],
        math.exp(-eta * t1),
        in_ds,
        0.0 if inner is None else inner.frame_yaw_rad,
    )


def linearized_bounds(
    alpha: list[float],
    beta: list[float],
    gamma: list[float],
    delta_lambda_min: float,
    delta_lambda_max: float,
) -> tuple[list[float], list[float]]:
    """(alpha_bar, gamma_bar) of F_est from the coefficients of F, on Python floats.

    Raises:
        PlanError: the interval is not inside (0, inf), or the estimate overflows (a
            coefficient or an interval end so far out that the result would not be finite).

    """
    lo, hi = float(delta_lambda_min), float(delta_lambda_max)
    if not (0.0 < lo <= hi < math.inf):
        raise PlanError(f"time-to-step interval [{lo!r}, {hi!r}] is not inside (0, inf)")
    mid = 0.5 * (lo + hi)
    tangent = (1.0 / mid, math.log(mid) - 1.0)  # log(dl) <= dl / mid + log(mid) - 1
    if hi - lo > 1e-15:
        slope = (math.log(hi) - math.log(lo)) / (hi - lo)
        chord = (slope, math.log(lo) - slope * lo)
    elif hi - lo > 1e-9 * mid:
        # an interval narrow in absolute terms but not relatively (tiny Delta lambda): the
        # tangent would not be below log, the chord is evaluated without cancellation
        slope = math.log1p((hi - lo) / lo) / (hi - lo)
        chord = (slope, math.log(lo) - slope * lo)
    else:
        chord = tangent
    alpha_bar = list(alpha)
    gamma_bar = list(gamma)
    for row in range(4):
        b = beta[row]
        if b == 0.0:
            continue
        lower_bound = row % 2 == 0
        slope_i, offset_i = tangent if (b > 0.0) == lower_bound else chord
        alpha_bar[row] += b * slope_i
        gamma_bar[row] += b * offset_i
    if not all(math.isfinite(v) for v in (*alpha_bar, *gamma_bar)):
        raise PlanError(f"the feasibility estimate on [{lo!r}, {hi!r}] overflows")
    return alpha_bar, gamma_bar


def conservative_estimate(
    coefficients: FeasibilityCoefficients, delta_lambda_min: float, delta_lambda_max: float
) -> LinearBounds:
    """F_est: each log term replaced by its tangent at the midpoint or its chord.

    On [Delta lambda_min, Delta lambda_max], the chord <= log <= the tangent at the midpoint. A
    lower bound must not decrease (beta > 0: tangent, else chord), an upper bound must not
    increase (beta > 0: chord, else tangent), so F_est is inside F over the whole interval.
    """
    alpha_bar, gamma_bar = linearized_bounds(
        coefficients.alpha.tolist(),
        coefficients.beta.tolist(),
        coefficients.gamma.tolist(),
        delta_lambda_min,
        delta_lambda_max,
    )
    return LinearBounds(np.array(alpha_bar), np.array(gamma_bar), coefficients.frame_yaw_rad)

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import RobotConfig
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

    """

    alpha: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray
    delta_lambda: float
    in_double_support: bool

    def bounds(self, delta_lambda: float | None = None) -> np.ndarray:
        """Bounds (x_u^m, x_u^M, y_u^m, y_u^M) of F^k at a time-to-step (default: the plan's)."""
        dl = self.delta_lambda if delta_lambda is None else delta_lambda
        return self.alpha * dl + self.beta * math.log(dl) + self.gamma


@dataclass(frozen=True)
class LinearBounds:
    """Bounds of F_est: alpha_bar Delta lambda + gamma_bar, rows as in BOUND_ROWS."""

    alpha_bar: np.ndarray
    gamma_bar: np.ndarray

    def bounds(self, delta_lambda: float) -> np.ndarray:
        """Bounds (x_u^m, x_u^M, y_u^m, y_u^M) of F_est at a time-to-step."""
        return self.alpha_bar * delta_lambda + self.gamma_bar


def _ramp_tail_terms(eta: float, x: float, t1: float, a: float, b: float,
                     width: float) -> tuple[float, float, float]:
    """H(x) = eta int_x^inf e^{-eta tau} sigma(tau) d tau as (alpha, beta, gamma) in Delta lambda.

    The ramp rises over [t1 + a, t1 + b] (width = b - a) with t1 = -log(Delta lambda) / eta; the
    case (x before, inside or after the ramp) is the one at the plan's own t1.
    """
    start = t1 + a
    if x <= start:
        return math.exp(-eta * a) * (-math.expm1(-eta * width) / (eta * width)), 0.0, 0.0
    if x < t1 + b:
        ex = math.exp(-eta * x)
        return (-math.exp(-eta * b) / (eta * width), ex / (eta * width),
                ex * (x - a + 1.0 / eta) / width)
    return 0.0, 0.0, math.exp(-eta * x)


def feasibility_coefficients(
    t_s: float, plan: FootstepPlan, config: RobotConfig
) -> FeasibilityCoefficients:
    """Closed-form bounds of the feasibility region F^k at t_s for the plan (both axes).

    Raises:
        ValueError: the plan has no candidate footstep (there is no step to time).

    """
    if plan.num_candidates < 1:
        raise ValueError("the feasibility region needs at least one candidate footstep")
    eta = config.eta
    horizon = config.horizon_s
    decay = math.exp(-eta * horizon)
    t1 = float(plan.landing_times_s[2]) - t_s
    in_ds = plan.is_double_support(t_s)
    starts = plan.landing_times_s[1:] - t_s - t1  # offsets a_j of ramps j = 0..N from t_s^1
    ends = plan.ds_end_times_s[1:] - t_s - t1
    positions = plan.positions_in_world
    increments = positions[1:] - positions[:-1]  # (N + 1, 2), row j: x^j - x^{j-1}
    num_ramps = starts.shape[0]
    # H_j(0) and H_j(T_c) as (alpha, beta, gamma) per ramp
    h0 = np.zeros((num_ramps, 3))
    ht = np.zeros((num_ramps, 3))
    for j in range(num_ramps):
        a, b = float(starts[j]), float(ends[j])
        width = max(b - a, 1e-12)
        if j == 0 and not in_ds:
            # the current double support is over and stays where it was
            h0[j] = (0.0, 0.0, 1.0)
            ht[j] = (0.0, 0.0, decay)
            continue
        h0[j] = _ramp_tail_terms(eta, 0.0, t1, a, b, width)
        ht[j] = _ramp_tail_terms(eta, horizon, t1, a, b, width)

    half_zmp = 0.5 * np.array([config.footprint_x_m, config.footprint_y_m])
    half_kin = 0.5 * np.array([config.admissible_x_m, config.admissible_y_m])
    sides = plan.sides[2:].astype(float)
    alpha = np.zeros(4)
    beta = np.zeros(4)
    gamma = np.zeros(4)
    inside = h0[1:] - ht[1:]  # eta int_0^{T_c} e^{-eta tau} sigma_j, j >= 1
    for axis in range(2):
        base = positions[0, axis]
        nominal = sides * config.foot_separation_m if axis == 1 else np.zeros_like(sides)
        # the current ramp (same in the bound and in the tail) and the tail's candidates
        common = increments[0, axis] * h0[0] + increments[1:, axis] @ ht[1:]
        for k, sign in enumerate((-1.0, 1.0)):
            row = 2 * axis + k
            extreme = nominal + sign * half_kin[axis]  # D_j of (8)-(11)
            terms = common + extreme @ inside
            alpha[row] = terms[0]
            beta[row] = terms[1]
            gamma[row] = (terms[2] + (base + sign * half_zmp[axis]) * (1.0 - decay)
                          + base * decay)
    return FeasibilityCoefficients(alpha, beta, gamma, math.exp(-eta * t1), in_ds)


def conservative_estimate(
    coefficients: FeasibilityCoefficients, delta_lambda_min: float, delta_lambda_max: float
) -> LinearBounds:
    """F_est: each log term replaced by its tangent at the midpoint or its chord.

    On [Delta lambda_min, Delta lambda_max], the chord <= log <= the tangent at the midpoint. A
    lower bound must not decrease (beta > 0: tangent, else chord), an upper bound must not
    increase (beta > 0: chord, else tangent), so F_est is inside F over the whole interval.
    """
    lo, hi = float(delta_lambda_min), float(delta_lambda_max)
    mid = 0.5 * (lo + hi)
    tangent = (1.0 / mid, math.log(mid) - 1.0)  # log(dl) <= dl / mid + log(mid) - 1
    if hi - lo > 1e-15:
        slope = (math.log(hi) - math.log(lo)) / (hi - lo)
        chord = (slope, math.log(lo) - slope * lo)
    else:
        chord = tangent
    alpha_bar = coefficients.alpha.copy()
    gamma_bar = coefficients.gamma.copy()
    for row in range(4):
        beta = coefficients.beta[row]
        if beta == 0.0:
            continue
        lower_bound = row % 2 == 0
        use_tangent = (beta > 0.0) == lower_bound
        slope_i, offset_i = tangent if use_tangent else chord
        alpha_bar[row] += beta * slope_i
        gamma_bar[row] += beta * offset_i
    return LinearBounds(alpha_bar, gamma_bar)

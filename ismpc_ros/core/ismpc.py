"""IS-MPC gait generation (Sect. III of the paper): one QP per axis per sampling instant.

Decision variables per axis are the C ZMP velocities over the horizon and the footstep positions
x_f^1..x_f^F. The cost is ||Xdot_z||^2 + mu ||X_f - X_f_hat||^2; the constraints are the ZMP
constraint (1) with the sliding double-support region, the kinematic constraint (3) (with ell
and the side sign in y), and the stability constraint (5) with the anticipative tail computed
from the candidate footsteps beyond the horizon.

Each tick's QP is written relative to the current ZMP, so that solvers work with small numbers
wherever the robot is in the world. The constraint matrix is shared by both axes; it is built
once and only its footstep block is refreshed each tick.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .config import RobotConfig
from .exp_integrals import ramp_tail_integral
from .footsteps import FootstepPlan, ramp_weights
from .qp_backends import INFINITE_BOUND, QpBackend, make_backend


@dataclass(frozen=True)
class AxisProblem:
    """One axis' QP data: min 1/2 x'Hx + f'x, lower <= A x <= upper (row 0 an equality)."""

    f: np.ndarray
    a: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    origin_m: float  # the current ZMP, origin of the relative coordinates


@dataclass(frozen=True)
class MpcSolution:
    """Result of one IS-MPC iteration for both axes (columns x, y)."""

    found: bool
    status: str
    zmp_velocity_mps: np.ndarray  # (2,), first input to apply
    footsteps_in_world: np.ndarray  # (F_max, 2), x_f^1.. (rows beyond F follow candidates)
    num_footsteps_in_horizon: int  # F
    zmp_trajectory_in_world: np.ndarray  # (C, 2) at t_{k+1}..t_{k+C}
    zmp_velocities_mps: np.ndarray  # (C, 2)
    build_time_s: float
    solve_time_s: float


class IsMpc:
    """The IS-MPC gait generator for one robot configuration."""

    def __init__(self, config: RobotConfig, backend: str | None = None) -> None:
        self.config = config
        self.backend_name = backend or config.qp_backend
        self.eta = config.eta
        c = config.horizon_steps
        delta = config.sampling_time_s
        self._c = c
        self._delta = delta
        self._horizon_s = config.horizon_s
        #: sample instants t_{k+1}..t_{k+C} relative to t_k [s]
        self.sample_times_s = delta * np.arange(1, c + 1)
        eta = self.eta
        decay = np.exp(-eta * delta * np.arange(c))
        #: stability row: eta int_0^{T_c} e^{-eta tau} x_z = x_z^k (1 - e^{-eta T_c}) + b' Xdot
        self.stability_row = decay * (1.0 - np.exp(-eta * delta)) / eta - delta * np.exp(
            -eta * self._horizon_s)
        self._capacity = 0
        self._build_structure(config.max_footsteps_in_horizon)

    # --- structure ----------------------------------------------------------------------------
    def _build_structure(self, max_footsteps: int) -> None:
        c, cfg = self._c, self.config
        self._capacity = max_footsteps
        n = c + max_footsteps
        m = 1 + c + max_footsteps
        a = np.zeros((m, n))
        a[0, :c] = self.stability_row
        a[1:c + 1, :c] = self._delta * np.tril(np.ones((c, c)))
        kin = a[c + 1:, c:]
        kin[np.arange(max_footsteps), np.arange(max_footsteps)] = 1.0
        kin[np.arange(1, max_footsteps), np.arange(max_footsteps - 1)] = -1.0
        self._a = a
        self._hessian_diagonal = 2.0 * np.concatenate(
            [np.ones(c), np.full(max_footsteps, cfg.footstep_weight)])
        self._backends: list[QpBackend] = [
            make_backend(self.backend_name, self._hessian_diagonal, m) for _ in range(2)]

    @property
    def max_footsteps(self) -> int:
        """Number of footstep variables in the QP (an upper bound on F)."""
        return self._capacity

    # --- one iteration ------------------------------------------------------------------------
    def build(
        self, t_s: float, plan: FootstepPlan, state: np.ndarray
    ) -> tuple[AxisProblem, AxisProblem, int]:
        """Build both axes' QPs at time t_s for the plan and the LIP state (2, 3).

        Returns the x and y problems and F, the number of footsteps inside the horizon.
        """
        cfg, c = self.config, self._c
        starts = plan.landing_times_s[1:] - t_s  # ramps j = 0..N, relative to t_k
        ends = plan.ds_end_times_s[1:] - t_s
        num_candidates = plan.num_candidates
        f_in = int(np.count_nonzero(starts[1:] < self._horizon_s - 1e-12))
        if f_in > self._capacity:
            self._build_structure(f_in + 1)
        cap = self._capacity

        sigma = ramp_weights(self.sample_times_s[:, None], starts[None, :], ends[None, :])
        # footstep j (1..cap) weighs sigma_j - sigma_{j+1} in the region center
        padded = np.zeros((c, cap + 2))
        width = min(sigma.shape[1], cap + 2)
        padded[:, :width] = sigma[:, :width]
        weights = padded[:, 1:cap + 1] - padded[:, 2:cap + 2]
        a = self._a
        a[1:c + 1, c:] = -weights

        positions = plan.positions_in_world
        origin = state[:, 2].copy()  # current ZMP (x, y)
        prev_rel = positions[0] - origin
        support_rel = positions[1] - origin
        # constant part of the center: x^{-1} (1 - sigma_0) + x^0 (sigma_0 - sigma_1)
        center_const = (np.outer(1.0 - padded[:, 0], prev_rel)
                        + np.outer(padded[:, 0] - padded[:, 1], support_rel))

        # anticipative tail from the candidate footsteps beyond T_c
        ramps = ramp_tail_integral(self.eta, self._horizon_s, starts, ends)
        tail = positions[0] * np.exp(-self.eta * self._horizon_s) + ramps @ np.diff(
            positions, axis=0)
        tail_rel = tail - origin * np.exp(-self.eta * self._horizon_s)
        xu = state[:, 0] + state[:, 1] / self.eta
        stability_rhs = xu - origin - tail_rel

        # candidates (padded with the last one) relative to the origin
        cand = np.empty((cap, 2))
        take = min(num_candidates, cap)
        cand[:take] = positions[2:2 + take]
        cand[take:] = positions[1 + take] if take < cap else cand[:0].sum(axis=0)
        cand_rel = cand - origin

        used = np.zeros(cap, dtype=bool)
        used[:f_in] = True
        sides = np.zeros(cap)
        sides[:take] = plan.sides[2:2 + take]
        half_zmp = np.array([cfg.footprint_x_m, cfg.footprint_y_m]) / 2.0
        half_kin = np.array([cfg.admissible_x_m, cfg.admissible_y_m]) / 2.0
        problems = []
        for axis in range(2):
            lower = np.empty(1 + c + cap)
            upper = np.empty(1 + c + cap)
            lower[0] = upper[0] = stability_rhs[axis]
            lower[1:c + 1] = center_const[:, axis] - half_zmp[axis]
            upper[1:c + 1] = center_const[:, axis] + half_zmp[axis]
            nominal = sides * cfg.foot_separation_m if axis == 1 else np.zeros(cap)
            nominal[0] += support_rel[axis]
            kin_lo = np.where(used, nominal - half_kin[axis], -INFINITE_BOUND)
            kin_hi = np.where(used, nominal + half_kin[axis], INFINITE_BOUND)
            lower[c + 1:] = kin_lo
            upper[c + 1:] = kin_hi
            f = np.concatenate([np.zeros(c), -2.0 * cfg.footstep_weight * cand_rel[:, axis]])
            problems.append(AxisProblem(f, a, lower, upper, float(origin[axis])))
        return problems[0], problems[1], f_in

    def solve(self, t_s: float, plan: FootstepPlan, state: np.ndarray) -> MpcSolution:
        """Run one IS-MPC iteration at time t_s [s] for the LIP state (2, 3)."""
        started = time.perf_counter()
        px, py, f_in = self.build(t_s, plan, state)
        built = time.perf_counter()
        c = self._c
        velocities = np.zeros((c, 2))
        footsteps = np.zeros((self._capacity, 2))
        status = "optimal"
        found = True
        for axis, problem in enumerate((px, py)):
            result = self._backends[axis].solve(problem.f, problem.a, problem.lower,
                                                problem.upper)
            if not result.found:
                found = False
                status = f"{'xy'[axis]}: {result.status}"
                break
            velocities[:, axis] = result.x[:c]
            footsteps[:, axis] = result.x[c:] + problem.origin_m
        solved = time.perf_counter()
        zmp = state[:, 2] + self._delta * np.cumsum(velocities, axis=0)
        return MpcSolution(
            found=found,
            status=status,
            zmp_velocity_mps=velocities[0].copy(),
            footsteps_in_world=footsteps,
            num_footsteps_in_horizon=f_in,
            zmp_trajectory_in_world=zmp,
            zmp_velocities_mps=velocities,
            build_time_s=built - started,
            solve_time_s=solved - built,
        )

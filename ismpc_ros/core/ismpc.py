"""IS-MPC gait generation (Sect. III of the paper): one QP per axis per sampling instant.

Decision variables per axis are the C ZMP velocities over the horizon and the footstep positions
x_f^1..x_f^F. The cost is ||Xdot_z||^2 + mu ||X_f - X_f_hat||^2; the constraints are the ZMP
constraint (1) with the sliding double-support region, the kinematic constraint (3) (with ell
and the side sign in y), and the stability constraint (5) with the anticipative tail computed
from the candidate footsteps beyond the horizon. A finite plan's standing footstep (the midpoint
of the feet, see footsteps.py) is held where the plan has it relative to the footstep before it
(an equality on its kinematic row), is not counted in F, and is held in the tail.

Each tick's QP is local: the ZMP trajectory is written relative to the current ZMP and the
footsteps relative to the support footstep x_f^0, so solvers work with small numbers wherever
the robot is in the world. The constraint matrix is shared by both axes; it is built once and
only its footstep block is refreshed each tick. What depends on the plan only (cost, kinematic
bounds, tail sums) is cached with the plan, which the schedule hands out unchanged between
landings.

Turning (doc/turning.md): each footstep's ZMP and kinematic constraints are written in that
footstep's frame. The double-support region between two rotated feet is the set of
(1 - sigma) (p^{j-1} + R_{j-1} u) + sigma (p^j + R_j u), u in the footprint box: a box of
orientation M = (1 - sigma) R_{j-1} + sigma R_j (a scaled rotation), centered on the sliding
center, inside the two feet's convex hull. Rotated boxes couple x and y, so

- a straight plan (every yaw 0) is solved as the paper does, one QP per axis, unchanged;
- a plan whose footsteps all share one yaw theta is solved the same way in that footstep frame
  (the plan and the state rotated by -theta, the solution back): the split is exact there;
- any other plan (a turn under way in the window) is one coupled QP over both axes: the ZMP
  velocities and footsteps of x and y, two stability equalities, two rows per ZMP sample (the
  region's two axes) and two per footstep (the kinematic box in the previous footstep's frame).

Only the QPs' bounds depend on the state: their matrices and costs (and the coupled QP's
working-set guess) depend on the tick's time and plan. prepare(plan, t_s), called when the
candidate timing comes (before the state's STA is done), builds them and has DAQP form its side
of the problem; the tick that follows with that plan object writes the bounds and lets DAQP
finish, to the same bits (doc/turning.md, "The matrix before the state").
"""

from __future__ import annotations

import math
import time
from bisect import bisect_left, bisect_right
from typing import NamedTuple

import numpy as np

from .config import RobotConfig
from .exp_integrals import ramp_tail_integral
from .footsteps import FootstepPlan
from .qp_backends import INFINITE_BOUND, QpBackend, make_backend


class AxisProblem(NamedTuple):
    """One axis' QP: min 1/2 x'Hx + f'x, lower <= A x <= upper (row 0 the stability equality).

    x = (ZMP velocities [m/s], footstep positions relative to `footstep_origin_m` [m]); the
    ZMP rows are relative to `zmp_origin_m`.
    """

    f: np.ndarray
    a: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    zmp_origin_m: float  # the current ZMP
    footstep_origin_m: float  # the support footstep x_f^0


class MpcSolution:
    """Result of one IS-MPC iteration for both axes (columns x, y of every array)."""

    __slots__ = (
        "found",
        "status",
        "num_footsteps_in_horizon",
        "build_time_s",
        "solve_time_s",
        "cpu_time_s",
        "prepared",
        "_solutions",
        "_zmp_origin",
        "_footstep_origin",
        "_c",
        "_delta",
    )

    def __init__(
        self,
        found: bool,
        status: str,
        num_footsteps_in_horizon: int,
        solutions: tuple[np.ndarray, np.ndarray] | None,
        zmp_origin_m: tuple[float, float],
        footstep_origin_m: tuple[float, float],
        num_samples: int,
        delta_s: float,
        build_time_s: float,
        solve_time_s: float,
        cpu_time_s: float = 0.0,
        prepared: bool = False,
    ) -> None:
        self.found = found
        self.status = status
        #: F, the number of footsteps landing inside the horizon
        self.num_footsteps_in_horizon = num_footsteps_in_horizon
        self.build_time_s = build_time_s
        self.solve_time_s = solve_time_s
        #: the thread's CPU time over build and solve [s] (wall time less preemption)
        self.cpu_time_s = cpu_time_s
        #: the tick's matrix was prepared before the state came (IsMpc.prepare with t_s): build
        #: and solve times are then the bounds and the solver's feedback part only
        self.prepared = prepared
        self._solutions = solutions
        self._zmp_origin = zmp_origin_m
        self._footstep_origin = footstep_origin_m
        self._c = num_samples
        self._delta = delta_s

    @property
    def zmp_velocity_mps(self) -> np.ndarray:
        """First ZMP velocity (x, y) of the horizon, the input to apply [m/s]."""
        sx, sy = self._solutions
        return np.array([sx[0], sy[0]])

    @property
    def zmp_velocities_mps(self) -> np.ndarray:
        """ZMP velocities over the horizon, shape (C, 2) [m/s]."""
        sx, sy = self._solutions
        return np.column_stack([sx[: self._c], sy[: self._c]])

    @property
    def footsteps_in_world(self) -> np.ndarray:
        """Chosen footsteps x_f^1.., shape (F_max, 2) [m]; rows beyond F follow candidates."""
        sx, sy = self._solutions
        ox, oy = self._footstep_origin
        return np.column_stack([sx[self._c :] + ox, sy[self._c :] + oy])

    @property
    def first_footstep_in_world(self) -> tuple[float, float]:
        """x_f^1, the target of the swing foot, as floats [m]."""
        sx, sy = self._solutions
        c = self._c
        return float(sx[c]) + self._footstep_origin[0], float(sy[c]) + self._footstep_origin[1]

    @property
    def zmp_trajectory_in_world(self) -> np.ndarray:
        """Planned ZMP at t_{k+1}..t_{k+C}, shape (C, 2) [m]."""
        return np.asarray(self._zmp_origin) + self._delta * np.cumsum(
            self.zmp_velocities_mps, axis=0
        )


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
        self.horizon_s = config.horizon_s
        #: sample instants t_{k+1}..t_{k+C} relative to t_k [s]
        self.sample_times_s = delta * np.arange(1, c + 1)
        self._samples_column = self.sample_times_s[:, None]
        eta = self.eta
        self._decay_horizon = math.exp(-eta * self.horizon_s)
        decay = np.exp(-eta * delta * np.arange(c))
        #: stability row: eta int_0^{T_c} e^{-eta tau} x_z = x_z^k (1 - e^{-eta T_c}) + b' Xdot
        self.stability_row = decay * (1.0 - math.exp(-eta * delta)) / eta - (
            delta * self._decay_horizon
        )
        self._half_zmp = 0.5 * np.array([[config.footprint_x_m], [config.footprint_y_m]])
        self._half_kin = 0.5 * np.array([[config.admissible_x_m], [config.admissible_y_m]])
        self._capacity = 0
        self._cache: _PlanCache | None = None
        self._build_structure(config.max_footsteps_in_horizon)

    # --- structure ----------------------------------------------------------------------------
    def _build_structure(self, max_footsteps: int) -> None:
        c, cfg = self._c, self.config
        self._capacity = max_footsteps
        self._cache = None
        self._coupled: _CoupledStructure | None = None  # built at the first turning plan
        self._turned: tuple[FootstepPlan, FootstepPlan, float] | None = None
        self._yaw_kind: tuple[FootstepPlan, float | None] | None = None
        #: the last plan prepare built everything for, and its cache
        self._prepared: tuple[FootstepPlan, _PlanCache] | None = None
        #: the tick prepare(plan, t_s) made ready: t_s, the plan solved (a one-yaw plan turned),
        #: the coupled structure or the per-axis backends it was handed to, the cache, F
        self._prepared_tick: (
            tuple[float, FootstepPlan, _CoupledStructure | list[QpBackend], _PlanCache, int] | None
        ) = None
        n = c + max_footsteps
        m = 1 + c + max_footsteps
        a = np.zeros((m, n))
        a[0, :c] = self.stability_row
        a[1 : c + 1, :c] = self._delta * np.tril(np.ones((c, c)))
        kin = a[c + 1 :, c:]
        kin[np.arange(max_footsteps), np.arange(max_footsteps)] = 1.0
        kin[np.arange(1, max_footsteps), np.arange(max_footsteps - 1)] = -1.0
        self._a = a
        #: the footstep block of the ZMP rows, refreshed each tick (minus the center weights)
        self._a_footsteps = a[1 : c + 1, c:]
        # per-tick buffers (rows x, y); problems handed out are views valid until next build
        self._lower = np.zeros((2, m))
        self._upper = np.zeros((2, m))
        self._sigma = np.zeros((c, max_footsteps + 2))
        self._hessian_diagonal = 2.0 * np.concatenate(
            [np.ones(c), np.full(max_footsteps, cfg.footstep_weight)]
        )
        self._backends: list[QpBackend] = [
            make_backend(self.backend_name, self._hessian_diagonal, m) for _ in range(2)
        ]

    @property
    def max_footsteps(self) -> int:
        """Number of footstep variables in the QP (an upper bound on F)."""
        return self._capacity

    def anticipative_tail(self, t_s: float, plan: FootstepPlan) -> np.ndarray:
        """c~ = eta int_{t+T_c}^inf e^{-eta(tau - t)} x~_z(tau) d tau, both axes (2,) [m].

        The conjectured ZMP x~_z beyond the horizon is the center of the sliding region of the
        candidate footsteps (the last one is held when the plan ends). Reference version; the
        control loop uses the cached closed form of :class:`_PlanCache`.
        """
        starts = plan.landing_times_s[1:] - t_s
        ends = plan.ds_end_times_s[1:] - t_s
        ramps = ramp_tail_integral(self.eta, self.horizon_s, starts, ends)
        increments = plan.positions_in_world[1:] - plan.positions_in_world[:-1]
        return plan.positions_in_world[0] * self._decay_horizon + ramps @ increments

    def prepare(self, plan: FootstepPlan, t_s: float | None = None) -> None:
        """Build now what the first tick of this plan object would otherwise pay for.

        The plan cache with its anticipative-tail sums and, for a plan with yaws, its kind
        and either the rotated plan's cache (one common yaw) or the coupled QP's per-plan data
        (different yaws) with the kinematic bounds of the F its ticks meet. The gait generator
        node calls it when the candidate timing comes, while the STA node works on it: a
        landing tick then costs about what the others do. Another plan given to solve is
        prepared there, as before; only one plan is kept prepared.

        With t_s, the plan's tick at t_s is prepared too: what of its QPs does not depend on
        the state (the matrices, the linear costs, the coupled QP's working-set guess) is
        built and handed to the solver, which forms its side of the problem (and factorizes the
        guessed working set); solve(t_s, plan, state) with this plan object then writes the
        bounds the state gives and solves, to the same bits as an unprepared tick. Any other
        call of solve or prepare drops it.
        """
        self._prepared_tick = None
        prepared = self._prepared
        if prepared is not None and prepared[0] is plan and prepared[1] is self._cache:
            if t_s is not None:
                self._prepare_tick(t_s, plan)
            return  # its cache is still the one in use: nothing more to build
        given = plan
        kind = 0.0 if plan.yaws_in_world_rad is None else self._kind_of(plan)
        if kind is not None and kind != 0.0:
            plan = self._turned_plan(plan, kind)
        if kind is None and self._coupled is None:
            self._coupled = _CoupledStructure(self)
        cache = self._plan_cache(plan)
        # the ticks of this plan: from its support's touch-down to the next landing (STA moves
        # them by a few periods at most: what is not prepared is computed at the tick)
        times = plan.landing_times_s.tolist()
        ends = [t + self.horizon_s for t in times[1:3]]
        firsts = range(
            bisect_left(cache.landings, ends[0] - 1e-12), bisect_left(cache.landings, ends[-1]) + 1
        )
        for first in firsts:
            cache.tail_suffix(first)
        if kind is None:
            turning = cache.turning(self)
            for f_in in {min(max(first - 1, 0), self._capacity) for first in firsts}:
                turning.kinematic_bounds(f_in)
        self._prepared = (given, cache)
        if t_s is not None:
            self._prepare_tick(t_s, given)

    def _prepare_tick(self, t_s: float, plan: FootstepPlan) -> None:
        """The tick at t_s up to the state: its QPs' matrices and costs handed to the solver.

        The coupled QP with its working-set guess; the per-axis QPs (a straight plan, or the
        one-yaw plan turned into its footsteps' frame, as solve turns it) with DAQP's own
        warm start. Nothing is kept when a backend cannot prepare.
        """
        kind = 0.0 if plan.yaws_in_world_rad is None else self._kind_of(plan)
        if kind is None:
            f_in, cache = self._coupled_matrix(t_s, plan)
            structure = self._coupled
            guess = structure.guess(t_s, cache.landings, f_in)
            if structure.backend.prepare(cache.turning(self).f, structure.a, working_set=guess):
                self._prepared_tick = (t_s, plan, structure, cache, f_in)
            return
        if kind != 0.0:
            plan = self._turned_plan(plan, kind)
        f_in, cache = self._axes_matrix(t_s, plan)
        backends = self._backends
        if all(backend.prepare(cache.f[axis], self._a) for axis, backend in enumerate(backends)):
            self._prepared_tick = (t_s, plan, backends, cache, f_in)

    def _take_prepared(
        self, t_s: float, plan: FootstepPlan, owner: object
    ) -> tuple[float, FootstepPlan, object, _PlanCache, int] | None:
        """The prepared tick if it is this one (t_s, plan, handed to owner), else None.

        Taken or not, it is dropped: a tick's solve uses it at most once.
        """
        prepared, self._prepared_tick = self._prepared_tick, None
        if prepared is None or prepared[0] != t_s or prepared[1] is not plan:
            return None
        return prepared if prepared[2] is owner else None

    def _kind_of(self, plan: FootstepPlan) -> float | None:
        """common_yaw of the plan, memoized for the last plan object given."""
        kind = self._yaw_kind
        if kind is None or kind[0] is not plan:
            kind = self._yaw_kind = (plan, common_yaw(plan))
        return kind[1]

    def _turned_plan(self, plan: FootstepPlan, yaw_rad: float) -> FootstepPlan:
        """The plan in the frame of its footsteps' common yaw (memoized for the last one)."""
        turned = self._turned
        if turned is None or turned[0] is not plan:
            c, s = math.cos(yaw_rad), math.sin(yaw_rad)
            local = plan.positions_in_world @ np.array([[c, -s], [s, c]])  # R^T p, per row
            rotated = FootstepPlan(local, plan.sides, plan.landing_times_s, plan.ds_end_times_s)
            turned = self._turned = (plan, rotated, yaw_rad)
        return turned[1]

    def _plan_cache(self, plan: FootstepPlan) -> _PlanCache:
        cache = self._cache
        if cache is None or cache.plan is not plan:
            cache = self._cache = _PlanCache(plan, self)
        return cache

    # --- one iteration ------------------------------------------------------------------------
    def _ramps_at(self, t_s: float, cache: _PlanCache, out: np.ndarray) -> None:
        """sigma_j at the horizon's samples into out (C, k): each ramp's progress, in [0, 1]."""
        np.subtract(self._samples_column, cache.starts - t_s, out=out)
        np.multiply(out, cache.inv_width, out=out)
        np.minimum(out, 1.0, out=out)
        np.maximum(out, 0.0, out=out)

    def build(
        self, t_s: float, plan: FootstepPlan, state: np.ndarray
    ) -> tuple[AxisProblem, AxisProblem, int]:
        """Build both axes' QPs at time t_s for the plan and the LIP state (2, 3).

        Returns the x and y problems and F, the number of footsteps inside the horizon. The
        problems' arrays are buffers of this object, overwritten by the next call. This is the
        hot path: every numpy call costs microseconds, so it makes few.
        """
        self._prepared_tick = None  # its matrix is about to be overwritten
        f_in, cache = self._axes_matrix(t_s, plan)
        return self._axes_bounds(t_s, cache, f_in, state)

    def _axes_matrix(self, t_s: float, plan: FootstepPlan) -> tuple[int, _PlanCache]:
        """Write what of the per-axis QPs at t_s does not depend on the state; F and the cache.

        The footstep block of A (sigma) and the kinematic bounds. F is returned uncapped.
        """
        c = self._c
        horizon_end = t_s + self.horizon_s
        cache = self._plan_cache(plan)
        f_in = max(bisect_left(cache.landings, horizon_end - 1e-12) - 1, 0)
        if f_in > self._capacity:
            self._build_structure(f_in + 1)
            cache = self._plan_cache(plan)

        # sigma_j at the samples (j = 0..cap+1) and the footstep block of the ZMP rows
        self._ramps_at(t_s, cache, cache.sigma_block)
        sigma = self._sigma
        np.subtract(sigma[:, 2:], sigma[:, 1:-1], out=self._a_footsteps)

        lower, upper = self._lower, self._upper
        kin = c + 1
        lower[:, kin:] = cache.kin_lower
        upper[:, kin:] = cache.kin_upper
        if f_in < self._capacity:
            lower[:, kin + f_in :] = -INFINITE_BOUND  # footsteps beyond the horizon are free
            upper[:, kin + f_in :] = INFINITE_BOUND
        return f_in, cache

    def _axes_bounds(
        self, t_s: float, cache: _PlanCache, f_in: int, state: np.ndarray
    ) -> tuple[AxisProblem, AxisProblem, int]:
        """The bounds of the per-axis QPs at t_s that the state gives, and the problems."""
        c = self._c
        sigma = self._sigma
        ox, oy = float(state[0, 2]), float(state[1, 2])
        (px0, py0), (px1, py1) = cache.realized
        # region center relative to the ZMP, with footsteps relative to x_f^0:
        # (x^{-1} - o)(1 - sigma_0) + (x^0 - o) sigma_0 + sum_j x'_j (sigma_j - sigma_{j+1})
        lower, upper = self._lower, self._upper
        zmp_lower = lower[:, 1 : c + 1]
        np.multiply(cache.increment_0, sigma[:, 0], out=zmp_lower)
        zmp_lower += ((px0 - ox - self._half_zmp[0, 0],), (py0 - oy - self._half_zmp[1, 0],))
        np.add(zmp_lower, cache.zmp_width, out=upper[:, 1 : c + 1])

        tail_x, tail_y = cache.tail(t_s, t_s + self.horizon_s)
        decay = self._decay_horizon
        inv_eta = 1.0 / self.eta
        lower[0, 0] = upper[0, 0] = (
            float(state[0, 0]) + float(state[0, 1]) * inv_eta - ox - (tail_x - ox * decay)
        )
        lower[1, 0] = upper[1, 0] = (
            float(state[1, 0]) + float(state[1, 1]) * inv_eta - oy - (tail_y - oy * decay)
        )

        f = cache.f
        return (
            AxisProblem(f[0], self._a, lower[0], upper[0], ox, px1),
            AxisProblem(f[1], self._a, lower[1], upper[1], oy, py1),
            min(f_in, cache.num_steps),
        )  # a standing footstep is no step

    def solve(self, t_s: float, plan: FootstepPlan, state: np.ndarray) -> MpcSolution:
        """Run one IS-MPC iteration at time t_s [s] for the LIP state (2, 3).

        A straight plan is solved per axis; a plan with yaws as the module docstring says.
        """
        if plan.yaws_in_world_rad is not None:
            kind = self._kind_of(plan)
            if kind is None:
                return self.solve_coupled(t_s, plan, state)
            if kind != 0.0:
                return self._solve_turned(t_s, plan, state, kind)
        return self._solve_axes(t_s, plan, state)

    def _solve_axes(self, t_s: float, plan: FootstepPlan, state: np.ndarray) -> MpcSolution:
        cpu = time.thread_time()
        started = time.perf_counter()
        backends = self._backends
        prepared = self._take_prepared(t_s, plan, backends)
        if prepared is not None:
            px, py, f_in = self._axes_bounds(t_s, prepared[3], prepared[4], state)
            built = time.perf_counter()
            rx = backends[0].solve_prepared(px.lower, px.upper)
            ry = backends[1].solve_prepared(py.lower, py.upper) if rx.found else rx
        else:
            px, py, f_in = self.build(t_s, plan, state)
            built = time.perf_counter()
            rx = backends[0].solve(px.f, px.a, px.lower, px.upper)
            ry = backends[1].solve(py.f, py.a, py.lower, py.upper) if rx.found else rx
        solved = time.perf_counter()
        cpu = time.thread_time() - cpu
        zmp_origin = (px.zmp_origin_m, py.zmp_origin_m)
        footstep_origin = (px.footstep_origin_m, py.footstep_origin_m)
        if not (rx.found and ry.found):
            status = f"x: {rx.status}" if not rx.found else f"y: {ry.status}"
            return MpcSolution(
                False,
                status,
                f_in,
                None,
                zmp_origin,
                footstep_origin,
                self._c,
                self._delta,
                built - started,
                solved - built,
                cpu,
                prepared is not None,
            )
        return MpcSolution(
            True,
            "optimal",
            f_in,
            (rx.x, ry.x),
            zmp_origin,
            footstep_origin,
            self._c,
            self._delta,
            built - started,
            solved - built,
            cpu,
            prepared is not None,
        )

    # --- turning -----------------------------------------------------------------------------
    def _solve_turned(
        self, t_s: float, plan: FootstepPlan, state: np.ndarray, yaw_rad: float
    ) -> MpcSolution:
        """Every footstep at yaw theta: the per-axis QPs in the footsteps' frame, rotated back."""
        rotated = self._turned_plan(plan, yaw_rad)
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        state_local = np.array([c * state[0] + s * state[1], -s * state[0] + c * state[1]])
        solution = self._solve_axes(t_s, rotated, state_local)
        sol = solution._solutions
        back = None
        if sol is not None:
            back = (c * sol[0] - s * sol[1], s * sol[0] + c * sol[1])
        (zx, zy), (fx, fy) = solution._zmp_origin, solution._footstep_origin
        return MpcSolution(
            solution.found,
            solution.status,
            solution.num_footsteps_in_horizon,
            back,
            (c * zx - s * zy, s * zx + c * zy),
            (c * fx - s * fy, s * fx + c * fy),
            self._c,
            self._delta,
            solution.build_time_s,
            solution.solve_time_s,
            solution.cpu_time_s,
            solution.prepared,
        )

    def build_coupled(
        self, t_s: float, plan: FootstepPlan, state: np.ndarray
    ) -> tuple[CoupledProblem, int]:
        """Build the coupled QP of a turning plan at t_s for the LIP state (2, 3).

        Returns the problem and F. Its arrays are buffers of this object, overwritten by the
        next call. The hot path of a turning walk: a dozen numpy calls, each writing a whole
        block of the problem through a view prepared once (_CoupledStructure); what depends on
        the plan only (each footstep's cos and sin, the kinematic rows) is in _TurningData.
        The matrix and the bounds are written apart (_coupled_matrix, _coupled_bounds): only
        the bounds depend on the state, and a prepared tick writes them alone.
        """
        self._prepared_tick = None  # its matrix is about to be overwritten
        f_in, cache = self._coupled_matrix(t_s, plan)
        return self._coupled_bounds(t_s, cache, f_in, state)

    def _coupled_matrix(self, t_s: float, plan: FootstepPlan) -> tuple[int, _PlanCache]:
        """Write what of the coupled QP at t_s does not depend on the state; F and the cache.

        A and the kinematic bounds go into the structure's buffers, sigma and the ramps'
        product into its rows. F is returned uncapped.
        """
        horizon_end = t_s + self.horizon_s
        cache = self._plan_cache(plan)
        f_in = max(bisect_left(cache.landings, horizon_end - 1e-12) - 1, 0)
        if f_in > self._capacity:
            self._build_structure(f_in + 1)
            cache = self._plan_cache(plan)
        structure = self._coupled
        if structure is None:
            structure = self._coupled = _CoupledStructure(self)
        turning = cache.turning(self)

        # sigma_j at the samples, as build computes them (a contiguous block: ufuncs writing
        # through a strided view of it took half as long again)
        sigma = structure.sigma[:, : turning.ramps.shape[0] - 1]
        self._ramps_at(t_s, cache, sigma)

        # one product gives, per sample, M^T = [[mc, ms], [-ms, mc]] (M = (1 - sigma) R_{j-1}
        # + sigma R_j: sigma-weighted sums of the footsteps' cos and sin), the region center
        # relative to the ZMP but for the footstep variables' share, and that share's
        # weights negated, W'_j = sigma_{j+1} - sigma_j (footstep variable j is footstep j + 1);
        # the ramps' first row is the constant term. The center columns are written again
        # by _coupled_bounds, with the state's ZMP; the others do not depend on it.
        self._ramps_product(structure, turning)

        # ZMP rows: M^T (z_k - o - c_k), z_k - o = L Xdot, c_k's footstep share -W' X_f: with
        # each axis' columns together (velocities, then footsteps), every entry of the ZMP
        # rows is M^T[r, q] at its sample times [L | W'][k, column]: one product over a 4-D
        # view (row axis, sample, column axis, column)
        np.copyto(structure.weights_in_g, structure.minus_weights)
        np.multiply(structure.rotation_4d, structure.g_4d, out=structure.zmp_block)
        structure.bounds[:, structure.kin_rows] = turning.kinematic_bounds(f_in)
        return f_in, cache

    @staticmethod
    def _ramps_product(structure: _CoupledStructure, turning: _TurningData) -> None:
        """The structure's rows: sigma times the ramps, plus their constant row."""
        ramps = turning.ramps
        sigma = structure.sigma[:, : ramps.shape[0] - 1]
        rows = structure.rows
        np.matmul(sigma, ramps[1:], out=rows)
        np.add(rows, ramps[0], out=rows)

    def _coupled_bounds(
        self, t_s: float, cache: _PlanCache, f_in: int, state: np.ndarray
    ) -> tuple[CoupledProblem, int]:
        """The bounds of the coupled QP at t_s that the state gives, and the problem.

        The ZMP rows' bounds (the region centers relative to the state's ZMP) and the
        stability equalities; A, sigma and the kinematic bounds are _coupled_matrix's.
        """
        structure = self._coupled
        turning = cache.turning(self)
        ox, oy = float(state[0, 2]), float(state[1, 2])
        (px0, py0), _ = cache.realized
        ramps = turning.ramps
        ramps[0, 4] = px0 - ox
        ramps[0, 5] = py0 - oy
        self._ramps_product(structure, turning)  # the same rows, the centers from this ZMP

        # bounds M^T c_k -+ s^2 d_z / 2 (M^T M = s^2 I)
        center, half, scale2 = structure.center, structure.half, structure.scale2
        np.einsum("krj,kj->rk", structure.rotation, structure.center_rows, out=center)
        cos_sin, squares = structure.cos_sin, structure.squares  # s^2 = mc^2 + ms^2
        np.multiply(cos_sin, cos_sin, out=squares)
        np.add(structure.cos_squared, structure.sin_squared, out=scale2)
        np.multiply(structure.half_zmp, scale2, out=half)
        bounds = structure.bounds
        np.subtract(center, half, out=structure.zmp_lower)
        np.add(center, half, out=structure.zmp_upper)

        tail_x, tail_y = cache.tail(t_s, t_s + self.horizon_s)
        decay = self._decay_horizon
        inv_eta = 1.0 / self.eta
        bounds[0, 0] = bounds[1, 0] = (
            float(state[0, 0]) + float(state[0, 1]) * inv_eta - ox - (tail_x - ox * decay)
        )
        bounds[0, 1] = bounds[1, 1] = (
            float(state[1, 0]) + float(state[1, 1]) * inv_eta - oy - (tail_y - oy * decay)
        )
        return (
            CoupledProblem(
                turning.f, structure.a, bounds[0], bounds[1], (ox, oy), cache.realized[1]
            ),
            min(f_in, cache.num_steps),
        )

    def solve_coupled(self, t_s: float, plan: FootstepPlan, state: np.ndarray) -> MpcSolution:
        """One IS-MPC iteration as one QP over both axes (what solve runs for a turning plan).

        Any plan may be given: for a straight one it is the per-axis QPs stacked. The solver
        starts from the previous tick's active rows moved with the horizon (_CoupledStructure.
        guess): the same solution, to the solver's tolerance, in fewer iterations. A tick that
        prepare(plan, t_s) made ready (this plan object, this t_s) writes the bounds only and
        has the solver finish (MpcSolution.prepared); the solution is the same to the bit.
        """
        cpu = time.thread_time()
        started = time.perf_counter()
        prepared = self._take_prepared(t_s, plan, self._coupled)
        if prepared is not None:
            _, _, structure, cache, f_in = prepared
            problem, f_in = self._coupled_bounds(t_s, cache, f_in, state)
            built = time.perf_counter()
            result = structure.backend.solve_prepared(problem.lower, problem.upper)
        else:
            problem, f_in = self.build_coupled(t_s, plan, state)
            structure = self._coupled
            cache = self._cache
            guess = structure.guess(t_s, cache.landings, f_in)
            built = time.perf_counter()
            result = structure.backend.solve(
                problem.f, problem.a, problem.lower, problem.upper, working_set=guess
            )
        solved = time.perf_counter()
        cpu = time.thread_time() - cpu
        solutions = None
        if result.found:
            structure.remember(t_s, cache.landings)
            c, cap = self._c, self._capacity
            x = result.x
            solutions = (x[: c + cap], x[c + cap :])  # each axis' variables together
        else:
            structure.forget()
        return MpcSolution(
            result.found,
            "optimal" if result.found else f"xy: {result.status}",
            f_in,
            solutions,
            problem.zmp_origin_m,
            tuple(problem.footstep_origin_m),
            self._c,
            self._delta,
            built - started,
            solved - built,
            cpu,
            prepared is not None,
        )


def common_yaw(plan: FootstepPlan) -> float | None:
    """The yaw every footstep of the plan shares [rad] (0.0 when straight), None if they differ."""
    yaws = plan.yaws_in_world_rad
    if yaws is None:
        return 0.0
    values = yaws.tolist()  # a dozen floats: cheaper compared in Python than with numpy
    first = values[0]
    return first if all(value == first for value in values) else None


class CoupledProblem(NamedTuple):
    """The coupled QP of a turning plan: min 1/2 x'Hx + f'x, lower <= A x <= upper.

    x = (ZMP velocities x (C) [m/s], footsteps x (cap) [m], ZMP velocities y (C), footsteps y
    (cap); footsteps relative to `footstep_origin_m`): each axis' variables as its per-axis QP
    has them. Rows: the x and y stability equalities, the ZMP rows along the
    region's first axis (C), along its second (C), the kinematic rows along the previous
    footstep's x axis (cap), along its y axis (cap). The ZMP rows are relative to `zmp_origin_m`.
    """

    f: np.ndarray
    a: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    zmp_origin_m: tuple[float, float]
    footstep_origin_m: tuple[float, float]


class _CoupledStructure:
    """The coupled QP's matrix, bounds, views of their blocks and backend (built once).

    Rows: 2 stability equalities, the ZMP rows along the region's first axis (C) and second
    axis (C), the kinematic rows (2 cap). Columns: per axis (x, then y) its ZMP velocities (C)
    and footsteps (cap), as in the per-axis QPs. The ZMP rows are written each tick through
    one 4-D view (row axis, sample, column axis, column), so that one product fills both axes;
    the stability rows never change and the kinematic rows change with the plan only.
    """

    def __init__(self, mpc: IsMpc) -> None:
        c, cap = mpc._c, mpc._capacity
        width = c + cap  # one axis' columns
        n = 2 * width
        m = 2 + 2 * c + 2 * cap
        a = np.zeros((m, n))
        a[0, :c] = mpc.stability_row
        a[1, width : width + c] = mpc.stability_row
        self.a = a
        zmp = slice(2, 2 + 2 * c)
        self.zmp_block = _view(a[zmp], (2, c, 2, width))
        #: per sample k: [L | W'] (L = delta tril: ZMP from the velocities; W' set per tick)
        self.g = np.zeros((c, width))
        self.g[:, :c] = mpc._delta * np.tril(np.ones((c, c)))
        self.weights_in_g = self.g[:, c:]
        #: lower (row 0) and upper (row 1) bounds of every row
        self.bounds = np.zeros((2, m))
        zmp_bounds = _view(self.bounds[:, zmp], (2, 2, c))
        self.zmp_lower, self.zmp_upper = zmp_bounds[0], zmp_bounds[1]
        self.kin_rows = slice(2 + 2 * c, m)
        #: per sample: M^T's two rows (mc, ms, -ms, mc), the region center (x, y) but for the
        #: footstep variables' share, relative to the ZMP, and that share's weights negated
        self.rows = np.zeros((c, 6 + cap))
        self.rotation = _view(self.rows[:, :4], (c, 2, 2))
        #: M^T[r, q] of sample k at [r, k, q, None], [L | W'] at [None, k, None, column]
        self.rotation_4d = self.rotation.transpose(1, 0, 2)[:, :, :, None]
        self.g_4d = self.g[None, :, None, :]
        self.center_rows = self.rows[:, 4:6]
        self.minus_weights = self.rows[:, 6:]
        self.cos_sin = self.rows[:, :2]  # (mc, ms)
        self.squares = np.zeros((c, 2))
        self.cos_squared, self.sin_squared = self.squares[:, 0], self.squares[:, 1]
        #: per sample: sigma_j (the ramps of _TurningData.ramps but its constant row)
        self.sigma = np.zeros((c, cap + 2))
        self.center = np.zeros((2, c))
        self.half = np.zeros((2, c))
        self.scale2 = np.zeros(c)
        self.half_zmp = mpc._half_zmp.copy()  # (2, 1)
        axis = np.concatenate([np.ones(c), np.full(cap, mpc.config.footstep_weight)])
        hessian = 2.0 * np.concatenate([axis, axis])
        self.backend = make_backend(mpc.backend_name, hessian, m, num_equalities=2)
        #: the turning data whose kinematic block A holds
        self.kinematics_of: _TurningData | None = None
        # the kinematic block's entries (the rest of it is zero for every plan): per footstep
        # variable j, the rows (j, cap + j) of footstep j + 1 read in footstep j's frame
        rows, cols = [], []
        kin, col_x, col_y = 2 + 2 * c, c, width + c
        for j in range(cap):
            for r, q in ((kin + j, col_x + j), (kin + j, col_y + j)):
                rows.append(r)
                cols.append(q)
            for r, q in ((kin + cap + j, col_x + j), (kin + cap + j, col_y + j)):
                rows.append(r)
                cols.append(q)
            if j:
                for r, q in (
                    (kin + j, col_x + j - 1),
                    (kin + j, col_y + j - 1),
                    (kin + cap + j, col_x + j - 1),
                    (kin + cap + j, col_y + j - 1),
                ):
                    rows.append(r)
                    cols.append(q)
        self.kin_entries = np.ravel_multi_index((np.array(rows), np.array(cols)), a.shape)
        self._flat = a.reshape(-1)
        # the working set of the last solution, for the next tick's guess
        self._c, self._cap, self._delta = c, cap, mpc._delta
        self._previous: tuple[float, list[float]] | None = None
        self._codes = np.zeros(m + 1, dtype=np.int32)  # the last one: an inactive sentinel
        self._moves: dict[tuple[int, int, int], np.ndarray] = {}
        self._guess = np.zeros(m, dtype=np.int32)
        self._weight_columns: dict[int, list[list[float]]] = {}

    def weight_columns(self, k: int) -> list[list[float]]:
        """Per ramp i < k, the weights' columns of _TurningData.ramps (memoized per k)."""
        columns = self._weight_columns.get(k)
        if columns is None:
            cap = self._cap
            columns = []
            for i in range(k):
                row = [0.0] * cap
                if 0 <= i - 2 < cap:
                    row[i - 2] = 1.0
                if 0 <= i - 1 < cap:
                    row[i - 1] = -1.0
                columns.append(row)
            self._weight_columns[k] = columns
        return columns

    def set_kinematics(self, values: np.ndarray) -> None:
        """Write the kinematic block's entries (in the order of kin_entries)."""
        self._flat[self.kin_entries] = values

    def remember(self, t_s: float, landings: list[float]) -> None:
        """Keep the rows active at the solution just found (tick t_s, the plan's landings)."""
        codes = self.backend.working_set(out=self._codes[:-1])
        self._previous = None if codes is None else (t_s, landings)

    def forget(self) -> None:
        """No guess for the next tick (the last solve failed)."""
        self._previous = None

    def guess(self, t_s: float, landings: list[float], f_in: int) -> np.ndarray | None:
        """The previous solution's active rows moved to the tick t_s, or None.

        The horizon has slid by s samples: ZMP row k now is the previous row k + s (the last s
        rows take the previous last one's state, as the terminal sample's row is usually
        active); footstep variable j is the previous j + landed (the footsteps landed since,
        counted from the landing times), the new last ones inactive, and so are the rows of
        footsteps beyond the horizon. Only the solver's starting point depends on it.
        """
        previous = self._previous
        if previous is None:
            return None
        t_prev, landings_prev = previous
        shift = round((t_s - t_prev) / self._delta)
        if not 0 <= shift < self._c:
            return None
        landed = bisect_left(landings_prev, landings[0] - 0.5 * self._delta)
        key = (shift, landed, f_in)
        index = self._moves.get(key)
        if index is None:
            if len(self._moves) > 64:  # irregular ticks: keep the memo small
                self._moves.clear()
            index = self._moves[key] = self._move(shift, landed, f_in)
        # the indexes are in range by construction: "clip" spares take's buffered copy
        return np.take(self._codes, index, out=self._guess, mode="clip")

    def _move(self, shift: int, landed: int, f_in: int) -> np.ndarray:
        """Where guess reads each row in the previous codes (index m: the inactive sentinel)."""
        c, cap = self._c, self._cap
        m = 2 + 2 * c + 2 * cap
        index = [0, 1] + [m] * (m - 2)
        keep = max(min(cap - landed, f_in), 0)
        for axis in range(2):
            zmp = 2 + axis * c
            for k in range(c):
                index[zmp + k] = zmp + min(k + shift, c - 1)
            kin = 2 + 2 * c + axis * cap
            for j in range(keep):
                index[kin + j] = kin + j + landed
        return np.array(index, dtype=np.intp)


def _view(array: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """array reshaped without a copy (writing to the result writes to array)."""
    view = array.reshape(shape)
    if not np.shares_memory(view, array):  # pragma: no cover - the layouts above allow it
        raise AssertionError("reshape copied")
    return view


class _TurningData:
    """What the coupled QP needs of a turning plan beyond _PlanCache (built once per plan)."""

    def __init__(self, plan: FootstepPlan, cache: _PlanCache, mpc: IsMpc) -> None:
        # built at every landing of a turning walk: small Python lists, one array each
        cap = mpc._capacity
        structure = mpc._coupled
        yaws = plan.yaws_rad.tolist()
        k = cache.sigma_block.shape[1]  # ramps 0..k-1, from footstep row i to row i + 1
        used = yaws[: max(k, cap) + 1]  # the rows the ramps and the kinematic rows read
        cos = [math.cos(y) for y in used]
        sin = [math.sin(y) for y in used]
        # the rows of _CoupledStructure.rows at a sample: the constant row + sum_i sigma_i
        # ramps_i (see build_coupled); the center columns: sigma_0 (x^0 - x^{-1}) and the
        # constant row's (x^{-1} - o, set per tick);
        # the weights' columns: W'_j = sigma_{j+2} - sigma_{j+1} (ramps beyond k are 0)
        weights = structure.weight_columns(k)
        # row 0: the constant term (cos, sin of footstep -1; its center columns set per tick)
        flat: list[float] = [cos[0], sin[0], -sin[0], cos[0], 0.0, 0.0] + [0.0] * cap
        for i in range(k):
            dc, ds = cos[i + 1] - cos[i], sin[i + 1] - sin[i]
            flat += (dc, ds, -ds, dc, 0.0, 0.0)
            flat += weights[i]
        flat[10 + cap], flat[11 + cap] = cache.increments[0]  # ramp 0's center columns
        #: (1 + k, 6 + cap): the constant row, then ramp i's row (times sigma_i)
        self.ramps = np.array(flat).reshape(k + 1, 6 + cap)
        # kinematic rows: footstep j (variable j - 1) in the frame of footstep j - 1 (row j)
        last = len(yaws) - 1
        values: list[float] = []
        for j in range(cap):
            r = min(j + 1, last)
            cp, sp = cos[r], sin[r]
            values += (cp, sp, -sp, cp)
            if j:
                values += (-cp, -sp, sp, -cp)
        self.kin_values = np.array(values)
        structure.set_kinematics(self.kin_values)  # refreshed when another plan's are in A
        hkx, hky = mpc._half_kin[0, 0], mpc._half_kin[1, 0]
        ell = mpc.config.foot_separation_m
        num_ramps = len(cache.landings)
        take = min(num_ramps - 1, cap)
        nominal_y = [s * ell for s in plan.sides[2 : 2 + take].tolist()] + [0.0] * (cap - take)
        lower = [-hkx] * cap + [v - hky for v in nominal_y]
        upper = [hkx] * cap + [v + hky for v in nominal_y]
        standing = num_ramps - 2
        if cache.num_steps < num_ramps - 1 and standing < cap:
            dx, dy = cache.increments[standing + 1]
            r = min(standing + 1, last)
            cp, sp = cos[r], sin[r]
            lower[standing] = upper[standing] = cp * dx + sp * dy
            lower[cap + standing] = upper[cap + standing] = cp * dy - sp * dx
        self._kin_bounds = np.array([lower, upper])
        self._kin_by_f_in: dict[int, np.ndarray] = {}
        self._cap = cap
        self.f = cache.f.reshape(-1)  # the per-axis linear costs, x then y

    def kinematic_bounds(self, f_in: int) -> np.ndarray:
        """Lower (row 0) and upper (row 1) bounds of the kinematic rows with F = f_in.

        Footsteps beyond the horizon are free. Memoized per F.
        """
        bounds = self._kin_by_f_in.get(f_in)
        if bounds is None:
            cap = self._cap
            bounds = self._kin_by_f_in[f_in] = self._kin_bounds.copy()
            for first in (f_in, cap + f_in):
                bounds[0, first : first - f_in + cap] = -INFINITE_BOUND
                bounds[1, first : first - f_in + cap] = INFINITE_BOUND
        return bounds


class _PlanCache:
    """What IS-MPC needs of a plan that does not change from tick to tick."""

    def __init__(self, plan: FootstepPlan, mpc: IsMpc) -> None:
        # small per-footstep quantities are computed on Python lists: for a dozen footsteps
        # that is cheaper than numpy calls, and this runs at every landing
        self.plan = plan
        cap = mpc.max_footsteps
        cfg = mpc.config
        c = mpc._c
        self.eta = mpc.eta
        self.horizon_s = mpc.horizon_s
        self._decay_horizon = mpc._decay_horizon
        landings = self.landings = plan.landing_times_s[1:].tolist()  # ramps j = 0..N
        ds_ends = self.ds_ends = plan.ds_end_times_s[1:].tolist()
        self.t_ref = landings[0]
        widths = self.widths = [max(e - s, 1e-12) for s, e in zip(landings, ds_ends)]
        num_ramps = len(landings)
        k = min(num_ramps, cap + 2)
        self.starts = plan.landing_times_s[1 : k + 1]
        self.inv_width = np.array([1.0 / w for w in widths[:k]])
        if k < cap + 2:
            mpc._sigma[:, k:] = 0.0
        self.sigma_block = mpc._sigma[:, :k]

        pos = self.positions = plan.positions_in_world.tolist()
        self.realized = (pos[0], pos[1])
        self.increments = [(b[0] - a[0], b[1] - a[1]) for a, b in zip(pos[:-1], pos[1:])]
        hzx, hzy = mpc._half_zmp[0, 0], mpc._half_zmp[1, 0]
        self.increment_0 = np.array([[self.increments[0][0]], [self.increments[0][1]]])
        self.zmp_width = np.array([[2.0 * hzx], [2.0 * hzy]])

        # kinematic bounds on x'_j - x'_{j-1} (x'_0 = 0): [side ell in y] -+ d_a / 2, and the
        # linear cost -2 mu x_hat' of the footsteps (relative to x^0), padded with the last one
        take = min(num_ramps - 1, cap)
        hkx, hky = mpc._half_kin[0, 0], mpc._half_kin[1, 0]
        ell = cfg.foot_separation_m
        nominal_y = [s * ell for s in plan.sides[2 : 2 + take].tolist()] + [0.0] * (cap - take)
        self.kin_lower = np.array([[-hkx] * cap, [v - hky for v in nominal_y]])
        self.kin_upper = np.array([[hkx] * cap, [v + hky for v in nominal_y]])
        x1, y1 = pos[1]
        #: candidates that are steps; a standing footstep (the last candidate) is not one
        self.num_steps = plan.num_steps
        standing = num_ramps - 2  # its variable's index, when there is one
        if self.num_steps < num_ramps - 1 and standing < cap:
            # fixed where the plan has it relative to the footstep before it: an equality on
            # the kinematic row x'_N - x'_{N-1}
            step = self.increments[standing + 1]
            self.kin_lower[:, standing] = step
            self.kin_upper[:, standing] = step
        weight = -2.0 * cfg.footstep_weight
        cand = [pos[2 + i] if i < take else pos[1 + take] for i in range(cap)]
        zeros = [0.0] * c
        self.f = np.array(
            [
                zeros + [weight * (p[0] - x1) for p in cand],
                zeros + [weight * (p[1] - y1) for p in cand],
            ]
        )
        self._suffix: dict[int, tuple[float, float]] = {}
        self._turning: _TurningData | None = None

    def turning(self, mpc: IsMpc) -> _TurningData:
        """The coupled QP's per-plan data (built at the first coupled tick of the plan)."""
        structure = mpc._coupled
        if self._turning is None:
            self._turning = _TurningData(self.plan, self, mpc)
            structure.kinematics_of = self._turning
        elif structure.kinematics_of is not self._turning:  # another plan's are in A
            structure.set_kinematics(self._turning.kin_values)
            structure.kinematics_of = self._turning
        return self._turning

    def tail_suffix(self, first: int) -> tuple[float, float]:
        """sum_{j >= first} e^{-eta (s_j - t_ref)} K_j (x^j - x^{j-1}) for both axes.

        K_j = (1 - e^{-eta w_j}) / (eta w_j) is what a ramp of width w_j wholly beyond the
        horizon contributes, per unit of e^{-eta (s_j - t)}. Memoized per plan.
        """
        cached = self._suffix.get(first)
        if cached is not None:
            return cached
        eta, t_ref = self.eta, self.t_ref
        acc_x = acc_y = 0.0
        for j in range(first, len(self.landings)):
            w = self.widths[j]
            weight = math.exp(-eta * (self.landings[j] - t_ref)) * (
                -math.expm1(-eta * w) / (eta * w)
            )
            inc = self.increments[j]
            acc_x += weight * inc[0]
            acc_y += weight * inc[1]
        self._suffix[first] = (acc_x, acc_y)
        return acc_x, acc_y

    def tail(self, t_s: float, horizon_end_s: float) -> tuple[float, float]:
        """Anticipative tail c~ (world frame) at t_s, both axes."""
        eta = self.eta
        decay = self._decay_horizon
        first_beyond = bisect_left(self.landings, horizon_end_s)  # ramps starting after T_c
        complete = min(bisect_right(self.ds_ends, horizon_end_s), first_beyond)  # over by T_c
        base = self.positions[complete]
        tx, ty = decay * base[0], decay * base[1]
        for j in range(complete, first_beyond):  # the ramp straddling T_c, if any
            start = self.landings[j] - t_s
            end = self.ds_ends[j] - t_s
            g = (
                decay * (self.horizon_s - start + 1.0 / eta) - math.exp(-eta * end) / eta
            ) / self.widths[j]
            inc = self.increments[j]
            tx += g * inc[0]
            ty += g * inc[1]
        scale = math.exp(eta * (t_s - self.t_ref))
        sx, sy = self.tail_suffix(first_beyond)
        return tx + scale * sx, ty + scale * sy

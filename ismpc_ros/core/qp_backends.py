"""QP backends: DAQP's own interface (a persistent, warm-started workspace), or qpsolvers.

Every backend solves

    min 1/2 x' H x + f' x   s.t.  lower[:b] <= x[:b] <= upper[:b]       (b = num_bounds)
                                  lower[b:] <= A x <= upper[b:]

where H is diagonal and fixed at construction and the first `num_equalities` rows of A are
equalities (lower == upper). IS-MPC's QPs have no simple bounds and one equality row (the
stability constraint); the DCM baseline's (dcm_sta.py) bounds all five variables and has two
equality rows.
"""

from __future__ import annotations

import time
from typing import NamedTuple, Protocol

import numpy as np

from .errors import SolverError

#: bounds at or beyond this magnitude are treated as absent
INFINITE_BOUND = 1e30

#: every qp_backend name, with the qpsolvers solver it runs (None: DAQP's own interface);
#: the choices of the qp_backend parameter and what make_backend builds
BACKENDS: dict[str, str | None] = {
    "daqp": None,
    "piqp": "piqp",
    "quadprog": "quadprog",
    "qpsolvers-daqp": "daqp",
}

#: DAQP's primal feasibility tolerance unless the caller asks for another one
DAQP_PRIMAL_TOL = 1e-9

#: a working set codes each row (simple bounds first) as DAQP's sense does: inactive, active at
#: its upper bound, active at its lower bound; equality rows are active whatever it says
WORKING_SET_INACTIVE = 0
WORKING_SET_UPPER = 1
WORKING_SET_LOWER = 3
_DAQP_EQUALITY = 5
_CODE_OF_SIGN = np.array([WORKING_SET_LOWER, WORKING_SET_INACTIVE, WORKING_SET_UPPER], np.int32)

#: tolerances that make the other solvers agree with the active-set solution to 1e-8
_TOLERANCES: dict[str, dict[str, float]] = {
    "piqp": {
        "eps_abs": 1e-10,
        "eps_rel": 1e-12,
        "eps_duality_gap_abs": 1e-10,
        "eps_duality_gap_rel": 1e-12,
    },
}


class QpResult(NamedTuple):
    """Outcome of one QP solve."""

    found: bool
    x: np.ndarray | None
    status: str  # "optimal", "infeasible", "solver_error"
    solve_time_s: float


class QpBackend(Protocol):
    """A QP solver with fixed dimensions and Hessian."""

    name: str

    def solve(
        self,
        f: np.ndarray,
        a: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        working_set: np.ndarray | None = None,
    ) -> QpResult:
        """Solve with new linear cost, constraint matrix and bounds (simple bounds first).

        `working_set` is a guess of the rows active at the solution (see WORKING_SET_UPPER),
        used by solvers that can start from one and ignored by the others.
        """
        ...

    def working_set(self, out: np.ndarray | None = None) -> np.ndarray | None:
        """The rows active at the last solution, coded as the guess of solve (None: unknown)."""
        ...

    def prepare(self, f: np.ndarray, a: np.ndarray, working_set: np.ndarray | None = None) -> bool:
        """Take the next solve's cost, matrix and guess before its bounds (False: not done).

        A backend that returns True solves that problem at solve_prepared(lower, upper).
        """
        ...

    def solve_prepared(self, lower: np.ndarray, upper: np.ndarray) -> QpResult:
        """Solve the prepared problem with these bounds (only after prepare returned True)."""
        ...


class DaqpBackend:
    """DAQP dual active-set solver.

    With `warm_start` (IS-MPC) one workspace is kept alive across solves and each solve starts
    from the previous active set, without reallocation. Without it every solve sets DAQP up
    afresh, so that a solution depends on its QP alone, not on the QPs solved before (the DCM
    baseline, whose 5-variable QPs gain nothing from a warm start: see doc/dcm_sta.md).
    """

    name = "daqp"

    def __init__(
        self,
        hessian_diagonal: np.ndarray,
        num_rows: int,
        num_equalities: int = 1,
        num_bounds: int = 0,
        warm_start: bool = True,
        primal_tol: float = DAQP_PRIMAL_TOL,
    ) -> None:
        import daqp

        self._daqp = daqp
        self._h = np.diag(hessian_diagonal).astype(float)
        self._settings = {"primal_tol": primal_tol, "iter_limit": 2000}
        self._warm_start = warm_start
        self._model: object | None = None
        self._sense = np.zeros(num_bounds + num_rows, dtype=np.int32)
        self._equalities = slice(num_bounds, num_bounds + num_equalities)
        self._sense[self._equalities] = _DAQP_EQUALITY
        self._guess = self._sense.copy()  # the working set handed to DAQP
        self._signs = np.zeros_like(self._sense)
        self._lam: np.ndarray | None = None  # multipliers of the last solution
        self._prepared: tuple[np.ndarray, np.ndarray] | None = None  # f, a of prepare
        #: DAQP's iterations in the last solve (its retry from scratch included)
        self.iterations = 0

    def _setup(self, f, a, lower, upper, sense: np.ndarray | None = None) -> bool:
        model = self._daqp.Model()
        model.settings = self._settings
        flag, _ = model.setup(
            self._h, f, a, upper, lower, (self._sense if sense is None else sense).copy()
        )
        if flag < 0:
            return False
        self._model = model
        return True

    def solve(self, f, a, lower, upper, working_set=None) -> QpResult:
        """Solve, updating the persistent workspace in place (bounds within +-1e30).

        With `working_set`, DAQP starts from those active rows (see WORKING_SET_UPPER) rather
        than from the rows active at the previous solution: a caller that knows how its rows
        moved since (a receding horizon shifts them by a sample) hands the shifted set. Any
        guess gives the same solution, to DAQP's tolerance; a good one saves iterations.
        """
        started = time.perf_counter()
        self._prepared = None
        if not self._warm_start:
            x, _, exitflag, info = self._daqp.solve(
                self._h, f, a, upper, lower, self._sense.copy(), **self._settings
            )
            self._lam = info["lam"] if exitflag > 0 else None
            self.iterations = info["iterations"]
            return self._result(x, exitflag, time.perf_counter() - started)
        sense = None if working_set is None else self._sense_of(working_set)
        model = self._model
        if model is None:
            if not self._setup(f, a, lower, upper, sense):
                return QpResult(False, None, "solver_error", time.perf_counter() - started)
            model = self._model
        elif sense is None:
            model.update(f=f, A=a, bupper=upper, blower=lower)
        else:
            model.update(f=f, A=a, bupper=upper, blower=lower, sense=sense)
        return self._finish(model, f, a, lower, upper, started)

    def prepare(self, f, a, working_set=None) -> bool:
        """Hand DAQP the next solve's cost, matrix and guess before its bounds are known.

        DAQP forms its side of that problem now (A scaled by the Hessian, its rows normalized)
        and factorizes the guessed working set; solve_prepared then updates the bounds and
        solves, to the same bits as solve(f, a, lower, upper, working_set). DAQP reads the
        bounds in place at this point for equal pairs (equalities): the caller writes those
        rows' next bounds first (IsMpc: the kinematic ones; the rows the state moves are never
        equal). False, and nothing done, without a kept workspace (before the first solve,
        after a failure, or without warm start).
        """
        model = self._model
        if not self._warm_start or model is None:
            return False
        if working_set is None:
            flag = model.update(f=f, A=a)
        else:
            flag = model.update(f=f, A=a, sense=self._sense_of(working_set))
        if flag is not None and flag < 0:
            return False  # solve() sets the whole problem again
        self._prepared = (f, a)
        return True

    def solve_prepared(self, lower, upper) -> QpResult:
        """Solve the problem given to prepare with these bounds."""
        started = time.perf_counter()
        prepared, self._prepared = self._prepared, None
        if prepared is None:
            raise RuntimeError("solve_prepared without a successful prepare")
        model = self._model
        model.update(bupper=upper, blower=lower)
        return self._finish(model, prepared[0], prepared[1], lower, upper, started)

    def _sense_of(self, working_set: np.ndarray) -> np.ndarray:
        """The guess as DAQP's sense (its buffer): the equality rows always active."""
        sense = self._guess
        sense[:] = working_set
        sense[self._equalities] = _DAQP_EQUALITY
        return sense

    def _finish(self, model, f, a, lower, upper, started: float) -> QpResult:
        """Solve the updated workspace (retried once from scratch if DAQP fails)."""
        x, _, exitflag, info = model.solve()
        self.iterations = info["iterations"]
        if exitflag <= 0:
            # an active set carried over from a very different problem can stall DAQP:
            # retry once from scratch before reporting a failure
            self._model = None
            if self._setup(f, a, lower, upper):
                x, _, exitflag, info = self._model.solve()
                self.iterations += info["iterations"]
        elapsed = time.perf_counter() - started
        if exitflag <= 0:
            self._model = None
        self._lam = info["lam"] if exitflag > 0 else None
        return self._result(x, exitflag, elapsed)

    def working_set(self, out: np.ndarray | None = None) -> np.ndarray | None:
        """Rows active at the last solution (int32, coded as WORKING_SET_UPPER says).

        Written into `out` (int32, one entry per row) when given.
        """
        lam = self._lam
        if lam is None:
            return None
        signs = np.sign(lam, out=self._signs, casting="unsafe")  # -1, 0, 1: lower, -, upper
        signs += 1
        return _CODE_OF_SIGN.take(signs, out=out, mode="clip")  # in range: no buffered copy

    @staticmethod
    def _result(x, exitflag: int, elapsed: float) -> QpResult:
        if exitflag > 0:
            return QpResult(True, x, "optimal", elapsed)
        status = "infeasible" if exitflag == -1 else "solver_error"
        return QpResult(False, None, status, elapsed)


class QpsolversBackend:
    """Any solver known to qpsolvers (one-sided rows doubled, equality rows separated)."""

    def __init__(
        self,
        solver: str,
        hessian_diagonal: np.ndarray,
        num_equalities: int = 1,
        num_bounds: int = 0,
        primal_tol: float = DAQP_PRIMAL_TOL,
    ) -> None:
        try:
            import qpsolvers
        except ImportError as exc:  # pragma: no cover - qpsolvers is a requirement
            raise SolverError("qpsolvers is not installed") from exc
        if solver not in qpsolvers.available_solvers:
            raise SolverError(
                f"QP solver '{solver}' is not installed (available: "
                f"{', '.join(qpsolvers.available_solvers)})"
            )
        self._qpsolvers = qpsolvers
        self._solver = solver
        self.name = next((name for name, runs in BACKENDS.items() if runs == solver), solver)
        self._p = np.diag(hessian_diagonal).astype(float)
        self._num_equalities = num_equalities
        self._num_bounds = num_bounds
        self._tolerances = (
            {"primal_tol": primal_tol} if solver == "daqp" else _TOLERANCES.get(solver, {})
        )

    def _bounds(self, lower, upper) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The simple bounds as qpsolvers' lb, ub over all variables (None without any)."""
        b = self._num_bounds
        if b == 0:
            return None, None
        n = self._p.shape[0]
        lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
        lb[:b] = np.where(lower[:b] > -INFINITE_BOUND, lower[:b], -np.inf)
        ub[:b] = np.where(upper[:b] < INFINITE_BOUND, upper[:b], np.inf)
        return lb, ub

    def working_set(self, out: np.ndarray | None = None) -> None:
        """Unknown: the solvers behind qpsolvers report no active set here."""
        return None

    def prepare(self, f, a, working_set=None) -> bool:
        """Nothing to prepare: every solve starts from scratch (solve takes it all)."""
        return False

    def solve_prepared(self, lower, upper) -> QpResult:
        """Never prepared (prepare returns False)."""
        raise RuntimeError("QpsolversBackend prepares nothing: call solve")

    def solve(self, f, a, lower, upper, working_set=None) -> QpResult:
        """Solve through qpsolvers.solve_qp (every solve from scratch: `working_set` unused)."""
        started = time.perf_counter()
        b, k = self._num_bounds, self._num_equalities
        row_lower, row_upper = lower[b:], upper[b:]
        ineq = slice(k, None)
        up_ok = row_upper[ineq] < INFINITE_BOUND
        lo_ok = row_lower[ineq] > -INFINITE_BOUND
        a_ineq = a[ineq]
        g = np.vstack([a_ineq[up_ok], -a_ineq[lo_ok]])
        h = np.concatenate([row_upper[ineq][up_ok], -row_lower[ineq][lo_ok]])
        lb, ub = self._bounds(lower, upper)
        try:
            x = self._qpsolvers.solve_qp(
                self._p,
                f,
                g if g.shape[0] else None,
                h if h.shape[0] else None,
                a[:k] if k else None,
                row_upper[:k] if k else None,
                lb=lb,
                ub=ub,
                solver=self._solver,
                **self._tolerances,
            )
        except Exception as exc:  # noqa: BLE001 - backend errors become a status
            return QpResult(False, None, f"solver_error: {exc}", time.perf_counter() - started)
        elapsed = time.perf_counter() - started
        if x is None or not np.all(np.isfinite(x)):
            return QpResult(False, None, "infeasible", elapsed)
        # interior-point and dual solvers may return "solutions" of infeasible problems
        ax = a @ x
        violation = max(
            float(np.max(ax - row_upper, initial=0.0)), float(np.max(row_lower - ax, initial=0.0))
        )
        if b:
            violation = max(
                violation,
                float(np.max(x[:b] - upper[:b], initial=0.0)),
                float(np.max(lower[:b] - x[:b], initial=0.0)),
            )
        if violation > 1e-6:
            return QpResult(False, None, "infeasible", elapsed)
        return QpResult(True, np.asarray(x), "optimal", elapsed)


def make_backend(
    name: str,
    hessian_diagonal: np.ndarray,
    num_rows: int,
    *,
    num_equalities: int = 1,
    num_bounds: int = 0,
    warm_start: bool = True,
    primal_tol: float = DAQP_PRIMAL_TOL,
) -> QpBackend:
    """Build the backend named in the parameters (a key of BACKENDS).

    Args:
        name: the qp_backend.
        hessian_diagonal: diagonal of H, fixed for the backend's life.
        num_rows: rows of A.
        num_equalities: the first rows of A that are equalities.
        num_bounds: simple bounds on x[:num_bounds], the first entries of lower and upper.
        warm_start: "daqp" keeps its workspace and active set from one solve to the next
            (the qpsolvers backends always start afresh).
        primal_tol: constraint violation DAQP accepts ("daqp", "qpsolvers-daqp"); the other
            solvers keep their own tolerances.

    Raises:
        SolverError: unknown or not installed.

    """
    if name not in BACKENDS:
        raise SolverError(f"unknown qp_backend '{name}' (known: {', '.join(BACKENDS)})")
    solver = BACKENDS[name]
    if solver is None:
        try:
            import daqp  # noqa: F401
        except ImportError as exc:
            raise SolverError("qp_backend 'daqp' needs the daqp package") from exc
        return DaqpBackend(
            hessian_diagonal, num_rows, num_equalities, num_bounds, warm_start, primal_tol
        )
    return QpsolversBackend(solver, hessian_diagonal, num_equalities, num_bounds, primal_tol)


def installed_backends() -> list[str]:
    """Backends of BACKENDS that can be built on this machine."""
    names = []
    for name in BACKENDS:
        try:
            make_backend(name, np.ones(2), 2)
        except SolverError:
            continue
        names.append(name)
    return names

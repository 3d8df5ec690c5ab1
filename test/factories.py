"""Independent oracles and builders shared by the core tests.

Nothing here reuses the formulas of ismpc_ros.core: the sliding ZMP region is evaluated from a
direct piecewise reading of eq. (1) of the paper, integrals are computed numerically with
scipy.integrate.quad and the LIP is integrated with scipy.integrate.solve_ivp.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.integrate import quad, solve_ivp

from ismpc_ros.core.config import RobotConfig, load_config
from ismpc_ros.core.footsteps import FootstepPlan
from ismpc_ros.core.ismpc import MpcSolution
from ismpc_ros.core.simulation import ClosedLoop, Push
from ismpc_ros.robots import known_robots

REPO_ROOT = Path(__file__).resolve().parents[1]
#: every registered robot (ismpc_ros/robots)
ROBOTS = tuple(known_robots())


def ros_args(robot: str = "nao", **parameters: Any) -> list[str]:
    """``--ros-args`` with the robot's params file and ``-p name:=value`` for each parameter."""
    out = ["--ros-args", "--params-file", str(params_path(robot))]
    for name, value in parameters.items():
        out += ["-p", f"{name}:={str(value).lower() if isinstance(value, bool) else value}"]
    return out


def run_node(node: str, args: Sequence[str], domain_id: int) -> subprocess.CompletedProcess:
    """Run one of the package's nodes to its end (a start-up refusal): its exit and output."""
    env = dict(
        os.environ,
        PYTHONPATH=str(REPO_ROOT),
        ROS_DOMAIN_ID=str(domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
    )
    return subprocess.run(
        [sys.executable, "-m", f"ismpc_ros.nodes.{node}", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def params_path(robot: str) -> Path:
    """The params file of a robot in the source tree, ismpc_ros/robots/<robot>/<robot>.yaml."""
    return REPO_ROOT / "ismpc_ros" / "robots" / robot / f"{robot}.yaml"


#: diagonal walking velocities (vx, vy) [m/s] used by the walk tests
DIAGONAL_VELOCITY = {"hrp4": (0.2, 0.1), "nao": (0.06, 0.03)}


def robot_config(robot: str) -> RobotConfig:
    """The configuration of the robot's params file."""
    return load_config(params_path(robot))


# --- eq. (1): the sliding ZMP region ----------------------------------------------------------
def region_center_eq1(
    positions: np.ndarray, landing_s: np.ndarray, ds_end_s: np.ndarray, t_s: float
) -> np.ndarray:
    """Center of the ZMP region of eq. (1) at time t_s, read directly from the paper.

    Rows i of the arrays hold footstep j = i - 1 (j = -1, 0, 1, ..., N). Step j lasts over
    [t_s^j, t_s^{j+1}) (step N forever) and within it the center is
    x^{j-1} + (x^j - x^{j-1}) * clip((t - t_s^j) / T_ds^j, 0, 1). Only defined for t >= t_s^0.
    """
    positions = np.asarray(positions, dtype=float)
    t = float(t_s)
    rows = len(landing_s)
    if t < landing_s[1]:
        raise ValueError(f"eq. (1) is not defined before t_s^0 ({t} < {landing_s[1]})")
    row = 1
    for i in range(1, rows):  # the step that contains t: the last footstep landed by t
        if landing_s[i] <= t:
            row = i
    t_ds = ds_end_s[row] - landing_s[row]
    if t_ds > 0.0:
        fraction = min(max((t - landing_s[row]) / t_ds, 0.0), 1.0)
    else:  # instantaneous double support: the region is on footstep j for the whole step
        fraction = 1.0
    return positions[row - 1] + (positions[row] - positions[row - 1]) * fraction


def region_centers_eq1(
    positions: np.ndarray, landing_s: np.ndarray, ds_end_s: np.ndarray, times_s: Sequence[float]
) -> np.ndarray:
    """region_center_eq1 at each time, shape (len(times), 2)."""
    return np.array([region_center_eq1(positions, landing_s, ds_end_s, t) for t in times_s])


def plan_arrays(plan: FootstepPlan) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Copies of (positions, sides, landing times, end of double support) of a plan."""
    return (
        np.array(plan.positions_in_world, dtype=float),
        np.array(plan.sides, dtype=int),
        np.array(plan.landing_times_s, dtype=float),
        np.array(plan.ds_end_times_s, float),
    )


def footsteps_in_horizon(plan: FootstepPlan, t_s: float, horizon_s: float) -> int:
    """F: candidates j >= 1 whose timestamp falls strictly inside [t, t + T_c)."""
    return sum(1 for ts in plan.landing_times_s[2:] if ts - t_s < horizon_s - 1e-9)


# --- integrals --------------------------------------------------------------------------------
def weighted_integral(
    eta: float,
    func: Callable[[float], float],
    from_s: float,
    to_s: float,
    kinks: Sequence[float] = (),
) -> float:
    """eta * int_{from}^{to} e^{-eta tau} func(tau) d tau by quad, split at the kinks."""
    cuts = sorted({from_s, to_s, *(k for k in kinks if from_s < k < to_s)})
    total = 0.0
    for a, b in zip(cuts[:-1], cuts[1:]):
        value, _ = quad(
            lambda tau: eta * math.exp(-eta * tau) * func(tau),
            a,
            b,
            epsabs=1e-14,
            epsrel=1e-13,
            limit=200,
        )
        total += value
    return total


def zmp_horizon_integral(eta: float, zmp0: float, velocities: np.ndarray, delta_s: float) -> float:
    """eta * int_0^{C delta} e^{-eta tau} x_z(tau) for the piecewise-linear ZMP of the inputs."""
    total = 0.0
    z = float(zmp0)
    for i, u in enumerate(velocities):
        a = i * delta_s
        z_start, rate = z, float(u)
        value, _ = quad(
            lambda tau, a=a, z_start=z_start, rate=rate: (
                eta * math.exp(-eta * tau) * (z_start + rate * (tau - a))
            ),
            a,
            a + delta_s,
            epsabs=1e-15,
            epsrel=1e-13,
        )
        total += value
        z += rate * delta_s
    return total


# --- LIP by ODE -------------------------------------------------------------------------------
def lip_ode(
    eta: float,
    mass_kg: float,
    state: np.ndarray,
    zmp_velocity: np.ndarray,
    dt_s: float,
    force_n: np.ndarray | None = None,
) -> np.ndarray:
    """Integrate xddot_c = eta^2 (x_c - x_z) + F / m, xdot_z = u per axis with solve_ivp."""
    force = np.zeros(2) if force_n is None else np.asarray(force_n, dtype=float)
    out = np.empty((2, 3))
    for axis in range(2):
        u, f = float(zmp_velocity[axis]), float(force[axis])

        def rhs(_t, y, u=u, f=f):
            return [y[1], eta * eta * (y[0] - y[2]) + f / mass_kg, u]

        sol = solve_ivp(rhs, (0.0, dt_s), state[axis], method="DOP853", rtol=1e-10, atol=1e-13)
        assert sol.success, sol.message
        out[axis] = sol.y[:, -1]
    return out


# --- closed-loop walks ------------------------------------------------------------------------
@dataclass
class SolvedTick:
    """One IS-MPC iteration as the closed loop ran it."""

    t_s: float
    plan: FootstepPlan
    state: np.ndarray
    solution: MpcSolution


def walk_and_capture(
    config: RobotConfig,
    duration_s: float,
    velocity_mps: tuple[float, float] | None = None,
    push: Push | None = None,
) -> tuple[list[SolvedTick], list[dict[str, Any]]]:
    """Run a ClosedLoop and capture every (t, plan, state, solution) it solved, and the records.

    Stops at the first failure (the failed tick's solution is captured too).
    """
    loop = ClosedLoop(config, velocity_mps)
    captured: list[SolvedTick] = []
    solve = loop.mpc.solve

    def capturing_solve(t_s, plan, state):
        solution = solve(t_s, plan, state)
        captured.append(SolvedTick(float(t_s), plan, np.array(state, dtype=float), solution))
        return solution

    loop.mpc.solve = capturing_solve
    records = []
    for _ in range(int(round(duration_s / config.sampling_time_s))):
        record = loop.step(push)
        records.append(record)
        if "fell" in record:
            break
    return captured, records


def zmp_samples(tick: SolvedTick, delta_s: float) -> np.ndarray:
    """ZMP at t_{k+1}..t_{k+C} rebuilt from the state's ZMP and the ZMP velocities, (C, 2)."""
    velocities = np.asarray(tick.solution.zmp_velocities_mps, dtype=float)
    return tick.state[:, 2] + delta_s * np.cumsum(velocities, axis=0)


def constraint_violations(tick: SolvedTick, config: RobotConfig) -> dict[str, float]:
    """Largest violation of each QP-MPC constraint family by one solution [m] (<= 0: met).

    The ZMP regions at t_{k+1}..t_{k+C} come from eq. (1) with the candidates j = 1..F replaced
    by the chosen footsteps; the kinematic constraint uses x_f^0 = the support footstep.
    """
    delta = config.sampling_time_s
    positions, sides, landing, ds_end = plan_arrays(tick.plan)
    num_in = tick.solution.num_footsteps_in_horizon
    chosen = np.asarray(tick.solution.footsteps_in_world, dtype=float)[:num_in]
    positions[2 : 2 + num_in] = chosen
    times = tick.t_s + delta * np.arange(1, config.horizon_steps + 1)
    centers = region_centers_eq1(positions, landing, ds_end, times)
    zmp = zmp_samples(tick, delta)
    half_zmp = 0.5 * np.array([config.footprint_x_m, config.footprint_y_m])
    zmp_violation = np.max(np.abs(zmp - centers) - half_zmp, initial=-np.inf)
    kin_x = kin_y = -np.inf
    for j in range(1, num_in + 1):
        step = positions[j + 1] - positions[j]
        kin_x = max(kin_x, abs(step[0]) - 0.5 * config.admissible_x_m)
        kin_y = max(
            kin_y,
            abs(step[1] - sides[j + 1] * config.foot_separation_m) - 0.5 * config.admissible_y_m,
        )
    return {"zmp": float(zmp_violation), "kinematic_x": float(kin_x), "kinematic_y": float(kin_y)}


def record_plan(record: dict[str, Any], chosen: bool) -> tuple[np.ndarray, ...]:
    """(positions, sides, landing, ds_end) of a tick record of simulate().

    With `chosen`, the candidates j = 1..F are replaced by the footsteps IS-MPC chose.
    """
    candidates = record["candidates"]
    positions = np.array(
        [record["previous_footstep"], record["support_footstep"], *[c[:2] for c in candidates]],
        dtype=float,
    )
    sides = np.array(
        [-record["support_side"], record["support_side"], *[c[2] for c in candidates]], dtype=int
    )
    landing = np.array([-np.inf, record["support_ramp_s"][0], *[c[3] for c in candidates]])
    ds_end = np.array([-np.inf, record["support_ramp_s"][1], *[c[4] for c in candidates]])
    if chosen:
        num_in = record["num_footsteps_in_horizon"]
        positions[2 : 2 + num_in] = np.asarray(record["chosen_footsteps"], float)[:num_in]
    return positions, sides, landing, ds_end


# --- the feasibility region of Prop. 1 by quadrature ------------------------------------------
def sigma_eq2(t_s: float, start_s: float, end_s: float) -> float:
    """sigma(t, t_i, t_f) = (rho(t - t_i) - rho(t - t_f)) / (t_f - t_i), eq. (2); rho the ramp."""

    def rho(t: float) -> float:
        return t if t > 0.0 else 0.0

    return (rho(t_s - start_s) - rho(t_s - end_s)) / (end_s - start_s)


def feasibility_bounds_quadrature(
    config: RobotConfig,
    t_s: float,
    positions: np.ndarray,
    sides: np.ndarray,
    landing_s: np.ndarray,
    ds_end_s: np.ndarray,
) -> np.ndarray:
    """(x_u^m, x_u^M, y_u^m, y_u^M) of eqs. (6)-(11) at t_s by numerical quadrature.

    Inside the horizon the ZMP bounds are x^{-1} + (x^0 - x^{-1}) sigma_0 -+ d_z / 2
    + sum_{j >= 1, t_s^j < t + T_c} D_j sigma_j with D_j = -+ d_a,x / 2 in x and
    s_j ell -+ d_a,y / 2 in y; the anticipative tail integrates the center of the sliding region
    of the candidate footsteps (eq. (1) read piecewise) from T_c to the last footstep's end of
    double support, beyond which the center stays on the last footstep. Times relative to t_s.
    """
    eta, horizon = config.eta, config.horizon_s
    positions = np.asarray(positions, dtype=float)
    starts = np.asarray(landing_s, dtype=float)[1:] - t_s  # ramps j = 0..N
    ends = np.asarray(ds_end_s, dtype=float)[1:] - t_s
    kinks = [float(k) for k in (*starts, *ends) if np.isfinite(k)]
    inside_steps = [j for j in range(1, len(starts)) if starts[j] < horizon]
    half_zmp = (0.5 * config.footprint_x_m, 0.5 * config.footprint_y_m)
    half_kin = (0.5 * config.admissible_x_m, 0.5 * config.admissible_y_m)
    last_s = max(horizon, *kinks)
    out = np.empty(4)
    for axis in range(2):

        def center(tau: float, axis: int = axis) -> float:
            return region_center_eq1(positions, landing_s, ds_end_s, t_s + tau)[axis]

        tail = weighted_integral(eta, center, horizon, last_s, kinks)
        tail += math.exp(-eta * last_s) * positions[-1, axis]
        for k, sign in enumerate((-1.0, 1.0)):
            steps = []
            for j in inside_steps:
                nominal = sides[j + 1] * config.foot_separation_m if axis == 1 else 0.0
                steps.append((nominal + sign * half_kin[axis], starts[j], ends[j]))

            def bound(
                tau: float, axis: int = axis, sign: float = sign, steps: list = steps
            ) -> float:
                value = (
                    positions[0, axis]
                    + (positions[1, axis] - positions[0, axis])
                    * sigma_eq2(tau, starts[0], ends[0])
                    + sign * half_zmp[axis]
                )
                for step, start, end in steps:
                    value += step * sigma_eq2(tau, start, end)
                return value

            out[2 * axis + k] = weighted_integral(eta, bound, 0.0, horizon, kinks) + tail
    return out


# --- plans for the feasibility and STA tests --------------------------------------------------
def walk_windows(
    config: RobotConfig,
    duration_s: float,
    velocity_mps: tuple[float, float] | None = None,
    first_support_side: int = -1,
) -> list[tuple[float, FootstepPlan, np.ndarray]]:
    """(t_k, plan, state) of every tick of a nominal closed-loop walk (the plan IS-MPC saw)."""
    loop = ClosedLoop(config, velocity_mps, first_support_side=first_support_side)
    out = []
    for _ in range(int(round(duration_s / config.sampling_time_s))):
        t = loop.time_s
        state = loop.state.copy()
        record = loop.step()
        assert "fell" not in record, record["fell"]
        out.append((t, loop.schedule.window(t), state))  # the window of this tick
    return out


def perturbed_plan_arrays(
    rng: np.random.Generator,
    config: RobotConfig,
    plan: FootstepPlan,
    spread: float = 0.95,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A random plan with the sides of `plan`: kinematically admissible footsteps, random timing.

    Each footstep j >= 0 lies within `spread` of the kinematic region (3) around x^{j-1} (with
    s_j ell in y); every step lasts U(T_s_min, T_s_max) with a double support fraction U(0.25,
    0.55); t_s^0 is kept.
    """
    positions, sides, landing, ds_end = plan_arrays(plan)
    half_kin = 0.5 * np.array([config.admissible_x_m, config.admissible_y_m])
    for i in range(1, len(sides)):
        nominal = np.array([0.0, sides[i] * config.foot_separation_m])
        positions[i] = positions[i - 1] + nominal + spread * half_kin * rng.uniform(-1, 1, 2)
    for i in range(1, len(sides)):
        duration = rng.uniform(config.step_duration_min_s, config.step_duration_max_s)
        ds_end[i] = landing[i] + rng.uniform(0.25, 0.55) * duration
        if i + 1 < len(sides):
            landing[i + 1] = landing[i] + duration
    previous = rng.uniform(config.step_duration_min_s, config.step_duration_max_s)
    landing[0] = landing[1] - previous
    ds_end[0] = landing[0] + 0.4 * previous
    return positions, sides, landing, ds_end


def random_time_in_phase(
    rng: np.random.Generator, landing: np.ndarray, ds_end: np.ndarray, double_support: bool
) -> float:
    """A random t_k in the double (or single) support of the current step, off the ends."""
    lo, hi = (landing[1], ds_end[1]) if double_support else (ds_end[1], landing[2])
    return float(lo + (hi - lo) * rng.uniform(0.02, 0.98))


# --- QP-MPC versus Prop. 1 ---------------------------------------------------------------------
def schedule_of(config: RobotConfig, plan: FootstepPlan):
    """A fresh GaitSchedule (no generator) holding exactly the footsteps of a plan."""
    from ismpc_ros.core.candidate_generator import CandidateFootstep
    from ismpc_ros.core.gait import GaitSchedule

    footsteps = [
        CandidateFootstep(float(p[0]), float(p[1]), int(s), float(ts), float(te))
        for p, s, ts, te in zip(
            plan.positions_in_world, plan.sides, plan.landing_times_s, plan.ds_end_times_s
        )
    ]
    schedule = GaitSchedule(config, footsteps[0], footsteps[1])
    schedule.set_candidates(footsteps[2:], keep_next=False)
    return schedule


def state_with(center: np.ndarray, xu: np.ndarray, eta: float) -> np.ndarray:
    """LIP state (2, 3): CoM and ZMP at `center`, velocity such that x_c + xdot_c / eta = xu."""
    state = np.zeros((2, 3))
    state[:, 0] = center
    state[:, 2] = center
    state[:, 1] = eta * (np.asarray(xu, dtype=float) - center)
    return state


def discretization_margins(
    config: RobotConfig, t: float, plan: FootstepPlan, zmp: np.ndarray
) -> np.ndarray:
    """Per row (x^m, x^M, y^m, y^M): how far QP-MPC's feasible interval may differ from F.

    QP-MPC constrains the ZMP at t_{k+1}..t_{k+C} only, linear in between, starting from the
    given ZMP z_0. Taking the ZMP samples on an extreme trajectory x_z^{m/M} of (8)-(11) shows
    that the QP reaches the bound of F but for
      (i)  the first interval, where the ZMP goes from z_0 instead of from x_z^{m/M}(t_k):
           |z_0 - x_z^{m/M}(0)| (1 - (1 - e^{-eta delta}) / (eta delta)) ~ eta delta / 2 |.|;
      (ii) every kink of x_z^{m/M} between two samples, where the chord between the samples
           leaves the kinked trajectory by at most |slope change| delta / 4, over delta:
           eta e^{-eta (tau_kink - delta)} |slope change| delta^2 / 8.
    So the QP's interval is inside F widened by (ii) and contains F shrunk by (i) + (ii).
    Returns the two terms, shape (2, 4).
    """
    eta, delta, horizon = config.eta, config.sampling_time_s, config.horizon_s
    positions = plan.positions_in_world
    starts = plan.landing_times_s[1:] - t
    ends = plan.ds_end_times_s[1:] - t
    half_zmp = 0.5 * np.array([config.footprint_x_m, config.footprint_y_m])
    half_kin = 0.5 * np.array([config.admissible_x_m, config.admissible_y_m])
    first = 1.0 - (1.0 - math.exp(-eta * delta)) / (eta * delta)
    out = np.zeros((2, 4))
    for row in range(4):
        axis, sign = row // 2, (-1.0, 1.0)[row % 2]
        increment = positions[1, axis] - positions[0, axis]
        start = positions[0, axis] + increment * sigma_eq2(0.0, starts[0], ends[0])
        out[0, row] = abs(zmp[axis] - (start + sign * half_zmp[axis])) * first
        for j in range(len(starts)):
            if j == 0:
                height = increment
            elif starts[j] < horizon:
                nominal = plan.sides[j + 1] * config.foot_separation_m if axis else 0.0
                height = nominal + sign * half_kin[axis]
            else:
                continue
            slope = abs(height) / (ends[j] - starts[j])
            for kink in (starts[j], ends[j]):
                if 0.0 < kink < horizon:
                    out[1, row] += (
                        eta * math.exp(-eta * max(kink - delta, 0.0)) * slope * delta**2 / 8.0
                    )
    return out


def shared_reference(relative: str) -> Path:
    """A file of ../shared/reference (the project's references), wherever the clone sits.

    Looked up in $ISMPC_SHARED_REFERENCE, beside the repository, then in /work/shared (where
    the CI machine keeps it for fresh clones made elsewhere); the first candidate is returned
    when none has it, so that tests can skip with its path.
    """
    import os

    repo = Path(__file__).resolve().parent.parent
    candidates = [Path(p) for p in (os.environ.get("ISMPC_SHARED_REFERENCE"),) if p]
    candidates += [repo.parent / "shared" / "reference", Path("/work/shared/reference")]
    for base in candidates:
        if (base / relative).is_file():
            return base / relative
    return candidates[0] / relative


#: the public NAO V5 description (ros-naoqi nao_description, BSD), a test fixture
PUBLIC_NAO_URDF = shared_reference("nao/nao_v50.urdf")


def needs_public_nao_urdf(test):
    """Skip a test when ../shared/reference/nao/nao_v50.urdf is nowhere to be found."""
    import pytest

    return pytest.mark.skipif(
        not PUBLIC_NAO_URDF.is_file(), reason=f"{PUBLIC_NAO_URDF} not found"
    )(test)


def body_graph_run(out_dir: Path, domain_id: int, duration_s: float, **kwargs: Any):
    """A lock-step GraphRun of the node graph on the MuJoCo NAO body (kwargs: its other fields)."""
    from ismpc_ros.tools.graph import GraphRun

    return GraphRun(
        robot="nao",
        plant="mujoco",
        duration_s=duration_s,
        real_time_factor=0.0,
        out_dir=out_dir,
        domain_id=domain_id,
        timeout_s=240.0,
        **kwargs,
    )

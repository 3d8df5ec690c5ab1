"""Closed-loop walking: the gait generator driving the LIP plant, with optional pushes.

The loop owns the footstep schedule and the feet; each sampling instant it lands the swing foot
when its timestamp is reached, lets an optional timing adapter (STA) move the next timestamp,
runs IS-MPC, moves the swing foot toward the chosen footstep and integrates the plant under the
first ZMP velocity and the external force. A run fails when a QP is infeasible or its solver
fails, or when the CoM diverges from the ZMP.
"""

from __future__ import annotations

import bisect
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .candidate_generator import CandidateFootstep, VelocityFootstepGenerator
from .config import RobotConfig
from .errors import ConfigError
from .footsteps import LEFT, RIGHT, FootstepPlan
from .gait import GaitSchedule
from .gait_generator import GaitGenerator
from .ismpc import MpcSolution
from .lip import LipModel, divergent_component
from .swing import SwingFoot
from .timing import TimingAdapter, TimingContext, TouchdownTracker


@dataclass(frozen=True)
class Push:
    """A constant horizontal force (fx, fy) [N] on the CoM over [start_s, start_s + duration_s)."""

    force_n: tuple[float, float]
    start_s: float
    duration_s: float

    def __post_init__(self) -> None:
        values = (*self.force_n, self.start_s, self.duration_s)
        if not all(math.isfinite(v) for v in values):
            raise ConfigError("push", values, "must be finite numbers")
        if self.duration_s < 0.0 or self.start_s < 0.0:
            raise ConfigError("push", values, "start and duration must be >= 0")

    @property
    def end_s(self) -> float:
        """End of the push [s]."""
        return self.start_s + self.duration_s

    def force_at(self, t_s: float) -> np.ndarray:
        """The force acting at t_s [N] (zero outside the push)."""
        if not (self.start_s <= t_s < self.end_s):
            return np.zeros(2)
        return np.asarray(self.force_n, dtype=float)

    def changes_within(self, begin_s: float, end_s: float) -> list[float]:
        """The instants strictly inside (begin_s, end_s) where the force changes [s]."""
        return [b for b in (self.start_s, self.end_s) if begin_s < b < end_s]


class ForceSchedule:
    """A force on the CoM that changes at given instants, each value holding until the next.

    What the lip_plant_node receives on external_wrench: each message sets the force from its
    stamp on (a push is its force, then zero). Before the first change the force is zero.
    """

    def __init__(self) -> None:
        self._times: list[float] = []
        self._forces: list[np.ndarray] = []

    def set_from(self, start_s: float, force_n: np.ndarray) -> None:
        """The force is force_n [N] from start_s [s] on (after any change at the same instant)."""
        i = bisect.bisect_right(self._times, start_s)
        self._times.insert(i, float(start_s))
        self._forces.insert(i, np.asarray(force_n, dtype=float))

    def force_at(self, t_s: float) -> np.ndarray:
        """The force acting at t_s [N]."""
        i = bisect.bisect_right(self._times, t_s) - 1
        return self._forces[i] if i >= 0 else np.zeros(2)

    def changes_within(self, begin_s: float, end_s: float) -> list[float]:
        """The instants strictly inside (begin_s, end_s) where the force changes [s]."""
        return [t for t in self._times if begin_s < t < end_s]


class ForceProfile(Protocol):
    """A piecewise constant external force on the CoM (a Push, a ForceSchedule)."""

    def force_at(self, t_s: float) -> np.ndarray:
        """The force acting at t_s [N]."""
        ...

    def changes_within(self, begin_s: float, end_s: float) -> list[float]:
        """The instants strictly inside (begin_s, end_s) where the force changes [s]."""
        ...


@dataclass
class SimulationResult:
    """Everything a run produced: the per-tick records and how it ended."""

    config: RobotConfig
    ticks: list[dict[str, Any]]
    fell: bool = False
    failure_reason: str | None = None
    failure_time_s: float | None = None
    settings: dict[str, Any] = field(default_factory=dict)

    def as_json(self) -> dict[str, Any]:
        """The run.json document."""
        return {
            "parameters": self.config.as_dict(),
            "settings": self.settings,
            "fell": self.fell,
            "failure": (
                {"reason": self.failure_reason, "time_s": self.failure_time_s}
                if self.fell
                else None
            ),
            "ticks": self.ticks,
        }


def plant_step(
    lip: LipModel,
    state: np.ndarray,
    zmp_velocity_mps: np.ndarray,
    t_s: float,
    dt_s: float,
    push: ForceProfile | None,
) -> np.ndarray:
    """Integrate the plant over [t, t + dt), exactly, splitting where the force changes."""
    cuts = [t_s]
    if push is not None:
        cuts += push.changes_within(t_s, t_s + dt_s)
    cuts.append(t_s + dt_s)
    for begin, end in zip(cuts[:-1], cuts[1:]):
        force = np.zeros(2) if push is None else push.force_at(0.5 * (begin + end))
        state = lip.step(state, zmp_velocity_mps, end - begin, force)
    return state


#: a fallen LipPlant is no longer integrated once its CoM is this many divergence thresholds
#: from the ZMP: the LIP does not describe a robot lying on the floor, and its state stays finite
FALLEN_THRESHOLDS = 10.0


class LipPlant:
    """The robot of the lip_plant_node: the LIP under the commanded ZMP velocity and forces.

    Each period is integrated by plant_step under `forces`; divergence() tells the fall. A fallen
    plant goes on until its CoM is FALLEN_THRESHOLDS thresholds from the ZMP, then lies still.
    It starts at rest where the controller's walk starts (initial_state), unless given a state.
    """

    def __init__(self, config: RobotConfig, state: np.ndarray | None = None) -> None:
        self.config = config
        self.lip = LipModel(config.eta, config.mass_kg)
        self.state = initial_state(config) if state is None else np.array(state, dtype=float)
        self.forces = ForceSchedule()
        self.fell: str | None = None  # the failure message, once fallen
        self.frozen = False

    def step(self, zmp_velocity_mps: np.ndarray, t_s: float, dt_s: float) -> str | None:
        """Integrate [t_s, t_s + dt_s); the failure message when the plant has just fallen."""
        if self.fell is not None and not self.frozen:
            offset = self.state[:, 0] - self.state[:, 2]
            self.frozen = (
                float(np.hypot(*offset)) > FALLEN_THRESHOLDS * self.config.divergence_threshold_m
            )
        if self.frozen:  # lying on the floor
            self.state[:, 1] = 0.0
        else:
            self.state = plant_step(self.lip, self.state, zmp_velocity_mps, t_s, dt_s, self.forces)
        if self.fell is not None:
            return None
        self.fell = divergence(self.config, self.state)
        return self.fell


class ClosedLoop:
    """IS-MPC (with an optional timing adapter) walking the LIP plant.

    It composes what the nodes run separately: the footstep schedule (footstep_plan_node), the
    timing adapter (sta_node), the gait generator (gait_generator_node) and the plant
    (lip_plant_node), in the order of one control cycle.

    The velocity command (vx, vy) [m/s] and yaw_rate_rad_s [rad/s] are a twist in the robot's
    base frame (candidate_generator.py). With `footstep_plan` (footsteps j = 1.. after the
    standing start, each with its yaw) the walk follows that finite plan instead of the
    command, and ends standing (see gait.py); follow_plan() hands a plan over later, as the
    footstep_plan_node does.
    """

    def __init__(
        self,
        config: RobotConfig,
        velocity_mps: tuple[float, float] | None = None,
        timing_adapter: TimingAdapter | None = None,
        backend: str | None = None,
        first_support_side: int = RIGHT,
        footstep_plan: Sequence[CandidateFootstep] | None = None,
        yaw_rate_rad_s: float = 0.0,
    ) -> None:
        self.config = config
        self.lip = LipModel(config.eta, config.mass_kg)
        self.generator = VelocityFootstepGenerator(config, velocity_mps, yaw_rate_rad_s)
        self.schedule = GaitSchedule.standing_start(
            config, self.generator, first_support_side=first_support_side
        )
        self.gait = GaitGenerator(
            config, standing_feet(self.schedule), first_support_side, backend
        )
        self.mpc = self.gait.mpc
        self.timing_adapter = timing_adapter
        self.touchdowns = TouchdownTracker()
        self.tick = 0
        if footstep_plan is None:
            self.state = initial_state(config, velocity_mps, first_support_side, yaw_rate_rad_s)
        else:
            self.follow_plan(footstep_plan, keep_next=False)
            self.state = feasible_start(config, self.schedule.window(0.0))

    def follow_plan(self, footsteps: Sequence[CandidateFootstep], keep_next: bool = True) -> None:
        """Follow a finite external plan from now on, as given (GaitSchedule.set_candidates).

        Raises:
            PlanError: the plan cannot follow the schedule (the schedule is unchanged).

        """
        self.schedule.set_candidates(footsteps, keep_next)
        self.schedule.generator = None

    @property
    def time_s(self) -> float:
        """Current time t_k = k delta [s]."""
        return self.tick * self.config.sampling_time_s

    @property
    def swing(self) -> SwingFoot:
        """The swing foot of the current step."""
        return self.gait.swing

    @property
    def last_solution(self) -> MpcSolution | None:
        """The last IS-MPC solution found."""
        return self.gait.last_solution

    def timing_context(self, t_s: float, plan: FootstepPlan) -> TimingContext:
        """What the timing adapter needs at t_s besides the plan and the LIP state.

        The touch-down is read from the plans, as the sta_node reads it (TouchdownTracker); it
        is the schedule's support_touchdown_time_s.
        """
        return self.touchdowns.context(
            t_s, plan, self.gait.swing.position.copy(), self.gait.previous_target_in_world
        )

    def step(
        self, push: Push | None = None, on_solution: Callable[[dict[str, Any]], None] | None = None
    ) -> dict[str, Any]:
        """Run one sampling interval; returns the tick record ("fell" set on failure)."""
        cfg = self.config
        t = self.time_s
        record: dict[str, Any] = {"t": round(t, 9)}
        if self.schedule.landing_due(t):
            if self.schedule.next_is_standing:  # no foot lands: the ZMP goes to the midpoint
                self.schedule.land(0.0, 0.0)
            else:
                landed = self.gait.land()
                self.schedule.land(landed[0], landed[1])
                record["landed"] = self.gait.support_side
        plan = self.schedule.window(t)
        if int(plan.sides[1]) != self.gait.support_side:
            self.gait.land()  # a walk resumed from rest starts on the other foot
        self.touchdowns.observe(plan)  # every support, before STA may re-time its ramp
        # IS-MPC's per-plan data for the candidate window, built as the gait generator node
        # builds them: when the candidate timing comes, while STA works (its own process)
        prepare_started = time.perf_counter()
        self.gait.prepare(plan, t)
        record["prepare_time_s"] = time.perf_counter() - prepare_started
        candidate_next = plan.next_landing_time_s
        in_ds = plan.is_double_support(t)
        sta_started = time.perf_counter()
        decision = None
        if self.timing_adapter is not None:
            decision = self.timing_adapter.adapt(t, plan, self.state, self.timing_context(t, plan))
            if decision.landing_time_s is not None:
                self.schedule.shift_next_landing(
                    decision.landing_time_s, in_ds, decision.following_step_s
                )
                plan = self.schedule.window(t)
        sta_time = time.perf_counter() - sta_started

        solution = self.gait.solve(t, plan, self.state)
        record.update(
            tick_record(
                cfg,
                self.state,
                plan,
                in_ds,
                candidate_next,
                solution,
                self.gait.swing.position,
                self.gait.swing.yaw_rad,
            )
        )
        if decision is not None:
            record["sta_status"] = str(decision.status)  # the StaStatus's value, a plain str
            record["sta_time_s"] = sta_time
            record.update(decision.report)
        if not solution.found:
            record["fell"] = f"IS-MPC QP failed ({solution.status})"
            return record
        if on_solution is not None:
            on_solution(record)

        self.gait.advance_swing(t, plan, solution)
        self.state = plant_step(
            self.lip, self.state, solution.zmp_velocity_mps, t, cfg.sampling_time_s, push
        )
        self.tick += 1
        failure = divergence(cfg, self.state)
        if failure:
            record["fell"] = failure
        return record


def feasible_start(config: RobotConfig, plan: FootstepPlan, margin_m: float = 5e-3) -> np.ndarray:
    """LIP state at rest: CoM and ZMP at the midpoint of the feet, when that is feasible.

    With a very small footprint (d_z = 0.01 m) the midpoint lies outside the feasibility
    region F^0 of the first step (QP-MPC would be infeasible at t = 0); the CoM and the ZMP
    then start, still at rest, at the middle of F^0 on that axis (toward the first support
    foot). `margin_m` covers QP-MPC's discretization of the first interval.
    """
    from .feasibility import feasibility_coefficients

    bounds = feasibility_coefficients(0.0, plan, config).bounds()
    state = np.zeros((2, 3))
    for axis in range(2):
        lo, hi = bounds[2 * axis], bounds[2 * axis + 1]
        if not lo + margin_m <= 0.0 <= hi - margin_m:
            state[axis, 0] = state[axis, 2] = 0.5 * (lo + hi)
    return state


def initial_state(
    config: RobotConfig,
    velocity_mps: tuple[float, float] | None = None,
    first_support_side: int = RIGHT,
    yaw_rate_rad_s: float = 0.0,
) -> np.ndarray:
    """LIP state (2, 3) a walk from rest starts in: feasible_start on the standing plan.

    The plant (core loop or lip_plant_node) and the controller then agree on t = 0 for every
    footprint, including the point-like feet of Sect. V-B.
    """
    schedule = GaitSchedule.standing_start(
        config,
        VelocityFootstepGenerator(config, velocity_mps, yaw_rate_rad_s),
        first_support_side=first_support_side,
    )
    return feasible_start(config, schedule.window(0.0))


def standing_feet(schedule: GaitSchedule) -> dict[int, np.ndarray]:
    """Both feet on the ground at the start of a walk: the support one and the other."""
    support, previous = schedule.support, schedule.previous
    return {
        support.side: np.array([support.x_m, support.y_m, 0.0]),
        previous.side: np.array([previous.x_m, previous.y_m, 0.0]),
    }


def divergence(config: RobotConfig, state: np.ndarray) -> str | None:
    """The failure message when the CoM has diverged from the ZMP (None otherwise)."""
    gap = np.abs(state[:, 0] - state[:, 2])
    if np.max(gap) > config.divergence_threshold_m or not np.all(np.isfinite(state)):
        return (
            f"CoM diverged from the ZMP by {np.max(gap):.3f} m "
            f"(> {config.divergence_threshold_m:g} m)"
        )
    return None


def tick_record(
    config: RobotConfig,
    state: np.ndarray,
    plan: FootstepPlan,
    in_ds: bool,
    candidate_next_landing_s: float,
    solution: MpcSolution,
    swing_position: np.ndarray,
    swing_yaw_rad: float = 0.0,
) -> dict[str, Any]:
    """The run.json record of one IS-MPC tick (without the STA part); yaws in [rad]."""
    xu = divergent_component(state, config.eta)
    record: dict[str, Any] = {
        "com": state[:, 0].tolist(),
        "com_velocity": state[:, 1].tolist(),
        "zmp": state[:, 2].tolist(),
        "x_u": float(xu[0]),
        "y_u": float(xu[1]),
        "double_support": in_ds,
        "previous_footstep": plan.positions_in_world[0].tolist(),
        "support_footstep": plan.positions_in_world[1].tolist(),
        "support_side": int(plan.sides[1]),
        "support_ramp_s": [float(plan.landing_times_s[1]), float(plan.ds_end_times_s[1])],
        # theta_j [rad] of footsteps j = -1, 0 and of the candidates, in that order
        "footstep_yaws": plan.yaws_rad.tolist(),
        "candidates": [
            [float(p[0]), float(p[1]), int(s), float(ts), float(te)]
            for p, s, ts, te in zip(
                plan.positions_in_world[2:],
                plan.sides[2:],
                plan.landing_times_s[2:],
                plan.ds_end_times_s[2:],
            )
        ],
        "candidate_next_landing_s": candidate_next_landing_s,
        "adapted_next_landing_s": plan.next_landing_time_s,
        "swing_foot": np.asarray(swing_position).tolist(),
        "swing_foot_yaw": float(swing_yaw_rad),
        "qp_status": solution.status,
        "qp_build_time_s": solution.build_time_s,
        "qp_solve_time_s": solution.solve_time_s,
        "num_footsteps_in_horizon": solution.num_footsteps_in_horizon,
    }
    if plan.sides[0] == plan.sides[1]:
        # the walk stands: the support footstep is the midpoint, the foot on its side is j = -1
        record["standing"] = True
    if solution.found:
        record["chosen_footsteps"] = solution.footsteps_in_world[
            : max(solution.num_footsteps_in_horizon, 1)
        ].tolist()
        record["next_zmp"] = solution.zmp_trajectory_in_world[0].tolist()
    return record


def feet_in_world(tick: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Left and right sole positions (x, y, z) of a tick record.

    The support footstep is on the ground, the swing foot where the record says it is. When
    the walk stands (a finite plan's end) the support footstep is the midpoint of the feet: the
    foot on the support side is then footstep j = -1.
    """
    support = np.array(
        [*tick["previous_footstep" if tick.get("standing") else "support_footstep"][:2], 0.0]
    )
    swing = np.asarray(tick["swing_foot"], dtype=float)
    return (support, swing) if tick["support_side"] == LEFT else (swing, support)


def simulate(
    config: RobotConfig,
    duration_s: float,
    velocity_mps: tuple[float, float] | None = None,
    push: Push | None = None,
    timing_adapter: TimingAdapter | None = None,
    backend: str | None = None,
    settings: dict[str, Any] | None = None,
    first_support_side: int = RIGHT,
    footstep_plan: Sequence[CandidateFootstep] | None = None,
    yaw_rate_rad_s: float = 0.0,
) -> SimulationResult:
    """Walk for duration_s [s]; stop at the first failure.

    The walk follows the twist command in the robot's base frame (velocity_mps [m/s],
    yaw_rate_rad_s [rad/s]) or, when given, the finite footstep_plan.
    """
    check_duration(duration_s)
    loop = ClosedLoop(
        config,
        velocity_mps,
        timing_adapter,
        backend,
        first_support_side,
        footstep_plan,
        yaw_rate_rad_s,
    )
    result = SimulationResult(config=config, ticks=[], settings=dict(settings or {}))
    return run_until_failure(loop, push, duration_s, result)


def check_duration(duration_s: float) -> None:
    """Raises ConfigError unless duration_s is a positive number of seconds."""
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ConfigError("duration", duration_s, "must be a positive number of seconds")


def run_until_failure(
    loop: Any, push: Push | None, duration_s: float, result: SimulationResult
) -> SimulationResult:
    """Step a closed loop for duration_s [s] and stop at its first failure.

    `loop` is anything with ``step(push) -> record`` (IS-MPC's or the DCM method's).
    """
    for _ in range(int(round(duration_s / result.config.sampling_time_s))):
        record = loop.step(push)
        result.ticks.append(record)
        if "fell" in record:
            result.fell = True
            result.failure_reason = record["fell"]
            result.failure_time_s = record["t"]
            break
    return result

"""The NAO push campaign (issue 18): success rate against push size, with and without STA.

A campaign pushes the simulated NAO (the MuJoCo body, ``ismpc_ros/sim``) while it walks, many
times, each trial a fresh body and controller, and tabulates how often it recovers at each push
size, with 95% Wilson intervals. Each trial draws, from the campaign seed and its own index:

- the push time, uniform over one gait cycle (two steps) from ``window_start_s``: the push
  phase; the record gives the phase within the step, the swing side and whether both feet
  were on the ground;
- model errors (``ModelErrorRanges``): every link's mass scaled within +-5%, the whole-body
  CoM moved within 1 cm (horizontally), the sole-ground friction in [0.6, 1.0], sensor noise
  (IMU gyro, accelerometer and orientation, joint encoders: each standard deviation uniform up
  to its maximum, seeded).

The draws of a trial index are shared by every push size and by both modes: with and without
STA meet the same body, the same noise and the same push phase (paired trials), so the curves
compare the controllers, not the draws.

A push is either a force of ``impulse_ns / push_duration_s`` on the torso (at the torso strike
box centre, as nao_sim_node's ``external_wrench``) for ``push_duration_s``, or a pendulum strike
(Fig. 9: mass, length, release angle; released so that it strikes at the drawn time; its
impulse is measured from the bob's speed before and after).

Two engines run the same trial:

- ``graph`` (the default of the command line): the whole node graph as processes (plan, STA,
  gait generator, the NAO bridge, the state estimator, nao_sim_node), lock-step and
  deterministic, each trial in its own ROS_DOMAIN_ID; the model errors go to nao_sim_node as
  node-scoped parameters (``nao_sim_node:mass_scale`` ...), which the other nodes never see;
- ``offline``: ``run_body_walk`` in one process (the same closed loop, equal to the graph to
  1e-9 on the state estimate), about twenty times cheaper: for exploring push sizes;
- ``lip``: no body at all, the controller's own model (``core.simulation.simulate``: the LIP
  of ``params/nao.yaml`` pushed by the same force at the same time; the body's draws do not
  apply, a pendulum neither): what STA does where the model is exact.

Trials run in parallel, one per worker process (spawned), with a progress bar on stderr.

What ends a trial is recorded distinctly: ``controller_stop`` (IS-MPC infeasible: in the graph
the gait generator holds its last reference and the bridge ramps the stiffness down, a final
stop; offline the loop stops there) or ``fall`` (the body's detector: torso tilt over 45 deg or
torso under 0.2 m while the controller still ran). A graph trial after a controller stop also
records whether and when the limp body then fell.
"""

from __future__ import annotations

import json
import math
import os
import re
import sys
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import ConfigError

#: the direction a push pushes the robot in, in the ground plane [deg] (0: +x, the walking
#: direction; "front" is the project's frontal push, as the demo's (12, 0) N)
DIRECTIONS_DEG = {"front": 0.0, "back": 180.0, "left": 90.0, "right": -90.0}
ENGINES = ("graph", "offline", "lip")
#: z of the two-sided 95% interval
Z_95 = 1.959963984540054
#: the ROS domains campaign trials use (tests use 40-90); concurrent trials get distinct ones
DOMAIN_BASE = 150
DOMAIN_SPAN = 80
#: the node that gets the body's trial parameters (node-scoped: no other node sees them)
SIM_NODE = "nao_sim_node"
ESTIMATOR_NODE = "state_estimator_node"


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95% by default).

    (p + z^2/2n -+ z sqrt(p (1 - p)/n + z^2/4n^2)) / (1 + z^2/n), p = successes / trials;
    (0, 1) when there are no trials.

    Raises:
        ConfigError: successes outside [0, trials], or a negative count.

    """
    if trials < 0 or not 0 <= successes <= max(trials, 0):
        raise ConfigError("successes", (successes, trials), "need 0 <= successes <= trials")
    if trials == 0:
        return 0.0, 1.0
    n = float(trials)
    p = successes / n
    denominator = 1.0 + z * z / n
    center = (p + z * z / (2.0 * n)) / denominator
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / denominator
    return max(0.0, center - half), min(1.0, center + half)


@dataclass(frozen=True)
class ModelErrorRanges:
    """How far each trial's body may differ from the model the controller has.

    Attributes:
        mass_scale: every link's mass (and inertia) scaled uniformly within this range.
        com_offset_max_m: the whole-body CoM moved horizontally, uniformly within a disc of
            this radius [m] (torso frame).
        friction: sole-ground friction coefficient, uniform in this range.
        gyro_noise_max_radps: the gyro noise std, uniform in [0, this] [rad/s].
        accel_noise_max_mps2: the accelerometer noise std, uniform in [0, this] [m/s^2].
        orientation_noise_max_rad: the IMU orientation noise std, uniform in [0, this] [rad].
        joint_noise_max_rad: the joint encoder noise std, uniform in [0, this] [rad] (NAO's
            12-bit magnetic encoders: 0.0015 rad per count).

    """

    mass_scale: tuple[float, float] = (0.95, 1.05)
    com_offset_max_m: float = 0.01
    friction: tuple[float, float] = (0.6, 1.0)
    gyro_noise_max_radps: float = 0.01
    accel_noise_max_mps2: float = 0.1
    orientation_noise_max_rad: float = 0.0002
    joint_noise_max_rad: float = 0.0004


#: no model errors at all (the nominal body, no noise)
NO_MODEL_ERRORS = ModelErrorRanges((1.0, 1.0), 0.0, (1.0, 1.0), 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class CampaignSpec:
    """What a campaign runs.

    Attributes:
        robot: the robot (a body exists for nao only).
        direction: front, back, left or right (DIRECTIONS_DEG).
        impulses_ns: the push sizes [N s] (force pushes); ignored with a pendulum.
        push_duration_s: how long a force push lasts [s].
        pendulum: (mass [kg], length [m]) of the pendulum; its sizes are ``pendulum_angles_deg``.
        pendulum_angles_deg: the release angles [deg], one push size each.
        sta_modes: the modes to run (True: IS-MPC with STA).
        trials: trials per push size and mode.
        seed: the campaign seed (every draw of every trial follows from it).
        engine: graph or offline.
        workers: parallel trials (processes).
        window_start_s: the push window starts here [s] (the walk is steady by then).
        recovery_s: the walk goes on this long after the push window's end [s].
        model_errors: the ranges of the drawn model errors.
        keep_bags: keep each graph trial's bag and logs (otherwise only those of trials that
            could not run: outcome error).
        out_dir: where graph trials write their bags and logs.
        phase_paired: each trial pushes at its drawn phase of its own gait (see
            ``aligned_trial``), not at the drawn time: both modes meet the same phase.
        velocity_fusion_s: the state estimator's CoM velocity fused with the accelerometer,
            this time constant [s] (LegOdometry; 0: odometry's backward difference alone).

    """

    robot: str = "nao"
    direction: str = "front"
    impulses_ns: tuple[float, ...] = (2.0,)
    push_duration_s: float = 0.04
    pendulum: tuple[float, float] | None = None
    pendulum_angles_deg: tuple[float, ...] = ()
    sta_modes: tuple[bool, ...] = (True, False)
    trials: int = 20
    seed: int = 0
    engine: str = "graph"
    workers: int = 2
    window_start_s: float = 2.5
    recovery_s: float = 3.0
    model_errors: ModelErrorRanges = field(default_factory=ModelErrorRanges)
    keep_bags: bool = False
    out_dir: str = "out/campaign"
    phase_paired: bool = False
    velocity_fusion_s: float = 0.0

    def __post_init__(self) -> None:
        if self.robot != "nao":
            raise ConfigError("robot", self.robot, "a campaign needs a body: nao only")
        if self.direction not in DIRECTIONS_DEG:
            raise ConfigError("direction", self.direction, f"one of {', '.join(DIRECTIONS_DEG)}")
        if self.engine not in ENGINES:
            raise ConfigError("engine", self.engine, f"one of {', '.join(ENGINES)}")
        if not 1 <= self.trials <= 10_000:
            raise ConfigError("trials", self.trials, "must be in [1, 10000]")
        if not 1 <= self.workers <= 64:
            raise ConfigError("workers", self.workers, "must be in [1, 64]")
        if not self.sta_modes:
            raise ConfigError("sta", self.sta_modes, "at least one mode")
        if self.phase_paired and self.pendulum is not None:
            raise ConfigError("phase_paired", True, "force pushes only (a pendulum is released)")
        if self.engine == "lip" and self.pendulum is not None:
            raise ConfigError("engine", self.engine, "a pendulum strikes a body: graph or offline")
        if self.pendulum is None:
            if not self.impulses_ns or not all(
                math.isfinite(v) and 0.0 < v <= 100.0 for v in self.impulses_ns
            ):
                raise ConfigError("impulse", self.impulses_ns, "impulses in (0, 100] N s")
            if not (math.isfinite(self.push_duration_s) and 0.005 <= self.push_duration_s <= 1):
                raise ConfigError("push_duration_s", self.push_duration_s, "in [0.005, 1] s")
        else:
            mass, length = self.pendulum
            if not (0.0 < mass <= 100.0 and 0.05 <= length <= 5.0):
                raise ConfigError("pendulum", self.pendulum, "mass in (0, 100], length [0.05, 5]")
            if not self.pendulum_angles_deg or not all(
                0.1 <= a <= 90.0 for a in self.pendulum_angles_deg
            ):
                raise ConfigError("pendulum angles", self.pendulum_angles_deg, "in [0.1, 90]")
        for name in ("window_start_s", "recovery_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.5 <= value <= 60.0):
                raise ConfigError(name, value, "must be in [0.5, 60] s")
        if not (math.isfinite(self.velocity_fusion_s) and 0.0 <= self.velocity_fusion_s <= 1.0):
            raise ConfigError("velocity_fusion_s", self.velocity_fusion_s, "must be in [0, 1] s")

    @property
    def levels(self) -> tuple[float, ...]:
        """The push sizes: impulses [N s], or pendulum release angles [deg]."""
        return self.pendulum_angles_deg if self.pendulum is not None else self.impulses_ns

    @property
    def level_unit(self) -> str:
        """The unit of a push size."""
        return "deg" if self.pendulum is not None else "N s"


@dataclass(frozen=True)
class Trial:
    """One trial: a push on a body with its drawn model errors, one mode.

    Attributes:
        index: the trial's number in its campaign.
        draw: the draw index (shared by the push sizes and the modes).
        seed: the campaign seed.
        sta: with STA.
        direction: front, back, left or right.
        level: the push size (impulse [N s], or the pendulum's release angle [deg]).
        push_time_s: when the push starts (force) or the pendulum strikes (planned) [s].
        phase_in_cycle: the drawn push phase in [0, 1) over the gait cycle (two steps).
        push_duration_s: force push duration [s] (0 with a pendulum).
        pendulum: (mass [kg], length [m], angle [deg], release [s]) or None.
        duration_s: the walk's duration [s].
        mass_scale: the links' mass scale.
        com_offset_m: the whole-body CoM offset, torso frame [m].
        friction: sole-ground friction.
        gyro_noise_radps: IMU gyro noise std.
        accel_noise_mps2: accelerometer noise std.
        orientation_noise_rad: IMU orientation noise std.
        joint_noise_rad: joint encoder noise std.
        noise_seed: the body's noise seed.
        phase_paired: push_time_s is the drawn phase of the trial's own gait cycle from
            window_start_s (set by ``aligned_trial``), not window_start_s + phase x 1 s.
        window_start_s: where the push window starts [s].
        velocity_fusion_s: the estimator's velocity fusion time constant [s] (0: off).

    """

    index: int
    draw: int
    seed: int
    sta: bool
    direction: str
    level: float
    push_time_s: float
    phase_in_cycle: float
    push_duration_s: float
    pendulum: tuple[float, float, float, float] | None
    duration_s: float
    mass_scale: float
    com_offset_m: tuple[float, float, float]
    friction: float
    gyro_noise_radps: float
    accel_noise_mps2: float
    orientation_noise_rad: float
    joint_noise_rad: float
    noise_seed: int
    phase_paired: bool = False
    window_start_s: float = 2.5
    velocity_fusion_s: float = 0.0

    @property
    def direction_xy(self) -> tuple[float, float]:
        """The unit push direction in the ground plane."""
        angle = math.radians(DIRECTIONS_DEG[self.direction])
        return (round(math.cos(angle), 12), round(math.sin(angle), 12))

    @property
    def force_n(self) -> tuple[float, float]:
        """The force of a force push [N] (world x, y)."""
        if self.pendulum is not None:
            return (0.0, 0.0)
        magnitude = self.level / self.push_duration_s
        dx, dy = self.direction_xy
        return (magnitude * dx, magnitude * dy)


def pendulum_fall_time_s(length_m: float, angle_deg: float, gravity_mps2: float = 9.81) -> float:
    """Time for a pendulum released at rest from angle_deg to reach the bottom [s].

    A quarter of the large-amplitude period: sqrt(L/g) K(sin^2(angle/2)), K the complete
    elliptic integral of the first kind.
    """
    from scipy.special import ellipk

    k2 = math.sin(math.radians(angle_deg) / 2.0) ** 2
    return math.sqrt(length_m / gravity_mps2) * float(ellipk(k2))


def draw_trials(spec: CampaignSpec, step_duration_s: float = 0.5) -> list[Trial]:
    """Every trial of a campaign: for each push size, each draw, each mode (seeded).

    The draw d uses numpy's generator seeded with (seed, d): the same push phase and model
    errors at every push size and in both modes.
    """
    cycle_s = 2.0 * step_duration_s
    e = spec.model_errors
    trials: list[Trial] = []
    draws = []
    for d in range(spec.trials):
        rng = np.random.default_rng((spec.seed, d))
        phase = float(rng.uniform(0.0, 1.0))
        radius = e.com_offset_max_m * math.sqrt(float(rng.uniform(0.0, 1.0)))
        heading = float(rng.uniform(0.0, 2.0 * math.pi))
        draws.append(
            {
                "phase_in_cycle": phase,
                "mass_scale": float(rng.uniform(*e.mass_scale)),
                "com_offset_m": (radius * math.cos(heading), radius * math.sin(heading), 0.0),
                "friction": float(rng.uniform(*e.friction)),
                "gyro_noise_radps": float(rng.uniform(0.0, 1.0)) * e.gyro_noise_max_radps,
                "accel_noise_mps2": float(rng.uniform(0.0, 1.0)) * e.accel_noise_max_mps2,
                "orientation_noise_rad": float(rng.uniform(0.0, 1.0))
                * e.orientation_noise_max_rad,
                "joint_noise_rad": float(rng.uniform(0.0, 1.0)) * e.joint_noise_max_rad,
                "noise_seed": int(rng.integers(0, 2**31 - 1)),
            }
        )
    duration = spec.window_start_s + cycle_s + spec.recovery_s
    for level in spec.levels:
        for d, drawn in enumerate(draws):
            push_time = spec.window_start_s + drawn["phase_in_cycle"] * cycle_s
            pendulum = None
            if spec.pendulum is not None:
                mass, length = spec.pendulum
                release = push_time - pendulum_fall_time_s(length, level)
                pendulum = (mass, length, float(level), max(release, 0.0))
            for sta in spec.sta_modes:
                trials.append(
                    Trial(
                        index=len(trials),
                        draw=d,
                        seed=spec.seed,
                        sta=sta,
                        direction=spec.direction,
                        level=float(level),
                        push_time_s=push_time,
                        push_duration_s=0.0 if pendulum else spec.push_duration_s,
                        pendulum=pendulum,
                        duration_s=round(duration, 9),
                        **drawn,
                        phase_paired=spec.phase_paired,
                        window_start_s=spec.window_start_s,
                        velocity_fusion_s=spec.velocity_fusion_s,
                    )
                )
    return trials


def support_switches(trial: Trial, engine: str) -> list[float]:
    """When the trial's walk changes support, unpushed, up to two cycles past its window [s].

    The engine's own walk (the LIP for ``lip``, the offline body loop otherwise: the graph's
    records equal its own), with the trial's body and noise: deterministic, so the pushed walk
    is the same walk up to its push.
    """
    duration = trial.window_start_s + 2.0
    if engine == "lip":
        ticks = lip_walk(trial, duration, pushed=False).ticks
        times = [tick["t"] for tick in ticks]
        sides = [tick["support_side"] for tick in ticks]
    else:
        from ..sim.body_loop import run_body_walk

        series = run_body_walk(body_walk_settings(trial, duration, pushed=False))["series"]
        times = [float(t) for t in series["t"]]
        sides = [int(v) for v in series["support_side"]]
    return [t for t, before, after in zip(times[1:], sides, sides[1:]) if before != after]


def aligned_trial(trial: Trial, engine: str) -> Trial:
    """The trial pushed at its drawn phase of its own gait (phase_paired), else as drawn.

    The cycle is the two steps from the first support change at or after the window start:
    push time = t0 + phase (t2 - t0). With STA the gait drifts before any push (STA answers the
    body's model errors and noise too), so the same drawn time meets a different phase in the
    two modes; this meets the same one.

    Raises:
        ConfigError: the unpushed walk stopped or changed support too few times.

    """
    if not trial.phase_paired:
        return trial
    switches = [t for t in support_switches(trial, engine) if t >= trial.window_start_s - 1e-9]
    if len(switches) < 3:
        raise ConfigError("phase_paired", switches, "the unpushed walk has no full cycle")
    start, end = switches[0], switches[2]
    return replace(trial, push_time_s=round(start + trial.phase_in_cycle * (end - start), 9))


# ------------------------------------------------------------------------ reading a trial


def sta_changes(
    ticks: Iterable[tuple[float, float, float, Any]],
    push_time_s: float,
    step_duration_s: float = 0.5,
) -> dict[str, Any]:
    """What STA did, from per-cycle (t, candidate next landing, adapted next landing, step).

    ``step`` identifies the current step (the support side or footstep: a new value is a new
    step). A step lands at its last adapted landing; its duration is that landing less the
    previous step's (the plan node re-plans from the adapted timing, so the candidates follow
    earlier adaptations: a step's duration, not a candidate, is what STA changed). Cycles
    adapted before the push are counted apart (STA also answers the body's model errors and
    the estimator's noise); from the push on: the cycles adapted, the first one, and the steps
    landing after the push whose duration differs from ``step_duration_s``, with the largest
    shortening and lengthening [s].
    """
    steps: list[dict[str, Any]] = []
    before = 0
    adapted_cycles = 0
    first = None
    for t, candidate, adapted, key in ticks:
        t, candidate, adapted = float(t), float(candidate), float(adapted)
        changed = abs(adapted - candidate) > 1e-9
        if t + 1e-9 < push_time_s:
            before += changed
        elif changed:
            adapted_cycles += 1
            first = t if first is None else first
        if not steps or steps[-1]["key"] != key:
            steps.append({"key": key, "from_s": t})
        steps[-1].update(until_s=t, landing_s=adapted)
    changed_steps = []
    for previous, step in zip(steps, steps[1:]):
        duration = step["landing_s"] - previous["landing_s"]
        if step["landing_s"] + 1e-9 < push_time_s or abs(duration - step_duration_s) < 1e-6:
            continue
        changed_steps.append(
            {
                "from_s": round(step["from_s"], 4),
                "landing_s": round(step["landing_s"], 4),
                "duration_s": round(duration, 4),
                "change_s": round(duration - step_duration_s, 4),
            }
        )
    changes = [s["change_s"] for s in changed_steps]
    return {
        "adapted_cycles_before_push": before,
        "adapted_cycles": adapted_cycles,
        "first_adapted_s": None if first is None else round(first, 4),
        "shortest_change_s": min(changes, default=0.0),
        "longest_change_s": max(changes, default=0.0),
        "steps": changed_steps,
    }


def push_phase(
    ticks: list[tuple[float, float, int]], push_time_s: float, config: Any
) -> dict[str, Any]:
    """Where in its step the push came, from per-cycle (t, candidate next landing, support).

    ``phase_in_step`` in [0, 1): from the step's landing (double support first) to the next;
    ``double_support``: both feet down then; ``swing``: the swinging foot (left or right).
    """
    step = config.step_duration_s
    for t, candidate, support in ticks:
        if t + 1e-9 >= push_time_s:
            phase = 1.0 - (float(candidate) - push_time_s) / step
            phase = min(max(phase, 0.0), 1.0 - 1e-9)
            return {
                "phase_in_step": round(phase, 4),
                "double_support": bool(phase * step < config.double_support_duration_s),
                "swing": "right" if support > 0 else "left",  # LEFT = +1 supports
            }
    return {"phase_in_step": None, "double_support": None, "swing": None}


_CONTROLLER_FAILURE = re.compile(r"controller: (.*) at t = ([-\d.]+) s")
_BODY_FAILURE = re.compile(r"body: (.*) at t = ([-\d.]+) s")


def _outcome(stop: float | None, fall: float | None, finished: bool) -> str:
    if stop is not None and (fall is None or stop <= fall):
        return "controller_stop"
    if fall is not None:
        return "fall"
    return "recovered" if finished else "error"


def body_options(trial: Trial) -> Any:
    """The body's SimOptions of a trial (its model errors and noise)."""
    from ..sim.mujoco_body import SimOptions

    return SimOptions(
        friction=trial.friction,
        gyro_noise_radps=trial.gyro_noise_radps,
        accel_noise_mps2=trial.accel_noise_mps2,
        orientation_noise_rad=trial.orientation_noise_rad,
        seed=trial.noise_seed,
        mass_scale=trial.mass_scale,
        com_offset_m=trial.com_offset_m,
        joint_noise_rad=trial.joint_noise_rad,
        noise_per_instant=True,
    )


def body_walk_settings(trial: Trial, duration_s: float, pushed: bool = True) -> Any:
    """The offline body walk of a trial (its body, noise, estimator), pushed or not."""
    from ..robots.nao.body import nao_body_constants
    from ..sim.body_loop import BodyWalkSettings
    from ..sim.mujoco_body import Pendulum

    push = None
    pendulum = None
    if pushed and trial.pendulum is None:
        fx, fy = trial.force_n
        push = (fx, fy, trial.push_time_s, trial.push_duration_s)
    elif pushed and trial.pendulum is not None:
        mass, length, angle, release = trial.pendulum
        pendulum = Pendulum(mass, length, math.radians(angle), trial.direction_xy, release)
    return BodyWalkSettings(
        duration_s=duration_s,
        sta=trial.sta,
        push=push,
        push_point_m=nao_body_constants().torso_box_center_m,
        pendulum=pendulum,
        options=body_options(trial),
        state_source="estimator",
        velocity_fusion_time_constant_s=trial.velocity_fusion_s,
    )


def lip_walk(trial: Trial, duration_s: float, pushed: bool = True) -> Any:
    """The trial on the NAO LIP (core.simulation.simulate), pushed or not; its result."""
    from ..core.simulation import Push, simulate
    from ..core.sta import StepTimingAdapter
    from ..robots import load_robot

    config = load_robot("nao")
    push = Push(trial.force_n, trial.push_time_s, trial.push_duration_s) if pushed else None
    adapter = StepTimingAdapter(config) if trial.sta else None
    return simulate(config, duration_s, (0.1, 0.0), push, adapter)


def offline_trial(trial: Trial) -> dict[str, Any]:
    """Run a trial with the offline body loop (run_body_walk); its record."""
    from ..robots import load_robot
    from ..sim.body_loop import run_body_walk

    started = time.monotonic()
    trial = aligned_trial(trial, "offline")
    config = load_robot("nao")
    settings = body_walk_settings(trial, trial.duration_s)
    pendulum = settings.pendulum
    result = run_body_walk(settings)
    series = result["series"]
    stop = fall = None
    stop_reason = fall_reason = None
    failure = result["failure"] or ""
    if (m := _CONTROLLER_FAILURE.match(failure)) is not None:
        stop_reason, stop = m.group(1), float(m.group(2))
    elif (m := _BODY_FAILURE.match(failure)) is not None:
        fall_reason, fall = m.group(1), float(m.group(2))
    strike: dict[str, float] = {}
    if pendulum is not None and "end_s" in result["pendulum_strike"]:
        hit = result["pendulum_strike"]
        strike = {
            "contact_s": round(hit["contact_s"] - settings.settle_s, 4),
            "bob_speed_mps": round(hit["bob_speed_before_mps"], 4),
            "impulse_ns": round(
                pendulum.mass_kg * (hit["bob_speed_before_mps"] - hit["bob_speed_after_mps"]), 4
            ),
        }
    t = series["t"]
    candidate = series["candidate_landing"]
    adapted = candidate + series["sta_shift"]
    record = _record(
        trial,
        "offline",
        outcome=_outcome(stop, fall, not result["fell"]),
        stop=(stop, stop_reason),
        fall=(fall, fall_reason),
        sta=sta_changes(
            zip(t, candidate, adapted, series["support_side"]),
            trial.push_time_s,
            config.step_duration_s,
        ),
        phase=push_phase(
            list(zip(t, candidate, series["support_side"])),
            strike.get("contact_s", trial.push_time_s),
            config,
        ),
        strike=strike,
        walked_s=result["walked_s"],
    )
    record["wall_s"] = round(time.monotonic() - started, 3)
    return record


def lip_trial(trial: Trial) -> dict[str, Any]:
    """Run a trial on the LIP the controller plans with (core.simulation); its record.

    The push is the same force over the same interval, on the LIP's CoM; the body's draws (mass,
    CoM offset, friction, noise) have nothing to act on and are kept in the record only.

    Raises:
        ConfigError: a pendulum trial (a pendulum needs a body).

    """
    from ..robots import load_robot

    if trial.pendulum is not None:
        raise ConfigError("engine", "lip", "a pendulum strikes a body: use graph or offline")
    started = time.monotonic()
    trial = aligned_trial(trial, "lip")
    config = load_robot("nao")
    result = lip_walk(trial, trial.duration_s)
    ticks = result.ticks
    t = [tick["t"] for tick in ticks]
    candidate = [tick["candidate_next_landing_s"] for tick in ticks]
    adapted = [tick["adapted_next_landing_s"] for tick in ticks]
    sides = [tick["support_side"] for tick in ticks]
    stop: tuple[float | None, str | None] = (None, None)
    fall: tuple[float | None, str | None] = (None, None)
    if result.fell:
        reason = str(result.failure_reason)
        if reason.startswith("IS-MPC"):
            stop = (float(result.failure_time_s), reason)
        else:  # the LIP diverged: its fall
            fall = (float(result.failure_time_s), reason)
    record = _record(
        trial,
        "lip",
        outcome=_outcome(stop[0], fall[0], not result.fell),
        stop=stop,
        fall=fall,
        sta=sta_changes(
            zip(t, candidate, adapted, sides), trial.push_time_s, config.step_duration_s
        ),
        phase=push_phase(list(zip(t, candidate, sides)), trial.push_time_s, config),
        strike={},
        walked_s=(t[-1] + config.sampling_time_s) if t else 0.0,
    )
    record["wall_s"] = round(time.monotonic() - started, 3)
    return record


def _record(
    trial: Trial,
    engine: str,
    outcome: str,
    stop: tuple[float | None, str | None],
    fall: tuple[float | None, str | None],
    sta: dict[str, Any],
    phase: dict[str, Any],
    strike: dict[str, float],
    walked_s: float,
) -> dict[str, Any]:
    push: dict[str, Any] = {"time_s": round(trial.push_time_s, 4), **phase}
    if trial.pendulum is None:
        push.update(
            {
                "impulse_ns": trial.level,
                "duration_s": trial.push_duration_s,
                "force_n": [round(v, 4) for v in trial.force_n],
            }
        )
    else:
        mass, length, angle, release = trial.pendulum
        push.update(
            {
                "pendulum": {"mass_kg": mass, "length_m": length, "angle_deg": angle},
                "release_s": round(release, 4),
                "energy_j": round(mass * 9.81 * length * (1 - math.cos(math.radians(angle))), 4),
            }
        )
        if strike:
            push.update(strike)
    return {
        "trial": asdict(trial),
        "engine": engine,
        "outcome": outcome,
        "recovered": outcome == "recovered",
        "controller_stop_s": stop[0],
        "controller_stop_reason": stop[1],
        "fall_s": fall[0],
        "fall_reason": fall[1],
        "walked_s": round(walked_s, 4),
        "push": push,
        "sta": sta,
    }


def graph_parameters(trial: Trial) -> dict[str, Any]:
    """The body's trial parameters for GraphRun.extra_parameters, scoped to nao_sim_node."""
    values = {
        "friction": trial.friction,
        "imu_gyro_noise_radps": trial.gyro_noise_radps,
        "imu_accel_noise_mps2": trial.accel_noise_mps2,
        "imu_orientation_noise_rad": trial.orientation_noise_rad,
        "joint_noise_rad": trial.joint_noise_rad,
        "seed": trial.noise_seed,
        "mass_scale": trial.mass_scale,
        "com_offset_m": [float(v) for v in trial.com_offset_m],
        "noise_per_instant": True,
    }
    scoped = {f"{SIM_NODE}:{key}": value for key, value in values.items()}
    if trial.velocity_fusion_s > 0.0:
        scoped[f"{ESTIMATOR_NODE}:velocity_fusion_time_constant_s"] = trial.velocity_fusion_s
    return scoped


def _diagnostic_events(bag: str | Path, origin_ns: int = 0) -> dict[str, Any]:
    """The first IS-MPC infeasibility and the body's fall in a graph bag, with their times."""
    from ..tools.bag import BagReader

    events: dict[str, Any] = {}
    held = re.compile(r"cycle ([-\d.]+) s: IS-MPC infeasible \((.*)\); reference held")
    fell = re.compile(r"t = ([-\d.]+) s: fell \((.*)\)")
    with BagReader(bag) as reader:
        for record in reader.messages(["/diagnostics"]):
            msg = record.message
            for status in msg.status:
                if "gait_generator_node" in status.name and "stop_s" not in events:
                    if (m := held.search(status.message)) is not None:
                        events["stop_s"] = float(m.group(1))
                        events["stop_reason"] = f"IS-MPC infeasible ({m.group(2)})"
                elif "nao_sim_node" in status.name and "fall_s" not in events:
                    if (m := fell.search(status.message)) is not None:
                        events["fall_s"] = float(m.group(1))
                        events["fall_reason"] = m.group(2)
    return events


def graph_trial(trial: Trial, out_dir: str | Path, domain_id: int, keep: bool) -> dict[str, Any]:
    """Run a trial through the whole node graph (lock-step, on the body); its record."""
    import shutil

    from ..robots import load_robot
    from ..tools.graph import GraphRun, analyze_bag, run_graph

    started = time.monotonic()
    trial = aligned_trial(trial, "graph")
    config = load_robot("nao")
    out = Path(out_dir) / f"trial_{trial.index:04d}"
    pendulum = None
    push = None
    if trial.pendulum is None:
        fx, fy = trial.force_n
        push = (fx, fy, trial.push_time_s, trial.push_duration_s)
    else:
        mass, length, angle, release = trial.pendulum
        pendulum = (mass, length, angle, release, DIRECTIONS_DEG[trial.direction])
    run = GraphRun(
        robot="nao",
        plant="mujoco",
        state_source="estimator",
        duration_s=trial.duration_s,
        sta=trial.sta,
        push=push,
        pendulum=pendulum,
        real_time_factor=0.0,
        out_dir=out,
        domain_id=domain_id,
        timeout_s=120.0 + 20.0 * trial.duration_s,
        extra_parameters=graph_parameters(trial),
    )
    result = run_graph(run)
    analysis = analyze_bag(result["bag"], config.eta)
    ticks = analysis["ticks"]
    sim = analysis["diagnostics"].get(f"ismpc_ros: {SIM_NODE}", {})
    events = _diagnostic_events(result["bag"])
    finished = float(sim.get("sim_time_s", 0.0)) >= trial.duration_s - 1e-6
    stop = events.get("stop_s")
    gait = analysis["diagnostics"].get("ismpc_ros: gait_generator_node", {})
    if stop is None and int(gait.get("qp_failures", "0")) > 0:
        stop = ticks[-1]["t"] if ticks else 0.0  # counted, its message not recorded
    if stop is not None:  # the controller has stopped: its later cycles time nothing
        ticks = [e for e in ticks if e["t"] < stop - 1e-9]
    timing = [
        (
            e["t"],
            e["candidate_next_landing_s"],
            e["adapted_next_landing_s"],
            tuple(round(v, 6) for v in e["support_footstep"]),
        )
        for e in ticks
        if "candidate_next_landing_s" in e and "adapted_next_landing_s" in e
    ]
    sides = [
        (e["t"], e["candidate_next_landing_s"], e["support_side"])
        for e in ticks
        if "candidate_next_landing_s" in e
    ]
    strike = {}
    if "pendulum_impulse_Ns" in sim:
        strike = {
            "contact_s": float(sim["pendulum_contact_s"]),
            "bob_speed_mps": float(sim["pendulum_bob_speed_mps"]),
            "impulse_ns": float(sim["pendulum_impulse_Ns"]),
        }
    outcome = _outcome(stop, events.get("fall_s"), finished)
    record = _record(
        trial,
        "graph",
        outcome=outcome,
        stop=(stop, events.get("stop_reason")),
        fall=(events.get("fall_s"), events.get("fall_reason")),
        sta=sta_changes(timing, trial.push_time_s, config.step_duration_s),
        phase=push_phase(sides, strike.get("contact_s", trial.push_time_s), config),
        strike=strike,
        walked_s=float(sim.get("sim_time_s", 0.0)),
    )
    if outcome == "error":
        record["exit_codes"] = result["exit_codes"]
    record["domain_id"] = domain_id
    if keep or outcome == "error":
        record["bag"] = result["bag"]
    else:
        shutil.rmtree(out, ignore_errors=True)
    record["wall_s"] = round(time.monotonic() - started, 3)
    return record


def _worker(args: tuple[Trial, str, str, int, bool]) -> dict[str, Any]:
    trial, engine, out_dir, domain_id, keep = args
    if engine == "offline":
        return offline_trial(trial)
    if engine == "lip":
        return lip_trial(trial)
    return graph_trial(trial, out_dir, domain_id, keep)


# ------------------------------------------------------------------------ the campaign


class Progress:
    """A one-line progress bar on a stream: done/total, recovered, elapsed, remaining."""

    def __init__(self, total: int, stream: Any = sys.stderr, width: int = 30) -> None:
        self.total = total
        self.stream = stream
        self.width = width
        self.done = 0
        self.recovered = 0
        self.started = time.monotonic()

    def update(self, record: dict[str, Any]) -> None:
        """Count a finished trial and redraw."""
        self.done += 1
        self.recovered += bool(record.get("recovered"))
        elapsed = time.monotonic() - self.started
        filled = int(self.width * self.done / max(self.total, 1))
        left = elapsed / self.done * (self.total - self.done)
        self.stream.write(
            f"\rcampaign [{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total}"
            f" trials, {self.recovered} recovered, {elapsed / 60:.1f} min, ~{left / 60:.1f} min"
            " left"
        )
        if self.done == self.total:
            self.stream.write("\n")
        self.stream.flush()


def run_campaign(
    spec: CampaignSpec,
    progress: bool = True,
    on_record: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Run every trial of the campaign in parallel; the records, the table, the speed."""
    from ..robots import load_robot

    config = load_robot(spec.robot)
    trials = draw_trials(spec, config.step_duration_s)
    salt = os.getpid() % DOMAIN_SPAN
    jobs = [
        (
            trial,
            spec.engine,
            spec.out_dir,
            DOMAIN_BASE + (salt + trial.index) % DOMAIN_SPAN,
            spec.keep_bags,
        )
        for trial in trials
    ]
    bar = Progress(len(jobs)) if progress else None
    records: list[dict[str, Any]] = []
    started = time.monotonic()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    with ProcessPoolExecutor(max_workers=spec.workers, mp_context=get_context("spawn")) as pool:
        futures = [pool.submit(_worker, job) for job in jobs]
        for future in as_completed(futures):
            record = future.result()
            records.append(record)
            if bar is not None:
                bar.update(record)
            if on_record is not None:
                on_record(record)
    wall = time.monotonic() - started
    records.sort(key=lambda r: r["trial"]["index"])
    rows = summarize(records)
    return {
        "spec": _spec_dict(spec),
        "rows": rows,
        "withstood": largest_withstood(rows),
        "records": records,
        "wall_time_s": round(wall, 2),
        "trials_per_minute": round(len(records) / wall * 60.0, 2) if wall > 0 else None,
        "cpu_count": os.cpu_count(),
    }


def _spec_dict(spec: CampaignSpec) -> dict[str, Any]:
    out = asdict(spec)
    out["levels"] = list(spec.levels)
    out["level_unit"] = spec.level_unit
    return out


def summarize(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (direction, push size, mode): trials, recoveries, rate, 95% Wilson interval.

    Trials that could not run (outcome ``error``) are counted apart, not as failures.
    """
    groups: dict[tuple[str, float, bool], list[dict[str, Any]]] = {}
    for r in records:
        t = r["trial"]
        groups.setdefault((t["direction"], t["level"], t["sta"]), []).append(r)
    rows = []
    for (direction, level, sta), group in sorted(groups.items(), key=lambda kv: kv[0]):
        valid = [r for r in group if r["outcome"] != "error"]
        n = len(valid)
        k = sum(r["recovered"] for r in valid)
        low, high = wilson_interval(k, n)
        changes = [r["sta"] for r in valid if r["sta"]["adapted_cycles"]]
        impulses = [
            r["push"]["impulse_ns"] for r in valid if r["push"].get("impulse_ns") is not None
        ]
        rows.append(
            {
                "direction": direction,
                "level": level,
                "sta": sta,
                "trials": n,
                "recovered": k,
                "rate": round(k / n, 4) if n else None,
                "wilson_95": [round(low, 4), round(high, 4)],
                "controller_stops": sum(r["outcome"] == "controller_stop" for r in valid),
                "falls": sum(r["outcome"] == "fall" for r in valid),
                "errors": len(group) - n,
                "impulse_ns_mean": round(float(np.mean(impulses)), 4) if impulses else None,
                "sta_trials": len(changes),
                "sta_shortest_s": min((c["shortest_change_s"] for c in changes), default=0.0),
                "sta_longest_s": max((c["longest_change_s"] for c in changes), default=0.0),
                "sta_steps_changed_mean": round(
                    float(np.mean([len(c["steps"]) for c in changes])), 2
                )
                if changes
                else 0.0,
            }
        )
    return rows


def largest_withstood(rows: list[dict[str, Any]], rate: float = 0.9) -> dict[str, Any]:
    """Per direction and mode, the largest push size recovered in at least `rate` of trials.

    Also ``below_all_smaller``: the largest size such that it and every smaller size reached
    the rate (the range withstood without a gap); None when no size did.
    """
    out: dict[str, Any] = {}
    for row in rows:
        key = f"{row['direction']} STA {'on' if row['sta'] else 'off'}"
        entry = out.setdefault(key, {"largest": None, "contiguous": None, "ok": True})
        passed = row["rate"] is not None and row["rate"] >= rate
        if passed:
            entry["largest"] = row["level"]
            if entry["ok"]:
                entry["contiguous"] = row["level"]
        else:
            entry["ok"] = False
    for entry in out.values():
        del entry["ok"]
    return out


def format_table(rows: list[dict[str, Any]], unit: str = "N s") -> str:
    """The campaign's table (Markdown)."""
    lines = [
        f"| direction | push [{unit}] | STA | recovered | rate | 95% Wilson | controller stops "
        "| falls | STA changes (trials; shortest / longest step change) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        low, high = r["wilson_95"]
        size = f"{r['level']:g}"
        if unit != "N s" and r["impulse_ns_mean"] is not None:
            size += f" ({r['impulse_ns_mean']:.2f} N s)"
        sta = (
            f"{r['sta_trials']}; {r['sta_shortest_s']:+.3f} / {r['sta_longest_s']:+.3f} s"
            if r["sta_trials"]
            else "none"
        )
        rate = "" if r["rate"] is None else f"{100 * r['rate']:.0f}%"
        lines.append(
            f"| {r['direction']} | {size} | {'on' if r['sta'] else 'off'} "
            f"| {r['recovered']}/{r['trials']} | {rate} | {100 * low:.0f}-{100 * high:.0f}% "
            f"| {r['controller_stops']} | {r['falls']} | {sta} |"
            + (f" ({r['errors']} could not run)" if r["errors"] else "")
        )
    return "\n".join(lines)


def _draw_rates(ax: Any, rows: list[dict[str, Any]], unit: str, title: str) -> None:
    """Success rate against push size on one axis, both modes, 95% Wilson intervals."""
    directions = sorted({r["direction"] for r in rows})
    styles = {True: ("tab:blue", "IS-MPC with STA"), False: ("tab:red", "IS-MPC without STA")}
    markers = dict(zip(DIRECTIONS_DEG, "osv^"))
    for direction in directions:
        for sta in (True, False):
            sel = [
                r for r in rows if r["direction"] == direction and r["sta"] == sta and r["trials"]
            ]
            if not sel:
                continue
            x = np.array([r["level"] for r in sel])
            y = np.array([r["rate"] for r in sel])
            low = np.array([r["wilson_95"][0] for r in sel])
            high = np.array([r["wilson_95"][1] for r in sel])
            colour, label = styles[sta]
            ax.errorbar(
                x,
                100 * y,
                yerr=100 * np.vstack([y - low, high - y]),
                color=colour,
                marker=markers.get(direction, "o"),
                capsize=3,
                lw=1.2,
                label=f"{label}, {direction}" if len(directions) > 1 else label,
            )
    ax.axhline(90, color="grey", lw=0.6, ls="--")
    ax.axhline(30, color="grey", lw=0.6, ls=":")
    ax.set_xlabel(f"push [{unit}]")
    ax.set_ylabel("recovered [%] (95% Wilson interval)")
    ax.set_ylim(-3, 103)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)


def plot_campaign(
    rows: list[dict[str, Any]], out_png: str | Path, unit: str = "N s", title: str = ""
) -> Path:
    """Success rate against push size, with and without STA, 95% Wilson intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
    _draw_rates(ax, rows, unit, title or "NAO on the MuJoCo body: push recovery")
    return _save_figure(fig, out_png, 100)


def _save_figure(fig: Any, out_png: str | Path, dpi: int) -> Path:
    """Write a figure (its folder made) and close it; its path."""
    import matplotlib.pyplot as plt

    path = Path(out_png)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def plot_directions(
    rows: list[dict[str, Any]], out_png: str | Path, unit: str = "N s", title: str = ""
) -> Path:
    """One panel per push direction (front, back, left, right: those present)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directions = [d for d in DIRECTIONS_DEG if any(r["direction"] == d for r in rows)]
    columns = min(2, len(directions))
    lines = math.ceil(len(directions) / columns)
    fig, axes = plt.subplots(
        lines, columns, figsize=(6 * columns, 3.8 * lines), constrained_layout=True, squeeze=False
    )
    for ax, direction in zip(axes.flat, directions):
        _draw_rates(
            ax, [r for r in rows if r["direction"] == direction], unit, f"{direction} push"
        )
    for ax in list(axes.flat)[len(directions) :]:
        ax.set_visible(False)
    if title:
        fig.suptitle(title, fontsize=10)
    return _save_figure(fig, out_png, 90)


def write_outputs(
    report: dict[str, Any], out_dir: str | Path, json_out: str | Path | None
) -> dict:
    """Write table.md, campaign.png and campaign.json (and json_out); their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    unit = report["spec"]["level_unit"]
    table = format_table(report["rows"], unit)
    (out / "table.md").write_text(table + "\n")
    spec = report["spec"]
    title = (
        f"NAO body, {spec['direction']} push, {spec['engine']} engine, "
        f"{spec['trials']} trials per point, seed {spec['seed']}"
    )
    png = plot_campaign(report["rows"], out / "campaign.png", unit, title)
    paths = {"table": str(out / "table.md"), "png": str(png), "json": str(out / "campaign.json")}
    text = json.dumps(report, indent=1, default=str)
    (out / "campaign.json").write_text(text)
    if json_out is not None:
        Path(json_out).write_text(text)
        paths["json_out"] = str(json_out)
    return paths


def format_summary(report: dict[str, Any]) -> str:
    """What the command line prints: the table, the ranges withstood, the speed."""
    spec = report["spec"]
    lines = [format_table(report["rows"], spec["level_unit"]), ""]
    for key, entry in report["withstood"].items():
        lines.append(
            f"largest push recovered in >= 90% of trials, {key}: "
            + (
                "none"
                if entry["largest"] is None
                else f"{entry['largest']:g} {spec['level_unit']} "
                f"(every smaller size too: {entry['contiguous']})"
            )
        )
    lines.append(
        f"{len(report['records'])} trials ({spec['engine']} engine, {spec['workers']} workers) "
        f"in {report['wall_time_s']:.1f} s: {report['trials_per_minute']} trials per minute "
        f"on {report['cpu_count']} cores"
    )
    return "\n".join(lines)


def merge_reports(paths: Iterable[str | Path]) -> list[dict[str, Any]]:
    """The rows of several campaign.json files, recomputed from their records."""
    records: list[dict[str, Any]] = []
    for path in paths:
        records += json.loads(Path(path).read_text())["records"]
    return summarize(records)


def main(argv: list[str] | None = None) -> int:
    """Draw one figure (a panel per direction) and one table from saved campaign.json files."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m ismpc_ros.research.campaign",
        description="merge campaign.json files into one table and one figure",
    )
    parser.add_argument("reports", nargs="+", metavar="campaign.json")
    parser.add_argument("--png", required=True, metavar="OUT.png")
    parser.add_argument("--title", default="")
    args = parser.parse_args(argv)
    rows = merge_reports(args.reports)
    print(format_table(rows))
    print(f"wrote {plot_directions(rows, args.png, title=args.title)}")
    return 0


if __name__ == "__main__":  # pragma: no cover - the command line
    sys.exit(main())

"""Late references on the body: what the NAO bridge should do when the chain stalls.

On a robot PC shared by several processes the gait reference of t_k sometimes comes several
periods late (measured on two cores with the whole graph: hiccups of 80-230 ms, p99). This
study replays that offline and deterministically: the core's closed loop and the NAO bridge
drive the MuJoCo body as in ``sim/body_loop.py`` (ground-truth CoM from the support sole,
the LIP observer, STA on), but each reference reaches the bridge only when a seeded stall
model lets it (a base latency, and stalls that hold every message until they end), and the
body applies, at each 12 ms packet, the latest command the bridge has (a robot's semantics:
LoLA keeps the last command). The bridge policies compared, with the same stalls:

- ``hold``: an instant waits for its own reference (extrapolate_s 0); the body keeps the last
  command meanwhile;
- ``extrapolate``: an instant up to one period past the latest reference is commanded from it,
  carried on at its t_{k+1} velocity (what the wall-clock graph did);
- ``preview``: the reference carries the controller's plan for ``preview_steps`` periods after
  t_{k+1} (core/reference_preview.py), and the bridge follows it up to its end.

``python -m ismpc_ros.research.latency_study [--seeds 5] [--duration-s 10]`` prints, per
policy and stall setting, the walks that fell and the CoM error (median / p99) against the
bridge's target. No ROS.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, replace

import numpy as np

from ..core.footsteps import LEFT, RIGHT
from ..core.reference_preview import preview_points
from ..core.simulation import ClosedLoop, feet_in_world, standing_feet
from ..core.sta import StepTimingAdapter
from ..core.state_feedback import ObserverConfig
from ..robots import load_robot
from ..robots.nao.body import nao_body_constants, nao_urdf_path
from ..robots.nao.bridge import NaoBridge, gait_reference
from ..robots.nao.leg_odometry import LegOdometry
from ..sim.body_loop import (
    BodyWalkSettings,
    body_bridge_settings,
    body_ground_truth,
    sense,
    standing_posture,
)
from ..sim.ground_truth_state import GroundTruthState, measurement_at
from ..sim.mujoco_body import MujocoBody, Wrench

POLICIES = ("hold", "extrapolate", "preview")


@dataclass(frozen=True)
class StallModel:
    """When a message sent at t reaches its reader: t + base, or later when a stall holds it.

    Stalls start as a Poisson process of ``rate_hz`` and last uniformly in
    [min_s, max_s]; a message that would arrive inside one arrives at its end.
    """

    base_s: float = 0.015
    rate_hz: float = 0.5
    min_s: float = 0.05
    max_s: float = 0.2
    seed: int = 0

    def stalls(self, duration_s: float) -> list[tuple[float, float]]:
        """The stall intervals (start, end) [s] over [0, duration_s]."""
        rng = np.random.default_rng(self.seed)
        out: list[tuple[float, float]] = []
        t = 0.0
        while self.rate_hz > 0.0:
            t += float(rng.exponential(1.0 / self.rate_hz))
            if t >= duration_s:
                break
            out.append((t, t + float(rng.uniform(self.min_s, self.max_s))))
        return out


def arrival_s(sent_s: float, base_s: float, stalls: list[tuple[float, float]]) -> float:
    """When a message sent at sent_s arrives, given the stalls."""
    t = sent_s + base_s
    for start, end in stalls:
        if start <= t < end:
            t = end
    return t


def _table(state_row_x, state_row_y, u, z_c, feet, feet_velocity):
    positions = np.array(
        [
            [state_row_x[0], state_row_y[0], z_c],
            [state_row_x[2], state_row_y[2], 0.0],
            feet[LEFT],
            feet[RIGHT],
        ]
    )
    velocities = np.array(
        [
            [state_row_x[1], state_row_y[1], 0.0],
            [u[0], u[1], 0.0],
            feet_velocity[LEFT],
            feet_velocity[RIGHT],
        ]
    )
    return positions, velocities


def run_latency_walk(
    policy: str,
    stall_model: StallModel,
    duration_s: float = 10.0,
    preview_steps: int = 6,
    push: tuple[float, float, float, float] | None = None,
    actuation_delay_periods: int = 0,
    lead_periods: int = 0,
    estimator_state: bool = False,
    late_fraction: float = 0.0,
    sta: bool = True,
    walk_changes: dict | None = None,
    retry_on_prediction: bool = False,
    state_early_s: float = 0.0,
) -> dict:
    """One walk of the body with late references; fell, when, and the CoM error.

    actuation_delay_periods: the command answering the packet of t_n takes effect this many
    packets later (1: LoLA's, and the paced body's, when it comes within the period; 2 when it
    comes within two), not at t_n; lead_periods: the bridge answers that packet with the
    command of t_n + lead_periods command periods. estimator_state: the state
    from leg odometry of the body's sensor packets (the latest packet before t_k carried to
    t_k), as state_estimator_node makes it, instead of the ground truth. late_fraction: this
    share of the commands (seeded, uniform) takes effect one packet later still.
    """
    if policy not in POLICIES:
        raise ValueError(f"policy must be one of {POLICIES}")
    s = BodyWalkSettings(duration_s=duration_s, push=push, **(walk_changes or {}))
    config = load_robot("nao")
    delta = config.sampling_time_s
    delta_ns = int(round(delta * 1e9))
    z_c = config.com_height_m
    adapter = StepTimingAdapter(config) if sta else None
    loop = ClosedLoop(config, velocity_mps=s.velocity_mps, timing_adapter=adapter)
    extrapolate = {"hold": 0.0, "extrapolate": delta, "preview": (preview_steps + 1) * delta}
    bridge_settings = replace(body_bridge_settings(s), extrapolate_s=extrapolate[policy])
    bridge = NaoBridge(bridge_settings)
    estimator = GroundTruthState(
        config, s.observer or ObserverConfig(1.0, 1.0), loop.state, anchor_on_support=True
    )
    t0 = s.settle_s
    body = MujocoBody(nao_urdf_path(), nao_body_constants(), s.options, None)
    posture, midpoint = standing_posture(config, s.bridge, s.velocity_mps)
    body.reset(posture, sole_midpoint_xy_m=midpoint)
    body.step_to(t0)
    if push is not None:
        fx, fy, start, dur = push
        body.apply_wrench(Wrench((fx, fy, 0.0), start + t0, dur))
    rng = np.random.default_rng(stall_model.seed + 1000)
    odometry = None
    if estimator_state:
        feet = standing_feet(ClosedLoop(config, velocity_mps=s.velocity_mps).schedule)
        odometry = LegOdometry(
            initial_support_xy={side: tuple(feet[side][:2]) for side in (LEFT, RIGHT)},
            tilt_time_constant_s=s.tilt_time_constant_s,
        )
        sense(odometry, body.observe(), 0.0)
    odometry_history: list = [] if odometry is None else [odometry.last]
    stalls = stall_model.stalls(duration_s)
    pending: list[tuple[float, object]] = []
    period_ns = bridge.period_ns
    next_packet_ns = 0
    com_errors: list[float] = []
    failure = None
    late_commands = 0
    in_flight: list = []  # commands sent, oldest first, not yet in effect
    retries = 0
    for k in range(int(round(duration_s / delta))):
        t_k = k * delta
        truth = body_ground_truth(body)
        if odometry is not None:
            # the state of t_k made up to state_early_s before t_k (a timer tick that fires
            # early publishes the nearest instant): from the latest packet before then
            made_s = t_k - float(rng.uniform(0.0, state_early_s)) if state_early_s else t_k
            packets = [e for e in odometry_history if e.t_s <= made_s + 1e-9]
            truth = measurement_at(packets[-1] if packets else odometry.last, t_k)
        prediction = loop.state.copy()
        estimator.set_prediction(loop.state)
        loop.state = estimator.estimate(truth)
        measured = loop.state.copy()
        record = loop.step()
        if "fell" in record and "QP" in record["fell"] and retry_on_prediction:
            retries += 1  # the measurement made IS-MPC infeasible: the prediction instead
            loop.state = prediction
            measured = prediction.copy()
            record = loop.step()
        if "fell" in record:
            failure = f"controller: {record['fell']} at {t_k:.2f} s"
            break
        left_now, right_now = feet_in_world(record)
        side = int(record["support_side"])
        estimator.set_support(side, left_now if side == LEFT else right_now)
        after = dict(record, swing_foot=loop.swing.position.tolist())
        left_next, right_next = feet_in_world(after)
        feet_velocity = {LEFT: np.zeros(3), RIGHT: np.zeros(3)}
        feet_velocity[-side] = loop.swing.velocity.copy()
        solution = loop.last_solution
        u = solution.zmp_velocity_mps
        now = _table(
            measured[0],
            measured[1],
            u,
            z_c,
            {LEFT: left_now, RIGHT: right_now},
            {
                LEFT: np.zeros(3) if side == LEFT else feet_velocity[LEFT],
                RIGHT: np.zeros(3) if side == RIGHT else feet_velocity[RIGHT],
            },
        )
        feet_next = {LEFT: np.asarray(left_next), RIGHT: np.asarray(right_next)}
        nxt = _table(loop.state[0], loop.state[1], u, z_c, feet_next, feet_velocity)
        preview = []
        if policy == "preview":
            plan = loop.schedule.window(t_k)
            for point in preview_points(
                config,
                t_k,
                loop.state,
                solution,
                plan,
                feet_next,
                side,
                loop.swing,
                preview_steps,
            ):
                preview.append(
                    _table(
                        point.state[0],
                        point.state[1],
                        point.zmp_velocity_mps,
                        z_c,
                        point.feet,
                        point.feet_velocity,
                    )
                )
        reference = gait_reference(k * delta_ns, delta_ns, *now, *nxt, preview)
        pending.append((arrival_s(t_k, stall_model.base_s, stalls), reference))
        while next_packet_ns < (k + 1) * delta_ns:
            t_n = next_packet_ns * 1e-9
            for item in [p for p in pending if p[0] <= t_n + 1e-12]:
                bridge.add_reference(item[1], wall_time_s=item[0])
                pending.remove(item)
            asked_ns = next_packet_ns + lead_periods * period_ns
            commands = bridge.due_commands(asked_ns, wall_time_s=t_n)
            body.step_to(t0 + t_n)
            if odometry is not None and next_packet_ns > 0:
                odometry_history.append(sense(odometry, body.observe(), t_n))
                del odometry_history[:-8]
            packet = next_packet_ns // period_ns
            if commands and commands[-1].t_ns == asked_ns:
                target = commands[-1].targets[0]
                com = estimator.anchored(body_ground_truth(body))
                com_errors.append(float(np.hypot(*(com[:2] - target[:2]))))
                late = late_fraction > 0.0 and rng.uniform() < late_fraction
                effect = packet + actuation_delay_periods + int(late)
                in_flight.append((effect, asked_ns, commands[-1].positions))
            else:
                late_commands += 1
            # the body applies, of the commands that have come, the one of the latest instant
            arrived = [c for c in in_flight if c[0] <= packet]
            if arrived:
                body.set_joint_commands(max(arrived, key=lambda c: c[1])[2])
                in_flight = [c for c in in_flight if c[0] > packet]
            next_packet_ns += period_ns
        body.step_to(t0 + (k + 1) * delta)
        if body.fallen:
            failure = f"body: {body.fall_reason} at {body.fall_time_s - t0:.2f} s"
            break
    errors = np.asarray(com_errors) * 1e3
    return {
        "policy": policy,
        "seed": stall_model.seed,
        "fell": failure is not None,
        "failure": failure,
        "stalls": len(stalls),
        "stalled_s": round(sum(e - b for b, e in stalls), 3),
        "instants_without_command": late_commands,
        "retries_on_prediction": retries,
        "com_error_mm": (
            (round(float(np.median(errors)), 2), round(float(np.percentile(errors, 99)), 2))
            if errors.size
            else (math.nan, math.nan)
        ),
        "bridge": bridge.stats.summary(),
    }


def main(argv: list[str] | None = None) -> int:
    """Print the table: policies x stall settings x seeds."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--duration-s", type=float, default=10.0)
    parser.add_argument("--preview-steps", type=int, default=6)
    parser.add_argument("--rate-hz", type=float, nargs="+", default=[0.0, 0.5, 1.0])
    parser.add_argument("--max-stall-s", type=float, default=0.2)
    parser.add_argument("--policy", nargs="+", default=list(POLICIES), choices=POLICIES)
    args = parser.parse_args(argv)
    print("| stalls per s | policy | fell | CoM error median / p99 [mm] (walks that stood) |")
    print("| --- | --- | --- | --- |")
    for rate in args.rate_hz:
        for policy in args.policy:
            runs = [
                run_latency_walk(
                    policy,
                    StallModel(rate_hz=rate, max_s=args.max_stall_s, seed=seed),
                    args.duration_s,
                    args.preview_steps,
                )
                for seed in range(args.seeds if rate > 0 else 1)
            ]
            fell = [r for r in runs if r["fell"]]
            stood = [r["com_error_mm"] for r in runs if not r["fell"]]
            error = (
                f"{np.median([e[0] for e in stood]):.2f} / {np.median([e[1] for e in stood]):.2f}"
                if stood
                else "-"
            )
            where = "; ".join(str(r["failure"]) for r in fell)
            print(f"| {rate:g} | {policy} | {len(fell)}/{len(runs)} {where} | {error} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

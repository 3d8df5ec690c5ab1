"""The offline closed loop on a simulated body: IS-MPC + STA -> the NAO bridge -> MuJoCo.

Every delta the core's ClosedLoop (IS-MPC, optionally STA) runs from the state estimate; the
gait reference from t_k to t_{k+1} (the LIP's prediction of t_k, its prediction of t_{k+1},
the feet at both instants) goes to the NaoBridge, whose joint commands on its 12 ms grid are
applied to the body at their time; the body steps to t_{k+1}. There its ground-truth CoM
position and velocity are measured from the support sole (``anchor_on_support``: the CoM
relative to the body's support sole, placed where the plan has that sole, as a robot's
kinematic odometry would; slips and landing errors then do not accumulate in the controller's
frame), and a LIP observer (core/state_feedback.py) blends them into the LIP's prediction,
which the ClosedLoop's plant step made: ``loop.state`` becomes the estimate (the ZMP column
stays the controller's). A slow integral correction on the CoM target given to the bridge
(``com_offset_gain``) removes the servos' steady lag and sag.

No ROS. ``run_body_walk`` returns the series and the figures of merit; ``plot_body_walk`` draws
them (matplotlib, Agg).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..core.contact import SoleWrench
from ..core.errors import ConfigError
from ..core.footsteps import LEFT, RIGHT
from ..core.simulation import ClosedLoop, feet_in_world, standing_feet
from ..core.sta import StepTimingAdapter
from ..core.state_feedback import ObserverConfig
from ..robots import load_robot
from ..robots.nao.body import nao_body_constants, nao_urdf_path
from ..robots.nao.bridge import BridgeSettings, NaoBridge, gait_reference
from ..robots.nao.joints import LEG_JOINT_NAMES
from ..robots.nao.leg_odometry import LegOdometry, OdometryEstimate
from .ground_truth_state import GroundTruth, GroundTruthState, measurement_at
from .mujoco_body import BodyConstants, MujocoBody, Pendulum, SimOptions, Wrench


@dataclass(frozen=True)
class BodyWalkSettings:
    """One offline walk on the body.

    Attributes:
        duration_s: walk duration [s] (controller time).
        velocity_mps: the walk's velocity command (x, y) [m/s]; None stands.
        yaw_rate_rad_s: the commanded yaw rate [rad/s]; with velocity_mps a twist in the
            robot's base frame (ClosedLoop); the soles' yaws go to the bridge (0: straight).
        sta: with the step timing adapter.
        urdf_path: the body's URDF (None: the package's NAO model); the plan (IK) model is
            always the package's.
        push: (fx, fy [N], start, duration [s]), controller time; None.
        push_point_m: where the push acts, in the torso frame [m] (None: the whole-body CoM).
        pendulum: a pendulum strike (its release_s in controller time); None.
        settle_s: the body stands in the first command this long before t = 0 [s].
        feedback: feed the measured CoM back (False: the LIP runs open loop, the body follows).
        options: the body's physics settings.
        bridge: the bridge's settings.
        constants: the body constants (None: nao_body_constants()).
        anchor_on_support: measure the CoM from the support sole (see the module docstring);
            False: in the world frame.
        continuous_reference: the CoM reference of [t_k, t_{k+1}] starts where the previous
            one ended (the LIP's prediction of t_k) and ends at the prediction of t_{k+1} from
            the estimate: the correction does not make the commanded CoM jump at t_k (False:
            it starts at the estimate of t_k, jumps included).
        com_offset_gain: per tick, this fraction of the gap between the CoM reference and the
            measured CoM at t_k is added to a correction of the CoM target given to the bridge
            (an integral action, ramped over the tick): it removes the servos' steady sag and
            lag, which the feedback would otherwise take as a drift every tick (0: off).
        command_lead_s: each joint command goes to the body this much before its time (not
            before t_k, when its reference comes) [s].
        observer: the LIP observer's gains (None: the measurement replaces the CoM state, gain
            1); the default 0.3 is above the LIP's contraction bound 1 - exp(-eta delta) = 0.27.
        config_changes: RobotConfig fields replaced for this walk (non-paper knobs only).
        state_source: what the controller's state is measured from: ``ground_truth`` (the
            body's CoM and soles) or ``estimator`` (leg odometry from the body's sensors at
            each 12 ms packet: joint angles, IMU, sole wrenches; robots/nao/leg_odometry.py),
            the latest packet before t_k carried forward to t_k by its velocity.
        tilt_time_constant_s: the estimator's tilt filter (leg_odometry.TiltFilter; 0: off).
        velocity_fusion_time_constant_s: the estimator's CoM velocity fused with the
            accelerometer (LegOdometry; 0: odometry's backward difference alone).
        anchor_yaw: with anchor_on_support, also turn the measurement about the support sole
            so that the measured frame's support sole has its planned yaw (the body's or the
            odometry's sole yaw against the plan's; the feet slip in yaw while turning, and
            a heading error of a few degrees moves the CoM relative to the feet by
            millimetres). None: on when the walk turns (yaw_rate_rad_s not 0), off for a
            straight walk. GroundTruthState does it (``aligned``), as for the graph's
            ground_truth_state_node, which turns it on once a reference has a sole yaw.

    """

    duration_s: float = 20.0
    velocity_mps: tuple[float, float] | None = (0.1, 0.0)
    yaw_rate_rad_s: float = 0.0
    sta: bool = True
    urdf_path: str | None = None
    push: tuple[float, float, float, float] | None = None
    push_point_m: tuple[float, float, float] | None = None
    pendulum: Pendulum | None = None
    settle_s: float = 0.5
    feedback: bool = True
    options: SimOptions = field(default_factory=SimOptions)
    bridge: BridgeSettings = field(default_factory=BridgeSettings)
    constants: BodyConstants | None = None
    anchor_on_support: bool = True
    continuous_reference: bool = True
    com_offset_gain: float = 0.3
    command_lead_s: float = 0.0
    observer: ObserverConfig | None = field(default_factory=lambda: ObserverConfig(0.3, 0.3))
    config_changes: dict[str, Any] = field(default_factory=dict)
    state_source: str = "ground_truth"
    tilt_time_constant_s: float = 0.0
    velocity_fusion_time_constant_s: float = 0.0
    anchor_yaw: bool | None = None

    def __post_init__(self) -> None:
        if self.state_source not in STATE_SOURCES:
            raise ConfigError("state_source", self.state_source, f"one of {STATE_SOURCES}")


#: what a body walk measures the controller's state from
STATE_SOURCES = ("ground_truth", "estimator")


def sense(odometry: LegOdometry, observation: Any, t_s: float) -> OdometryEstimate:
    """Leg odometry of one sensor packet of the body, stamped t_s (controller time).

    The stamp is the packet's nominal instant, as the simulator node stamps it (the physics
    lands on its 1 ms steps).
    """
    angles = {name: observation.joint_position(name) for name in LEG_JOINT_NAMES}
    left, right = observation.left_sole, observation.right_sole
    return odometry.update(
        t_s,
        angles,
        observation.imu_quaternion_wxyz,
        SoleWrench(left.force_n, left.torque_nm),
        SoleWrench(right.force_n, right.torque_nm),
        observation.imu_angular_velocity_radps,
        observation.imu_linear_acceleration_mps2,
    )


def _tables(
    com_xy: np.ndarray,
    com_velocity_xy: np.ndarray,
    zmp_xy: np.ndarray,
    z_c: float,
    left: np.ndarray,
    right: np.ndarray,
    left_velocity: np.ndarray,
    right_velocity: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The (4, 3) position and velocity tables (com, zmp, l_sole, r_sole) of one instant."""
    positions = np.array([[*com_xy, z_c], [*zmp_xy, 0.0], left, right], dtype=float)
    velocities = np.array(
        [[*com_velocity_xy, 0.0], [0.0, 0.0, 0.0], left_velocity, right_velocity], dtype=float
    )
    return positions, velocities


def standing_posture(
    config: Any,
    bridge_settings: BridgeSettings | None = None,
    velocity_mps=None,
    yaw_rate_rad_s: float = 0.0,
) -> tuple[dict[str, float], tuple[float, float]]:
    """What the bridge commands standing at the start of a walk, and the feet's midpoint.

    The joint angles of the bridge's first command for the controller's initial state (the
    CoM at rest over the feet of the standing start), and the (x, y) midpoint of those feet,
    where MujocoBody.reset places the body.
    """
    loop = ClosedLoop(config, velocity_mps=velocity_mps, yaw_rate_rad_s=yaw_rate_rad_s)
    feet = standing_feet(loop.schedule)
    state = loop.state
    zero = np.zeros(3)
    table = _tables(
        state[:, 0],
        state[:, 1],
        state[:, 2],
        config.com_height_m,
        feet[LEFT],
        feet[RIGHT],
        zero,
        zero,
    )
    delta_ns = int(round(config.sampling_time_s * 1e9))
    posture = NaoBridge(bridge_settings or BridgeSettings())
    posture.add_reference(gait_reference(0, delta_ns, *table, *table), wall_time_s=0.0)
    first = posture.due_commands(0, wall_time_s=0.0)[0]
    midpoint = 0.5 * (feet[LEFT][:2] + feet[RIGHT][:2])
    return first.positions, (float(midpoint[0]), float(midpoint[1]))


def body_bridge_settings(s: BodyWalkSettings) -> BridgeSettings:
    """The bridge of a body walk: continuous references and the CoM target correction.

    ``com_offset_gain`` is a fraction of the measured lag; the bridge's gain is a fraction of
    the observer's innovation, which is the observer's position gain times that lag.
    """
    gain = 0.0
    if s.feedback and s.com_offset_gain > 0.0:
        observer_gain = s.observer.position_gain if s.observer is not None else 1.0
        gain = s.com_offset_gain / observer_gain if observer_gain > 0.0 else 0.0
    return replace(s.bridge, continuous_reference=s.continuous_reference, com_correction_gain=gain)


def _yaw(rotation: np.ndarray) -> float:
    """The yaw of a rotation matrix's x axis about the world z axis [rad]."""
    return float(np.arctan2(rotation[1, 0], rotation[0, 0]))


def reference_yaws(
    record: dict[str, Any], loop: ClosedLoop
) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
    """The soles' yaws (left, right) of a tick's reference at t_k and t_{k+1}, and their rates.

    At t_k the support foot's yaw (the gait generator's, unchanged over the tick) and the
    swing foot's of the record; at t_{k+1} the gait generator's after the tick
    (GaitGenerator.foot_yaws). The rates [rad/s] are the swing foot's at t_{k+1} and 0 for
    the support, for both rows, as the sole velocities are.
    """
    side = int(record["support_side"])
    after = loop.gait.foot_yaws
    now = {side: float(after.get(side, 0.0)), -side: float(record.get("swing_foot_yaw", 0.0))}
    rates = {side: 0.0, -side: float(loop.swing.yaw_rate_rad_s)}
    return (
        (now[LEFT], now[RIGHT]),
        (float(after.get(LEFT, 0.0)), float(after.get(RIGHT, 0.0))),
        (rates[LEFT], rates[RIGHT]),
    )


def _turn(angle_rad: float) -> np.ndarray:
    """The 2 x 2 rotation by an angle [rad]."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s], [s, c]])


def body_sole_yaw(body: MujocoBody, side: int) -> float:
    """The yaw of the body's sole of a side (core.footsteps.LEFT or RIGHT), world [rad]."""
    return _yaw(body.sole_pose(0 if side == LEFT else 1)[1])


def body_ground_truth(body: MujocoBody) -> GroundTruth:
    """The body's ground truth now: CoM, its velocity, the sole origins and yaws (world)."""
    com, velocity = body.com()
    return GroundTruth(
        com,
        velocity,
        body.sole_pose(0)[0][:2],
        body.sole_pose(1)[0][:2],
        (body_sole_yaw(body, LEFT), body_sole_yaw(body, RIGHT)),
    )


def run_body_walk(settings: BodyWalkSettings | None = None, robot: str = "nao") -> dict[str, Any]:
    """Walk the body in closed loop; the series and the figures of merit.

    Returns a dict with ``fell``, ``failure``, the metrics (see ``walk_metrics``) and
    ``series`` (per tick and per command arrays for the plots).
    """
    s = settings or BodyWalkSettings()
    config = load_robot(robot)
    if s.config_changes:
        config = replace(config, **s.config_changes)
    delta = config.sampling_time_s
    delta_ns = int(round(delta * 1e9))
    z_c = config.com_height_m
    loop = ClosedLoop(
        config,
        velocity_mps=s.velocity_mps,
        timing_adapter=StepTimingAdapter(config) if s.sta else None,
        yaw_rate_rad_s=s.yaw_rate_rad_s,
    )
    bridge = NaoBridge(body_bridge_settings(s))
    # the measurement turned so the support sole has its planned yaw (GroundTruthState)
    anchor_yaw = s.anchor_on_support and (
        s.yaw_rate_rad_s != 0.0 if s.anchor_yaw is None else s.anchor_yaw
    )
    estimator = GroundTruthState(
        config,
        s.observer or ObserverConfig(1.0, 1.0),
        loop.state,
        anchor_on_support=s.anchor_on_support,
        anchor_yaw=anchor_yaw,
    )
    pendulum = s.pendulum
    t0 = s.settle_s
    if pendulum is not None:  # controller time -> body time
        pendulum = Pendulum(**{**pendulum.__dict__, "release_s": pendulum.release_s + t0})
    body = MujocoBody(
        s.urdf_path or nao_urdf_path(), s.constants or nao_body_constants(), s.options, pendulum
    )
    posture, midpoint = standing_posture(config, s.bridge, s.velocity_mps, s.yaw_rate_rad_s)
    body.reset(posture, sole_midpoint_xy_m=midpoint)
    body.step_to(t0)
    if s.push is not None:
        fx, fy, start, duration = s.push
        body.apply_wrench(Wrench((fx, fy, 0.0), start + t0, duration, point_m=s.push_point_m))

    odometry = None
    if s.state_source == "estimator":
        feet = standing_feet(ClosedLoop(config, velocity_mps=s.velocity_mps).schedule)
        odometry = LegOdometry(
            initial_support_xy={side: tuple(feet[side][:2]) for side in (LEFT, RIGHT)},
            tilt_time_constant_s=s.tilt_time_constant_s,
            velocity_fusion_time_constant_s=s.velocity_fusion_time_constant_s,
        )
        sense(odometry, body.observe(), 0.0)
    checks: dict[str, list] = {"estimator_com_error": [], "estimator_velocity_error": []}
    ticks: dict[str, list] = {
        k: []
        for k in (
            "t",
            "com",
            "com_velocity",
            "predicted_com",
            "zmp_plan",
            "zmp_body",
            "left_ref",
            "right_ref",
            "left_body",
            "right_body",
            "sta_shift",
            "candidate_landing",
            "support_side",
            "sta_status",
            "left_yaw_ref",
            "right_yaw_ref",
            "left_yaw_body",
            "right_yaw_body",
            "com_world",
        )
    }
    commands: dict[str, list] = {k: [] for k in ("t", "com_error", "joint_error")}
    predicted = loop.state[:, 0].copy()
    failure = None
    com_ref_height = z_c + s.bridge.com_height_offset_m
    for k in range(int(round(s.duration_s / delta))):
        t_k = k * delta
        truth = body_ground_truth(body)
        if odometry is not None:  # the last packet before t_k (LoLA's grid meets t_k at 0 only)
            assert odometry.last is not None
            measured = measurement_at(odometry.last, t_k)
            side = odometry.last.support_side
            heading = np.eye(2)  # the truth read in the odometry's frame
            if anchor_yaw:  # turning: its heading has not seen the feet's yaw slips
                heading = _turn(odometry.anchor_yaw - body_sole_yaw(body, side))
            checks["estimator_com_error"].append(
                (measured.com_position_m[:2] - measured.sole_xy(side))
                - heading @ (truth.com_position_m[:2] - truth.sole_xy(side))
            )
            checks["estimator_velocity_error"].append(
                measured.com_velocity_mps[:2] - heading @ truth.com_velocity_mps[:2]
            )
            truth = measured
            if odometry.anchor_side is not None:  # the odometry frame's heading: its anchor's
                truth = replace(truth, heading=(odometry.anchor_side, odometry.anchor_yaw))
        com, com_velocity = estimator.measure(truth)
        if s.feedback:  # the LIP's prediction of t_k corrected by the measurement
            estimator.set_prediction(loop.state)
            loop.state = estimator.correct(com, com_velocity)
        measured_state = loop.state.copy()
        record = loop.step()
        if "fell" in record:
            failure = f"controller: {record['fell']} at t = {t_k:.2f} s"
            break
        left_now, right_now = feet_in_world(record)
        side = int(record["support_side"])
        yaws_now, yaws_next, yaw_rates = reference_yaws(record, loop)
        # the plan of the next measurement: the support sole of t_k, as the reference has it
        estimator.set_support(side, left_now if side == LEFT else right_now, yaws_now)
        after = dict(record, swing_foot=loop.swing.position.tolist())
        left_next, right_next = feet_in_world(after)
        # the tables the gait generator publishes: the state of t_k, the prediction of
        # t_{k+1}, the feet at both and the swing velocity of t_{k+1}
        velocity = {LEFT: np.zeros(3), RIGHT: np.zeros(3)}
        velocity[-side] = loop.swing.velocity.copy()
        now = _tables(
            measured_state[:, 0],
            measured_state[:, 1],
            measured_state[:, 2],
            z_c,
            left_now,
            right_now,
            velocity[LEFT],
            velocity[RIGHT],
        )
        nxt = _tables(
            loop.state[:, 0],
            loop.state[:, 1],
            loop.state[:, 2],
            z_c,
            left_next,
            right_next,
            velocity[LEFT],
            velocity[RIGHT],
        )
        zmp_body = body.zmp()
        for name, value in (
            ("t", t_k),
            ("com", com.copy()),
            ("com_velocity", com_velocity.copy()),
            ("predicted_com", predicted.copy()),
            ("zmp_plan", measured_state[:, 2].copy()),
            ("zmp_body", zmp_body if zmp_body is not None else np.full(2, np.nan)),
            ("left_ref", left_now),
            ("right_ref", right_now),
            ("left_body", body.sole_pose(0)[0]),
            ("right_body", body.sole_pose(1)[0]),
            ("sta_shift", record["adapted_next_landing_s"] - record["candidate_next_landing_s"]),
            ("candidate_landing", record["candidate_next_landing_s"]),
            ("support_side", side),
            ("sta_status", record.get("sta_status", "")),
            ("left_yaw_ref", yaws_now[0]),
            ("right_yaw_ref", yaws_now[1]),
            ("left_yaw_body", _yaw(body.sole_pose(0)[1])),
            ("right_yaw_body", _yaw(body.sole_pose(1)[1])),
            ("com_world", body.com()[0]),
        ):
            ticks[name].append(value)
        predicted = loop.state[:, 0].copy()
        turning = any(yaws_now + yaws_next + yaw_rates)  # else None: straight, as before
        bridge.add_reference(
            gait_reference(
                k * delta_ns,
                delta_ns,
                now[0],
                now[1],
                nxt[0],
                nxt[1],
                sole_yaws_rad=[yaws_now, yaws_next] if turning else None,
                sole_yaw_rates_radps=[yaw_rates, yaw_rates] if turning else None,
            ),
            wall_time_s=0.0,
        )
        for command in bridge.due_commands((k + 1) * delta_ns - 1, wall_time_s=0.0):
            body.step_to(t0 + max(command.t_ns * 1e-9 - s.command_lead_s, t_k))
            measured = estimator.anchored(body_ground_truth(body))
            target = command.targets[0]
            commands["t"].append(command.t_ns * 1e-9)
            commands["com_error"].append(np.hypot(*(measured[:2] - target[:2])))
            held = body.joint_commands()
            observation = body.observe()
            if odometry is not None:
                sense(odometry, observation, command.t_ns * 1e-9)
            commands["joint_error"].append(
                max(
                    abs(observation.joint_position(name) - held.get(name, held["LHipYawPitch"]))
                    for name in LEG_JOINT_NAMES
                )
            )
            body.set_joint_commands(command.positions)
        body.step_to(t0 + (k + 1) * delta)
        if body.fallen:
            failure = f"body: {body.fall_reason} at t = {body.fall_time_s - t0:.2f} s"
            break
    series = {name: np.asarray(values) for name, values in ticks.items()}
    series.update({f"command_{name}": np.asarray(v) for name, v in commands.items()})
    series.update({name: np.asarray(v) for name, v in checks.items() if v})
    # per solved command: t [ns], the IK's left and right sole yaw errors [rad]
    series["ik_sole_yaw_error"] = bridge.stats.sole_yaw_error_array()
    result: dict[str, Any] = {
        "fell": failure is not None,
        "failure": failure,
        "duration_s": s.duration_s,
        "walked_s": float(series["t"][-1]) + delta if len(series["t"]) else 0.0,
        "com_ref_height_m": com_ref_height,
        "bridge": bridge.stats.summary(),
        "pendulum_strike": dict(body.pendulum_strike),
        "series": series,
    }
    result.update(walk_metrics(series, s.velocity_mps))
    return result


def walk_metrics(
    series: dict[str, np.ndarray], velocity_mps: tuple[float, float] | None
) -> dict[str, Any]:
    """Speed, CoM tracking, ZMP, joint tracking and sole slip of a walk's series.

    - ``mean_speed_mps``: forward CoM speed from t = 2 s (the start-up) to the end;
    - ``com_error_mm``: horizontal distance between the measured CoM (from the support sole
      when the walk is anchored on it) and the bridge's CoM target at each command instant
      (median, p99, max);
    - ``prediction_error_mm``: measured CoM at t_k vs the LIP's prediction of it from t_{k-1};
    - ``zmp_error_mm``: ZMP of the sole wrenches vs the planned ZMP at each t_k;
    - ``joint_error_deg``: largest leg joint error against the command held, just before the
      next command (median, p99, max);
    - ``slip_mm``: per stance of each foot (its reference fixed on the ground), the largest
      horizontal drift of the body's sole frame from where it was at the stance's first
      tick (median and max over the stances), and ``landing_error_mm`` at that tick.
    """
    t = series["t"]
    out: dict[str, Any] = {}
    if len(t) < 2:
        return out
    com = series["com"]
    after = t >= min(2.0, t[-1] / 2)
    if after.sum() > 1:
        span = t[after][-1] - t[after][0]
        out["mean_speed_mps"] = float((com[after][-1, 0] - com[after][0, 0]) / span)
        out["mean_lateral_speed_mps"] = float((com[after][-1, 1] - com[after][0, 1]) / span)
    if velocity_mps is not None and "mean_speed_mps" in out and velocity_mps[0]:
        out["speed_ratio"] = out["mean_speed_mps"] / velocity_mps[0]

    def stats(values: np.ndarray, scale: float) -> dict[str, float]:
        values = np.asarray(values, dtype=float)
        values = values[np.isfinite(values)] * scale
        if not len(values):
            return {}
        return {
            "median": round(float(np.median(values)), 3),
            "p99": round(float(np.percentile(values, 99)), 3),
            "max": round(float(values.max()), 3),
        }

    out["com_error_mm"] = stats(series["command_com_error"], 1e3)
    out["prediction_error_mm"] = stats(
        np.linalg.norm(com[1:, :2] - series["predicted_com"][1:], axis=1), 1e3
    )
    out["zmp_error_mm"] = stats(
        np.linalg.norm(series["zmp_body"] - series["zmp_plan"], axis=1), 1e3
    )
    out["joint_error_deg"] = stats(np.degrees(series["command_joint_error"]), 1.0)
    slips: list[float] = []
    landings: list[float] = []
    for side in ("left", "right"):
        ref = series[f"{side}_ref"]
        sole = series[f"{side}_body"]
        grounded = np.abs(ref[:, 2]) < 1e-9
        start = None
        for i in range(len(t) + 1):
            same = (
                i < len(t)
                and grounded[i]
                and start is not None
                and np.allclose(ref[i, :2], ref[start, :2], atol=1e-9)
            )
            if same:
                continue
            if start is not None and i - start >= 2:
                drift = np.linalg.norm(sole[start:i, :2] - sole[start, :2], axis=1)
                slips.append(float(drift.max()))
                landings.append(float(np.linalg.norm(sole[start, :2] - ref[start, :2])))
            start = i if i < len(t) and grounded[i] else None
    out["stances"] = len(slips)
    out["slip_mm"] = stats(np.asarray(slips), 1e3)
    out["landing_error_mm"] = stats(np.asarray(landings), 1e3)
    if "estimator_com_error" in series:
        # the estimate against the body's truth, both measured from the support sole
        out["estimator_com_error_mm"] = stats(
            np.linalg.norm(series["estimator_com_error"], axis=1), 1e3
        )
        out["estimator_velocity_error_mps"] = stats(
            np.linalg.norm(series["estimator_velocity_error"], axis=1), 1.0
        )
    return out


def plot_body_walk(result: dict[str, Any], out_png: str | Path, title: str = "") -> Path:
    """CoM vs its reference, body ZMP vs the planned ZMP, CoM and joint tracking errors."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = result["series"]
    t = s["t"]
    fig, axes = plt.subplots(4, 1, figsize=(11, 11), sharex=True, constrained_layout=True)
    for axis, ax in zip((0, 1), axes[:2]):
        label = "xy"[axis]
        ax.plot(t, s["com"][:, axis], lw=1.2, label=f"CoM {label}, body (ground truth)")
        ax.plot(
            t, s["predicted_com"][:, axis], lw=1.0, ls="--", label=f"CoM {label}, LIP prediction"
        )
        ax.plot(t, s["zmp_plan"][:, axis], lw=1.0, label=f"ZMP {label}, plan")
        ax.plot(t, s["zmp_body"][:, axis], lw=0.8, alpha=0.7, label=f"ZMP {label}, sole wrenches")
        ax.set_ylabel(f"{label} [m]")
        ax.legend(fontsize=7, ncol=4, loc="upper left")
    axes[2].plot(
        s["command_t"],
        s["command_com_error"] * 1e3,
        lw=0.8,
        label="|CoM - bridge CoM target| (horizontal)",
    )
    axes[2].set_ylabel("CoM error [mm]")
    axes[2].legend(fontsize=7)
    axes[3].plot(
        s["command_t"],
        np.degrees(s["command_joint_error"]),
        lw=0.8,
        label="largest leg joint error vs command",
    )
    axes[3].set_ylabel("joint error [deg]")
    axes[3].set_xlabel("t [s]")
    axes[3].legend(fontsize=7)
    fig.suptitle(
        title or "NAO on the MuJoCo body: IS-MPC + STA, measured CoM fed back", fontsize=10
    )
    path = Path(out_png)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def summary(result: dict[str, Any]) -> dict[str, Any]:
    """The result without its series (for printing and JSON)."""
    return {k: v for k, v in result.items() if k != "series"}

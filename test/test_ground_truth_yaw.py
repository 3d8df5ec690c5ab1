"""Yaw anchoring of the ground-truth state: the support sole turned to its planned yaw.

One mechanism for the offline body loop and the graph's ground_truth_state_node
(``GroundTruthState.aligned``): the measurement is turned about the support sole by the
planned minus the measured yaw of that sole, then placed by the sole's planned position.
Tested against hand-computed oracles, for the node's reading of the messages against the
offline loop's reading of the body, and on a lock-step graph turn in place against the offline
loop, cycle by cycle (domain 9, localhost: no other test uses it).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from factories import body_graph_run

from ismpc_ros.core.footsteps import LEFT, RIGHT
from ismpc_ros.core.state_feedback import ObserverConfig
from ismpc_ros.robots import load_robot
from ismpc_ros.sim.ground_truth_state import GroundTruth, GroundTruthState

#: the planned support sole (left) of the cycle that ends, and the body's
PLANNED_XY = np.array([0.30, 0.10])
BODY_SOLE = np.array([1.00, -0.20])
#: the CoM relative to the body's sole [m] and its velocity [m/s]
OFFSET = np.array([0.05, 0.02])
VELOCITY = np.array([0.10, -0.04, 0.003])


def nao_state(anchor_yaw: bool, planned_yaws: tuple[float, float] | None) -> GroundTruthState:
    """A GroundTruthState on NAO whose plan had its left sole at PLANNED_XY."""
    estimator = GroundTruthState(load_robot("nao"), anchor_yaw=anchor_yaw)
    estimator.set_support(LEFT, PLANNED_XY, planned_yaws)
    return estimator


def truth(
    sole_yaws: tuple[float, float] | None, heading: tuple[int, float] | None = None
) -> GroundTruth:
    """The body's ground truth: the CoM at OFFSET from the left sole, 0.26 m high."""
    com = np.array([*(BODY_SOLE + OFFSET), 0.26])
    return GroundTruth(
        com, VELOCITY.copy(), BODY_SOLE.copy(), np.array([0.9, -0.3]), sole_yaws, heading
    )


@pytest.mark.parametrize(
    ("measured", "planned", "cos", "sin"),
    [
        (0.1, math.pi / 2 + 0.1, 0.0, 1.0),  # the sole lags the plan by 90 deg
        (0.4, 0.4 - math.pi / 6, math.sqrt(3) / 2, -0.5),  # ahead by 30 deg
        # the plan's yaws are unwrapped (a walk that has turned round), the body's in [-pi, pi]
        (-3.0, -3.0 + math.pi / 6 + 4 * math.pi, math.sqrt(3) / 2, 0.5),
    ],
)
def test_the_measurement_turns_about_the_support_sole_by_the_plans_yaw_less_the_bodys(
    measured: float, planned: float, cos: float, sin: float
):
    estimator = nao_state(True, (planned, 9.0))  # the right sole's yaw is not read
    got = estimator.anchored(truth((measured, -1.0)))
    # hand-computed: the offset turned by (planned - measured), placed on the planned sole
    dx, dy = OFFSET
    expected = [PLANNED_XY[0] + cos * dx - sin * dy, PLANNED_XY[1] + sin * dx + cos * dy, 0.26]
    np.testing.assert_allclose(got, expected, rtol=0.0, atol=1e-15)
    # the velocity turns with it, z untouched; the estimate takes both (observer gain 1)
    estimator = GroundTruthState(load_robot("nao"), ObserverConfig(1.0, 1.0), anchor_yaw=True)
    estimator.set_support(LEFT, PLANNED_XY, (planned, 9.0))
    state = estimator.estimate(truth((measured, -1.0)))
    vx, vy = VELOCITY[:2]
    np.testing.assert_allclose(state[:, 0], expected[:2], rtol=0.0, atol=1e-15)
    np.testing.assert_allclose(
        state[:, 1], [cos * vx - sin * vy, sin * vx + cos * vy], rtol=0.0, atol=1e-15
    )
    np.testing.assert_allclose(estimator.measured_com, expected, rtol=0.0, atol=1e-15)
    # the distance from the sole is kept: only the direction is the plan's
    assert np.hypot(*(got[:2] - PLANNED_XY)) == pytest.approx(np.hypot(*OFFSET), abs=1e-15)


def test_without_yaws_or_yaw_anchoring_the_measurement_is_anchored_in_position_only():
    position_only = PLANNED_XY + OFFSET
    cases = [
        (nao_state(False, (0.7, 0.7)), truth((0.2, 0.2))),  # anchor_yaw off (straight walks)
        (nao_state(True, None), truth((0.2, 0.2))),  # no planned yaws
        (nao_state(True, (0.7, 0.7)), truth(None)),  # no measured yaws (an estimate)
        (nao_state(True, (0.0, 0.0)), truth((0.0, 0.0))),  # yaws 0: the plan's heading
    ]
    for estimator, measurement in cases:
        got = estimator.anchored(measurement)
        assert estimator.yaw_offset(measurement) == 0.0
        assert estimator.aligned(measurement) is measurement
        # bit for bit what position-only anchoring gives
        assert got.tolist() == [*((BODY_SOLE + OFFSET) + (PLANNED_XY - BODY_SOLE)), 0.26]
        assert np.hypot(*(got[:2] - position_only)) < 1e-15
    # before the first cycle: the world frame, as before
    fresh = GroundTruthState(load_robot("nao"), anchor_yaw=True)
    assert fresh.anchored(truth((0.2, 0.2))).tolist() == truth(None).com_position_m.tolist()


def test_a_frame_anchored_on_another_sole_takes_that_soles_yaw_error():
    """Leg odometry's frame is fixed by the sole it last took as support (heading)."""
    estimator = nao_state(True, (0.1, 0.1 + math.pi / 2))
    measurement = truth((5.0, 5.0), heading=(RIGHT, 0.1))
    assert estimator.yaw_offset(measurement) == pytest.approx(math.pi / 2, abs=1e-15)
    got = estimator.anchored(measurement)  # still turned about the support (left) sole
    dx, dy = OFFSET
    np.testing.assert_allclose(got[:2], PLANNED_XY + [-dy, dx], rtol=0.0, atol=1e-15)


def _rotation(yaw: float, roll: float, pitch: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    c, s = math.cos(pitch), math.sin(pitch)
    ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    c, s = math.cos(roll), math.sin(roll)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    return rz @ ry @ rx


def test_the_node_measures_what_the_offline_loop_measures():
    """ground_truth_state_node's messages and reference against the offline loop's body reading.

    The node reads the soles' yaws from ground_truth/soles (the simulator's quaternions) and
    the planned ones from the reference of t_{k-1} (its CDR); the offline loop reads the body's
    sole rotations and the gait generator's yaws. Same estimate, to rounding.
    """
    pytest.importorskip("mujoco")
    from types import SimpleNamespace

    from ismpc_ros.nodes.ground_truth_state_node import GroundTruthStateNode
    from ismpc_ros.nodes.nao_sim_node import _quaternion_of
    from ismpc_ros.sim.body_loop import _yaw
    from msg_adapters.references import ReferenceSample, cdr_to_reference, reference_to_cdr
    from msg_adapters.sensors import com_ground_truth_message, soles_message

    t_ns = 1_250_000_000
    rotations = [_rotation(2.9, 0.01, -0.02), _rotation(-3.1, -0.015, 0.01)]  # past +-pi
    soles = [np.array([*BODY_SOLE, 0.0]), np.array([0.9, -0.3, 0.001])]
    com, velocity = np.array([*(BODY_SOLE + OFFSET), 0.26]), VELOCITY
    messages = {
        "com": com_ground_truth_message(t_ns, com, velocity),
        "soles": soles_message(t_ns, [(p, _quaternion_of(r)) for p, r in zip(soles, rotations)]),
    }
    node = SimpleNamespace(truths={t_ns: messages})
    from_node = GroundTruthStateNode.measurement(node, t_ns)
    offline = GroundTruth(
        com, velocity, soles[0][:2], soles[1][:2], (_yaw(rotations[0]), _yaw(rotations[1]))
    )
    np.testing.assert_allclose(from_node.sole_yaws_rad, offline.sole_yaws_rad, atol=1e-12)
    # the plan has turned by 2.2 turns: unwrapped yaws offline, [-pi, pi] in the message
    planned = np.array([[2.9 + 0.03 + 4 * math.pi, -3.1 + 4 * math.pi], [0.0, 0.0]])
    zeros = np.zeros((4, 3))
    sample = ReferenceSample(t_ns - 50_000_000, 0.05, zeros, zeros, zeros, zeros, (), planned)
    decoded = cdr_to_reference(reference_to_cdr(sample))
    graph, loop = (GroundTruthState(load_robot("nao"), anchor_yaw=True) for _ in range(2))
    graph.set_support(LEFT, PLANNED_XY, decoded.sole_yaws(0))
    loop.set_support(LEFT, PLANNED_XY, planned[0])
    assert graph.yaw_offset(from_node) == pytest.approx(0.03, abs=1e-12)
    assert loop.yaw_offset(offline) == pytest.approx(0.03, abs=1e-12)
    np.testing.assert_allclose(graph.anchored(from_node), loop.anchored(offline), atol=1e-12)
    np.testing.assert_allclose(graph.estimate(from_node), loop.estimate(offline), atol=1e-12)


def _yaw_of_quaternion(q: Any) -> float:
    """The yaw of a geometry_msgs quaternion, through its rotation matrix (as the body loop)."""
    from ismpc_ros.sim.body_loop import _yaw

    w, x, y, z = q.w, q.x, q.y, q.z
    matrix = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    return _yaw(matrix)


def _turn(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


@pytest.mark.ros
@pytest.mark.slow
def test_a_graph_turn_in_place_on_the_ground_truth_is_the_mechanism_on_the_nodes_inputs(
    tmp_path, monkeypatch
):
    """Lock-step graph (ground_truth_state_node) turning in place for 3 s.

    Every com_state is what GroundTruthState (the offline loop's mechanism) makes of the
    node's inputs in the bag (the ground truth of t_k, the reference and the adapted timing of
    t_{k-1}); each measurement keeps the CoM's offset from the support sole in that sole's
    axes, put in the planned sole's axes; the state stays within a millimetre of the offline
    loop's walk (0.24 mm measured: both bridges sample the soles' yaws with their rates, which
    the reference carries; 1.5 mm when it did not).
    """
    pytest.importorskip("mujoco")
    from ismpc_ros.sim import ground_truth_state
    from ismpc_ros.sim.body_loop import BodyWalkSettings, run_body_walk
    from ismpc_ros.tools.bag import BagReader
    from ismpc_ros.tools.graph import analyze_bag, run_graph
    from msg_adapters.cdr import decode_path
    from msg_adapters.plans import cdr_to_plan
    from msg_adapters.references import JOINTS, cdr_to_reference

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    duration, rate = 3.0, 0.4
    config = load_robot("nao")
    delta_ns = round(config.sampling_time_s * 1e9)
    run = body_graph_run(
        tmp_path, 9, duration, state_source="ground_truth", cmd_vel=(0.0, 0.0, rate)
    )
    result = run_graph(run)
    diagnostics = analyze_bag(result["bag"], config.eta)["diagnostics"]
    assert diagnostics["ismpc_ros: nao_sim_node"]["fell"] == "no"
    gait = diagnostics["ismpc_ros: gait_generator_node"]
    assert gait["qp_failures"] == "0"
    # the coupled QPs of the turn were prepared when the candidate timing came (IsMpc.prepare
    # with the cycle's time), not built at the tick: the node meets its tick as the offline
    # loop does
    assert int(gait["prepared_ticks"]) > 0
    state_node = diagnostics["ismpc_ros: ground_truth_state_node"]
    assert "yaw-anchored" in state_node["state_source"]
    assert state_node["rejected_states"] == "0"

    def stamp(message: Any) -> int:
        return message.header.stamp.sec * 10**9 + message.header.stamp.nanosec

    states, coms, soles, references, plans = {}, {}, {}, {}, {}
    with BagReader(result["bag"]) as reader:
        topics = ["/com_state", "/ground_truth/com", "/ground_truth/soles"]
        for record in reader.messages(topics):
            by_topic = {"/com_state": states, "/ground_truth/com": coms}
            by_topic.get(record.topic, soles)[stamp(record.message)] = record.message
        for record in reader.messages(["/reference", "/adapted_timing"], decode=False):
            if record.topic == "/reference":
                sample = cdr_to_reference(record.message)
                references[sample.t_ns] = sample
            else:
                plans[decode_path(record.message)[0]] = cdr_to_plan(record.message)
    assert len(states) == int(round(duration / 0.05)) + 1
    com_row, zmp_row = JOINTS.index("com"), JOINTS.index("zmp")
    sole_rows = {LEFT: JOINTS.index("l_sole"), RIGHT: JOINTS.index("r_sole")}
    replay = GroundTruthState(config, ObserverConfig(0.3, 0.3))
    offsets, moved, graph_states = [], [], []
    for t in sorted(states):
        before = t - delta_ns
        if t > 0:
            sample, side = references[before], int(plans[before].sides[1])
            state = np.column_stack(
                [
                    sample.positions_now[com_row, :2],
                    sample.velocities_now[com_row, :2],
                    sample.positions_now[zmp_row, :2],
                ]
            )
            replay.predict(state, sample.velocities_now[zmp_row, :2], sample.delta_s)
            if np.any(sample.sole_yaws_rad != 0.0):
                replay.anchor_yaw = True  # the plan turns: on for the rest of the walk
            planned_xy = sample.positions_now[sole_rows[side], :2]
            replay.set_support(side, planned_xy, sample.sole_yaws(0))
        com, poses = coms[t], soles[t].poses
        p, v = com.pose.pose.position, com.twist.twist.linear
        xy = [np.array([pose.position.x, pose.position.y]) for pose in poses]
        body_yaws = (
            _yaw_of_quaternion(poses[0].orientation),
            _yaw_of_quaternion(poses[1].orientation),
        )
        truth = GroundTruth(np.array([p.x, p.y, p.z]), np.array([v.x, v.y, v.z]), *xy, body_yaws)
        estimate = replay.estimate(truth)
        got = states[t]
        position, velocity = got.pose.pose.position, got.twist.twist.linear
        graph_states.append([[position.x, velocity.x], [position.y, velocity.y]])
        np.testing.assert_allclose(
            graph_states[-1], estimate[:, :2], rtol=0.0, atol=1e-9, err_msg=f"t = {t} ns"
        )
        if t == 0:
            continue
        # the CoM about the support sole in the sole's axes: the body's, in the plan's
        sole = 0 if side == LEFT else 1
        planned = _turn(-replay.planned_yaws[sole]) @ (replay.measured_com[:2] - planned_xy)
        measured = _turn(-body_yaws[sole]) @ (truth.com_position_m[:2] - xy[sole])
        np.testing.assert_allclose(planned, measured, rtol=0.0, atol=1e-12)
        offsets.append(replay.yaw_offset(truth))
        position_only = truth.com_position_m[:2] + planned_xy - xy[sole]
        moved.append(np.hypot(*(replay.measured_com[:2] - position_only)))
    # the body lags the plan's heading, and the anchoring takes it out of the measurement
    assert 0.3 < max(abs(math.degrees(o)) for o in offsets) < 10.0
    assert max(moved) > 1e-4
    offline = []
    original = ground_truth_state.GroundTruthState.correct

    def recording(self: GroundTruthState, com: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        state = original(self, com, velocity)
        offline.append(state[:, :2].copy())
        return state

    # the offline loop measures once per tick, then corrects (estimate = measure + correct)
    monkeypatch.setattr(ground_truth_state.GroundTruthState, "correct", recording)
    walk = run_body_walk(
        BodyWalkSettings(duration_s=duration, velocity_mps=(0.0, 0.0), yaw_rate_rad_s=rate)
    )
    assert not walk["fell"]
    np.testing.assert_allclose(np.array(graph_states[:-1]), np.array(offline), atol=1e-3)

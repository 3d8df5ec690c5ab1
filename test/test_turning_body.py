"""Turning on the NAO body (issue 19): yawed soles through the bridge's IK, and a body turn.

Judged on states: the forward kinematics of the commanded joint angles against the commanded
sole yaws, the commands of straight references against the bridge's yaw-0 path, and the
offline MuJoCo body's soles against the plan's yaws at the end of a turn in place.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from ismpc_ros.core.errors import KinematicsError
from ismpc_ros.core.simulation import ClosedLoop, feet_in_world
from ismpc_ros.research.turning_body import per_step_yaw_errors, planned_heading
from ismpc_ros.robots import load_robot
from ismpc_ros.robots.nao.bridge import (
    NaoBridge,
    gait_reference,
    gait_reference_of,
    monotone_rates,
)
from ismpc_ros.robots.nao.bridge_check import fidelity
from ismpc_ros.robots.nao.ik import NaoLegIk
from ismpc_ros.robots.nao.joints import LEG_JOINT_NAMES
from ismpc_ros.sim.body_loop import BodyWalkSettings, reference_yaws, run_body_walk
from msg_adapters.references import ReferenceSample, cdr_to_reference, reference_to_cdr

DELTA_NS = 50_000_000
#: the IK's convergence tolerance on the sole orientations (IkSettings.tolerance_rad): the
#: yaw error NAO's shared HipYawPitch may leave; measured on turning walks: 3.2e-5 rad at most
YAW_BOUND_RAD = 1e-4


def yaw_of(rotation: np.ndarray) -> float:
    return math.atan2(rotation[1, 0], rotation[0, 0])


def wrapped(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def turning_tables(yaw_rate: float, seconds: float, velocity=(0.0, 0.0)) -> list[dict]:
    """Per tick of a NAO LIP walk turning at yaw_rate: gait_reference's arguments.

    Each item has ``args`` (t_k, delta, the (4, 3) position and velocity tables of t_k and
    t_{k+1}) and ``yaws`` (the soles' yaws at both and their rates), as the body loop makes
    them.
    """
    config = load_robot("nao")
    loop = ClosedLoop(config, velocity, yaw_rate_rad_s=yaw_rate)
    z_c = config.com_height_m
    items = []
    for k in range(int(round(seconds / config.sampling_time_s))):
        before = loop.state.copy()
        record = loop.step()
        assert "fell" not in record
        left_now, right_now = feet_in_world(record)
        left_next, right_next = feet_in_world(dict(record, swing_foot=loop.swing.position))
        swing_velocity = {1: np.zeros(3), -1: np.zeros(3)}
        swing_velocity[-record["support_side"]] = loop.swing.velocity.copy()
        tables = []
        for state, left, right in (
            (before, left_now, right_now),
            (loop.state, left_next, right_next),
        ):
            positions = np.array([[*state[:, 0], z_c], [*state[:, 2], 0.0], left, right])
            velocities = np.array(
                [[*state[:, 1], 0.0], np.zeros(3), swing_velocity[1], swing_velocity[-1]]
            )
            tables += [positions, velocities]
        yaws_now, yaws_next, rates = reference_yaws(record, loop)
        items.append(
            {
                "args": (k * DELTA_NS, DELTA_NS, *tables),
                "yaws": {
                    "sole_yaws_rad": [yaws_now, yaws_next],
                    "sole_yaw_rates_radps": [rates, rates],
                },
            }
        )
    return items


def turning_references(yaw_rate: float, seconds: float, velocity=(0.0, 0.0)) -> list:
    """The gait references of a NAO LIP walk turning at yaw_rate (soles' yaws and rates)."""
    return [
        gait_reference(*item["args"], **item["yaws"])
        for item in turning_tables(yaw_rate, seconds, velocity)
    ]


def commands_of(references: list) -> tuple[NaoBridge, list]:
    bridge = NaoBridge()
    commands = []
    for reference in references:
        bridge.add_reference(reference, wall_time_s=0.0)
        commands += bridge.due_commands(reference.end_ns - 1, wall_time_s=0.0)
    return bridge, commands


def test_the_bridge_reaches_yawed_soles_through_the_shared_hip_yaw_pitch():
    bridge, commands = commands_of(turning_references(0.5, 3.0))
    model = bridge.ik.model
    worst_yaw, worst_position, largest_hip_yaw_pitch = 0.0, 0.0, 0.0
    for command in commands:
        assert command.positions["LHipYawPitch"] == command.positions["RHipYawPitch"]
        largest_hip_yaw_pitch = max(largest_hip_yaw_pitch, abs(command.positions["LHipYawPitch"]))
        kin = model.forward(model.leg_vector({n: command.positions[n] for n in LEG_JOINT_NAMES}))
        _, left, right = command.targets
        targets = {
            "left": pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, command.target_yaws[0]), left),
            "right": pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, command.target_yaws[1]), right),
        }
        # one sole anchored on its target pose, the other read through the commanded angles
        for anchor, other, anchor_sole, other_sole in (
            ("left", "right", kin.left_sole, kin.right_sole),
            ("right", "left", kin.right_sole, kin.left_sole),
        ):
            reached = targets[anchor] * anchor_sole.inverse() * other_sole
            worst_yaw = max(
                worst_yaw,
                abs(wrapped(yaw_of(reached.rotation) - yaw_of(targets[other].rotation))),
            )
            worst_position = max(
                worst_position, np.linalg.norm(reached.translation - targets[other].translation)
            )
        # the IK's own record of the reached yaws: its forward kinematics in world
        for reached, target in zip(command.ik.sole_yaws_rad, command.target_yaws):
            assert abs(wrapped(reached - target)) < YAW_BOUND_RAD
    assert len(commands) > 200
    assert max(abs(wrapped(y)) for y in commands[-1].target_yaws) > 0.5  # it has turned
    assert largest_hip_yaw_pitch > 0.05  # the feet's yaw difference went through the joint
    assert worst_yaw < YAW_BOUND_RAD
    assert worst_position < 2e-5
    stats = bridge.stats
    assert stats.unreachable == 0 and stats.limited_commands == 0
    errors = stats.sole_yaw_error_array()
    assert errors.shape == (len(commands), 3)
    assert 0.0 < stats.max_sole_yaw_error_rad == np.abs(errors[:, 1:]).max() < YAW_BOUND_RAD
    assert stats.summary()["max_sole_yaw_error_deg"] == round(
        math.degrees(stats.max_sole_yaw_error_rad), 5
    )


def test_straight_references_give_the_commands_of_the_yaw_0_path():
    items = turning_tables(0.0, 2.0, velocity=(0.1, 0.0))
    with_zeros = [gait_reference(*item["args"], **item["yaws"]) for item in items]
    assert not np.any([item["yaws"]["sole_yaws_rad"] for item in items])
    assert all(r.sole_yaws_rad is None for r in with_zeros)  # zeros are no yaw table
    _, zero_commands = commands_of(with_zeros)
    _, bare_commands = commands_of([gait_reference(*item["args"]) for item in items])
    assert len(zero_commands) == len(bare_commands) > 100
    # the call the bridge made before soles had yaws, on a fresh solver
    ik = NaoLegIk()
    previous = None
    for a, b in zip(zero_commands, bare_commands):
        assert a.positions == b.positions and a.velocities == b.velocities
        assert a.target_yaws == (0.0, 0.0)
        com, left, right = a.targets
        previous = ik.solve(com, (*left, 0.0), (*right, 0.0), initial=previous)
        assert previous.joint_angles == a.ik.joint_angles


def test_sampled_yaws_hermite_monotone_and_unwrapped():
    yaw = [0.3, 0.5]
    rate = [1.0, -2.0]
    table = np.zeros((4, 3))
    ref = gait_reference(
        0,
        DELTA_NS,
        table,
        table,
        table,
        table,
        sole_yaws_rad=[[yaw[0], 0.0], [yaw[1], 0.0]],
        sole_yaw_rates_radps=[[rate[0], 0.0], [rate[1], 0.0]],
    )
    h = DELTA_NS * 1e-9
    for s in (0.0, 0.25, 0.5, 0.9):
        cubic = (
            (2 * s**3 - 3 * s**2 + 1) * yaw[0]
            + (s**3 - 2 * s**2 + s) * h * rate[0]
            + (-2 * s**3 + 3 * s**2) * yaw[1]
            + (s**3 - s**2) * h * rate[1]
        )
        assert ref.sample_yaws(int(s * DELTA_NS))[0] == pytest.approx(cubic, abs=1e-12)
    # past the last row: on at its rate
    assert ref.sample_yaws(DELTA_NS + DELTA_NS // 2)[0] == pytest.approx(yaw[1] + rate[1] * h / 2)

    # without rates: a foot that lands (its yaw then constant) never goes past its yaw
    rows = np.array([[0.0, 0.0], [0.1, -0.05], [0.25, -0.05], [0.3, -0.05], [0.3, -0.05]])
    landing = gait_reference(
        0,
        DELTA_NS,
        table,
        table,
        table,
        table,
        [(table, table)] * 3,
        sole_yaws_rad=rows,
    )
    samples = np.array([landing.sample_yaws(t) for t in range(0, 4 * DELTA_NS, DELTA_NS // 20)])
    assert samples[:, 0].max() <= 0.3 + 1e-15 and np.all(np.diff(samples[:, 0]) >= -1e-15)
    np.testing.assert_allclose(samples[20:, 1], -0.05, rtol=0, atol=1e-15)  # still
    rates = monotone_rates(rows, h)
    assert rates[3, 0] == 0.0 and rates[1, 1] == 0.0
    assert monotone_rates(rows[:2], h) is None

    # rows wrapped to (-pi, pi] are unwrapped onto the row before
    wrapped_rows = gait_reference(
        0, DELTA_NS, table, table, table, table, sole_yaws_rad=[[3.1, 0.0], [-3.1, 0.0]]
    )
    assert wrapped_rows.sample_yaws(DELTA_NS // 2)[0] == pytest.approx(math.pi, abs=1e-12)


@pytest.mark.parametrize(
    "value, message",
    [
        ([[0.0, 0.0]], "must be (2, 2)"),
        ([[0.0, math.nan], [0.0, 0.0]], "not finite"),
        ("yaw", "must be (2, 2)"),
    ],
)
def test_a_bad_yaw_table_is_refused_by_name(value, message):
    table = np.zeros((4, 3))
    with pytest.raises(KinematicsError, match="sole_yaws_rad") as caught:
        gait_reference(0, DELTA_NS, table, table, table, table, sole_yaws_rad=value)
    assert message in str(caught.value)


@pytest.mark.parametrize("source", ["ground_truth", "estimator"])
def test_the_body_turns_in_place_without_a_fall_its_feet_where_the_plan_put_them(source):
    rate = 0.4
    result = run_body_walk(
        BodyWalkSettings(
            duration_s=4.5, velocity_mps=(0.0, 0.0), yaw_rate_rad_s=rate, state_source=source
        )
    )
    assert not result["fell"], result["failure"]
    series = result["series"]
    config = load_robot("nao")
    step_yaw = rate * config.step_duration_s  # the plan's yaw per footstep (within the limit)
    assert step_yaw <= config.max_step_yaw_rad
    # the plan turned: at least six footsteps' worth, each on the plan's grid of yaws
    assert planned_heading(series) > 6 * step_yaw - 1e-9
    final = {}
    for side in ("left", "right"):
        planned = series[f"{side}_yaw_ref"][-1]
        body = np.unwrap(series[f"{side}_yaw_body"])[-1]
        final[side] = (planned, body)
        # the feet slip in yaw on the body, against the turn: after these 8 steps, 80 and 92
        # deg planned, 1.6-1.7 deg behind on the ground truth, 3.3-3.4 deg on the estimator
        assert abs(planned - body) < math.radians(5.0), (side, planned, body)
    support = "left" if series["support_side"][-1] == 1 else "right"
    assert final[support][0] / step_yaw == pytest.approx(round(final[support][0] / step_yaw))
    rows = per_step_yaw_errors(series)
    assert len(rows) >= 7
    assert max(max(r["ik_left"], r["ik_right"]) for r in rows) < YAW_BOUND_RAD
    assert result["com_error_mm"]["max"] < 10.0


def test_a_cold_solve_reaches_feet_toed_in_or_out_through_hip_yaw_pitch():
    ik = NaoLegIk()
    for difference in np.linspace(-1.3, 1.6, 30):
        ik.reset()  # a cold start each time: the seed's HipYawPitch
        result = ik.solve(
            (0.0, 0.0, 0.265), (0.0, 0.05, 0.0, difference / 2), (0.0, -0.05, 0.0, -difference / 2)
        )
        assert result.reachable, (difference, result.reason)
        assert abs(result.sole_yaws_rad[0] - difference / 2) < YAW_BOUND_RAD
        assert abs(result.sole_yaws_rad[1] + difference / 2) < YAW_BOUND_RAD
        # one shared joint: toe-out takes it negative, toe-in positive, the torso midway
        hip_yaw_pitch = result.joint_angles["LHipYawPitch"]
        assert hip_yaw_pitch * difference <= 1e-12
        assert abs(hip_yaw_pitch) >= 0.4 * abs(difference)
        assert abs(result.base_yaw_rad) < 1e-6


def test_the_bridge_check_reads_the_soles_yaws():
    references = turning_references(0.5, 2.0)
    bridge, commands = commands_of(references)
    checked = fidelity(
        {r.t_ns: r for r in references}, [(c.t_ns, c.positions, c.velocities) for c in commands]
    )
    assert checked["checked"] == len(commands)
    assert checked["max_sole_error_mm"] < 0.02
    assert 0.0 < checked["max_sole_yaw_error_deg"] < math.degrees(YAW_BOUND_RAD)
    # the same commands against references without the yaws: the check sees the turn
    unturned = [replace(r, sole_yaws_rad=None, sole_yaw_rates_radps=None) for r in references]
    blind = fidelity(
        {r.t_ns: r for r in unturned}, [(c.t_ns, c.positions, c.velocities) for c in commands]
    )
    assert blind["max_sole_error_mm"] > 10.0


def test_the_bridge_node_takes_the_soles_yaws_from_the_reference_message():
    item = turning_tables(0.5, 1.5)[-1]  # a turning cycle: one sole swings and turns
    _, delta_ns, now, velocity_now, nxt, velocity_next = item["args"]
    yaws = np.array(item["yaws"]["sole_yaws_rad"])
    assert np.abs(yaws).max() > 0.1
    sample = ReferenceSample(
        int(item["args"][0]), delta_ns * 1e-9, now, velocity_now, nxt, velocity_next
    )
    sample = replace(sample, sole_yaws_rad=yaws)
    # what nao_bridge_node does with a reference message (its CDR, decoded)
    reference = gait_reference_of(cdr_to_reference(reference_to_cdr(sample)))
    np.testing.assert_allclose(reference.sole_yaws_rad, yaws, atol=1e-12)
    bridge = NaoBridge()
    bridge.add_reference(reference, wall_time_s=0.0)
    command = bridge.due_commands(reference.end_ns - 1, wall_time_s=0.0)[-1]
    assert command.target_yaws == pytest.approx(reference.sample_yaws(command.t_ns), abs=1e-15)
    assert all(
        abs(wrapped(reached - target)) < YAW_BOUND_RAD
        for reached, target in zip(command.ik.sole_yaws_rad, command.target_yaws)
    )
    # a straight walk's message: zeros, the bridge's reference without yaws
    straight = gait_reference_of(
        cdr_to_reference(reference_to_cdr(replace(sample, sole_yaws_rad=None)))
    )
    assert straight.sole_yaws_rad is None

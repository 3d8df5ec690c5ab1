"""Turning through the messages and the node graph (issue 19).

The adapters carry each footstep's yaw in its pose's quaternion and each sole's in the
reference's rotations, both ways and through both codecs (the rclpy messages and the direct
CDR), and refuse a quaternion that is no footstep's orientation, naming the field and the
value; straight plans and references keep their bytes. Then the real nodes, each its own
process on DDS (domains 231 and 232, localhost: the last two Fast DDS takes, used by no other
test), follow an external yawed plan and a cmd_vel whose
angular.z turns the robot, read in its base frame. Judged on the messages the graph recorded,
never on wall-clock time.
"""

from __future__ import annotations

import math
import os
from dataclasses import replace

import numpy as np
import pytest
from geometry_msgs.msg import Quaternion
from hypothesis import given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Path
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ismpc_ros.core.candidate_generator import CandidateFootstep, VelocityFootstepGenerator
from ismpc_ros.core.errors import PlanError
from ismpc_ros.core.footsteps import LEFT, RIGHT, make_plan
from ismpc_ros.core.gait import GaitSchedule
from ismpc_ros.robots import load_robot
from msg_adapters.cdr import encode_path
from msg_adapters.errors import MessageError
from msg_adapters.outputs import (
    chosen_footsteps_to_cdr,
    chosen_footsteps_to_path,
    gait_markers,
    polygon_corners,
    region_to_polygon,
)
from msg_adapters.plans import (
    align_yaws,
    candidates_to_path,
    cdr_to_plan,
    path_to_candidates,
    path_to_plan,
    plan_to_cdr,
    plan_to_path,
    quaternion_yaw,
    yaw_to_quaternion,
)
from msg_adapters.references import (
    ReferenceSample,
    cdr_to_reference,
    msg_to_reference,
    reference_to_cdr,
    reference_to_msg,
)

EXAMPLES = settings(max_examples=60, deadline=None, derandomize=True, database=None)
ONE_DEGREE = math.radians(1.0)


def turning_plan(yaws: list[float]):
    """A timed plan of len(yaws) footsteps, alternating sides, 0.5 s steps, with these yaws."""
    n = len(yaws)
    positions = [(0.05 * j, 0.05 if j % 2 else -0.05) for j in range(n)]
    sides = [LEFT if j % 2 else RIGHT for j in range(n)]
    landing = [0.5 * j - 0.5 for j in range(n)]
    return make_plan(positions, sides, landing, [t + 0.2 for t in landing], yaws)


#: a walk of yaws: the first in [-pi, pi), each next within pi of the one before (what a
#: quaternion per footstep determines), going on beyond +-pi
yaw_walks = st.tuples(
    st.floats(-math.pi, math.pi, exclude_max=True),
    st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=9),
).map(lambda drawn: list(np.cumsum([drawn[0], *drawn[1]])))


# --- plans ------------------------------------------------------------------------------------
@EXAMPLES
@given(yaws=yaw_walks)
def test_a_yawed_timed_plan_round_trips_through_both_codecs(yaws):
    plan = turning_plan(yaws)
    by_msg = path_to_plan(plan_to_path(plan, 1.0))
    by_cdr = cdr_to_plan(plan_to_cdr(plan, 1_000_000_000))
    crossed = (
        path_to_plan(deserialize_message(plan_to_cdr(plan, 0), Path)),
        cdr_to_plan(serialize_message(plan_to_path(plan, 0.0))),
    )
    for decoded in (by_msg, by_cdr, *crossed):
        if not any(yaws):
            assert decoded.yaws_in_world_rad is None
            continue
        np.testing.assert_allclose(decoded.yaws_in_world_rad, yaws, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(decoded.positions_in_world, plan.positions_in_world)
        np.testing.assert_array_equal(decoded.landing_times_s, plan.landing_times_s)


def test_identity_quaternions_keep_a_straight_plan_and_its_bytes():
    config = load_robot("nao")
    straight = GaitSchedule.standing_start(config, first_support_side=RIGHT).window(0.0)
    assert straight.yaws_in_world_rad is None
    data = plan_to_cdr(straight, 7)
    assert cdr_to_plan(data).yaws_in_world_rad is None
    assert path_to_plan(plan_to_path(straight, 0.0)).yaws_in_world_rad is None
    # zero yaws written are the bytes of the straight plan (identity quaternions)
    zeros = make_plan(
        straight.positions_in_world,
        straight.sides,
        straight.landing_times_s,
        straight.ds_end_times_s,
        np.zeros(len(straight.sides)),
    )
    assert plan_to_cdr(zeros, 7) == data
    # and those of a plan written before yaws existed (encode_path: identity rotations)
    poses = []
    for (x, y), side, start, end in zip(
        straight.positions_in_world.tolist(),
        straight.sides.tolist(),
        straight.landing_times_s.tolist(),
        straight.ds_end_times_s.tolist(),
    ):
        frame = "l_sole" if side == LEFT else "r_sole"
        poses += [(round(start * 1e9), frame, x, y), (round(end * 1e9), frame, x, y)]
    assert encode_path(7, "world", poses) == data


def test_a_window_that_turns_round_is_read_modulo_two_pi_and_aligned():
    config = load_robot("nao")
    rate = config.max_step_yaw_rad / config.step_duration_s
    schedule = GaitSchedule.standing_start(
        config, VelocityFootstepGenerator(config, (0.0, 0.0), rate), first_support_side=RIGHT
    )
    # walk the schedule on until its support footstep has turned past 2 pi
    t = 0.0
    while schedule.support.yaw_rad < 2.0 * math.pi + 0.1:
        t += config.sampling_time_s
        schedule.window(t)
        if schedule.landing_due(t):
            upcoming = schedule.upcoming[0]
            schedule.land(upcoming.x_m, upcoming.y_m)
    window = schedule.window(t)
    decoded = cdr_to_plan(plan_to_cdr(window, 0))
    offset = decoded.yaws_in_world_rad - window.yaws_in_world_rad
    np.testing.assert_allclose(offset, offset[0], atol=1e-9)  # one multiple of 2 pi for all
    assert abs(offset[0]) == pytest.approx(2.0 * math.pi, abs=1e-9)
    aligned = align_yaws(decoded, 1, schedule.support.yaw_rad)
    np.testing.assert_allclose(aligned.yaws_in_world_rad, window.yaws_in_world_rad, atol=1e-9)
    assert align_yaws(window, 1, schedule.support.yaw_rad) is window


@EXAMPLES
@given(yaws=yaw_walks)
def test_an_external_plan_carries_its_yaws_both_ways(yaws):
    steps = [
        CandidateFootstep(0.04 * j, 0.05 * (-1) ** j, LEFT if j % 2 else RIGHT, 1.0 + 0.5 * j,
                          1.2 + 0.5 * j, yaw)
        for j, yaw in enumerate(yaws)
    ]  # fmt: skip
    path = candidates_to_path(steps)
    for msg in (path, deserialize_message(serialize_message(path), Path)):
        back = path_to_candidates(msg, 0.4, 0.5)
        assert [fs.yaw_rad for fs in back] == pytest.approx(yaws, abs=1e-12)
        assert [(fs.x_m, fs.y_m, fs.side, fs.landing_time_s) for fs in back] == [
            (fs.x_m, fs.y_m, fs.side, fs.landing_time_s) for fs in steps
        ]


def _with_orientation(path: Path, index: int, q: tuple[float, float, float, float]) -> Path:
    path.poses[index].pose.orientation = Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])
    return path


BAD_QUATERNIONS = {
    "not unit": ((0.0, 0.0, 0.0, 2.0), "norm 2 is not 1"),
    "zero": ((0.0, 0.0, 0.0, 0.0), "norm 0 is not 1"),
    "not finite": ((0.0, 0.0, math.nan, 1.0), "not finite"),
    "infinite": ((0.0, 0.0, 0.0, math.inf), "not finite"),
    "rolled": ((math.sin(0.05), 0.0, 0.0, math.cos(0.05)), "roll/pitch of 0.1 rad"),
    "pitched": ((0.0, math.sin(0.01), 0.0, math.cos(0.01)), "roll/pitch of 0.02 rad"),
}


@pytest.mark.parametrize("case", sorted(BAD_QUATERNIONS))
def test_an_orientation_that_is_no_footsteps_is_refused_naming_it(case):
    q, reason = BAD_QUATERNIONS[case]
    steps = [
        CandidateFootstep(0.04 * j, 0.05 * (-1) ** j, LEFT if j % 2 else RIGHT, 1.0 + 0.5 * j,
                          1.2 + 0.5 * j, 0.1 * j)
        for j in range(4)
    ]  # fmt: skip
    path = _with_orientation(candidates_to_path(steps), 2, q)
    with pytest.raises(PlanError, match=r"footstep 2: poses\[2\]\.pose\.orientation") as err:
        path_to_candidates(path, 0.4, 0.5)
    assert reason in str(err.value)
    timed = plan_to_path(turning_plan([0.0, 0.1, 0.2, 0.3]), 0.0)
    _with_orientation(timed, 5, q)  # footstep j = 1's full support pose
    for decode in (path_to_plan, lambda m: cdr_to_plan(serialize_message(m))):
        with pytest.raises(PlanError, match=r"footstep 1: poses\[5\]\.pose\.orientation") as err:
            decode(timed)
        assert reason in str(err.value)


def test_quaternions_of_float32_precision_and_small_tilts_are_read():
    yaw = 0.7
    q = np.array(yaw_to_quaternion(yaw), dtype=np.float32).astype(float)
    assert quaternion_yaw(q)[0] == pytest.approx(yaw, abs=1e-6)
    tilted = (math.sin(2e-4), 0.0, 0.0, math.cos(2e-4))  # 0.4 mrad of roll
    assert quaternion_yaw(tilted) == (0.0, "")
    assert quaternion_yaw((0.0, 0.0, 0.0, -1.0))[0] == pytest.approx(0.0, abs=1e-15)


def test_the_two_poses_of_a_footstep_must_share_its_yaw():
    timed = plan_to_path(turning_plan([0.0, 0.1, 0.2, 0.3]), 0.0)
    _with_orientation(timed, 4, yaw_to_quaternion(0.25))
    with pytest.raises(PlanError, match="footstep 1: the two poses of a footstep have different"):
        path_to_plan(timed)


# --- outputs ----------------------------------------------------------------------------------
def test_chosen_footsteps_and_markers_carry_each_footsteps_yaw():
    plan = turning_plan([0.1, 0.3, 0.5, 0.7, 0.9])
    chosen = np.array([[0.11, 0.06], [0.16, -0.04]])
    for path in (
        chosen_footsteps_to_path(plan, chosen, 1.0),
        deserialize_message(chosen_footsteps_to_cdr(plan, chosen, 1_000_000_000), Path),
    ):
        assert len(path.poses) == 4
        yaws = [quaternion_yaw(_q(p.pose.orientation))[0] for p in path.poses]
        assert yaws == pytest.approx([0.1, 0.3, 0.5, 0.7], abs=1e-12)
        markers = gait_markers(1.0, path, (0, 0), (0, 0), (0, 0), (0.1, 0.05), None, 0.26)
        for ns in ("footsteps", "footstep_headings"):
            ours = [m for m in markers.markers if m.ns == ns]
            assert len(ours) == 4
            marker_yaws = [quaternion_yaw(_q(m.pose.orientation))[0] for m in ours]
            assert marker_yaws == pytest.approx([0.1, 0.3, 0.5, 0.7], abs=1e-12)


def _q(o) -> tuple[float, float, float, float]:
    return (o.x, o.y, o.z, o.w)


def test_a_rotated_region_is_published_as_the_rectangle_it_is_in_the_world():
    bounds, yaw = (0.1, 0.3, -0.05, 0.02), 0.5 * math.pi
    polygon = region_to_polygon(bounds, 1.0, frame_yaw_rad=yaw)
    corners = polygon_corners(polygon)
    # R(yaw)^T of each corner is a corner of the box in the support footstep's frame
    c, s = math.cos(yaw), math.sin(yaw)
    in_frame = corners @ np.array([[c, -s], [s, c]])
    expected = [(0.1, -0.05), (0.3, -0.05), (0.3, 0.02), (0.1, 0.02)]
    np.testing.assert_allclose(in_frame, expected, atol=1e-7)  # Point32 is float32
    straight = polygon_corners(region_to_polygon(bounds, 1.0))
    np.testing.assert_allclose(straight, expected, atol=1e-7)


# --- references -------------------------------------------------------------------------------
def random_reference(preview: int, sole_yaws=None, sole_yaw_rates=None) -> ReferenceSample:
    """A reference of random tables with `preview` preview points and these yaws and rates."""
    rng = np.random.default_rng(preview + 7)
    tables = rng.uniform(-0.3, 0.3, size=(2 + preview, 2, 4, 3))
    return ReferenceSample(
        3_000_000_000,
        0.05,
        *tables[0],
        *tables[1],
        tuple((p, v) for p, v in tables[2:]),
        sole_yaws,
        sole_yaw_rates,
    )


def both_codecs(sample: ReferenceSample) -> list[ReferenceSample]:
    """The sample through each codec and each crossing of them, decoded."""
    msg = reference_to_msg(sample)
    return [
        cdr_to_reference(reference_to_cdr(sample)),
        msg_to_reference(msg),
        msg_to_reference(deserialize_message(reference_to_cdr(sample), MultiDOFJointTrajectory)),
        cdr_to_reference(serialize_message(msg)),
    ]


@EXAMPLES
@given(
    yaws=st.lists(st.floats(-math.pi, math.pi, exclude_min=True), min_size=2 * 4, max_size=2 * 4),
    preview=st.integers(0, 2),
)
def test_the_soles_yaws_round_trip_through_both_codecs(yaws, preview):
    sole_yaws = np.array(yaws[: 2 * (2 + preview)]).reshape(2 + preview, 2)
    sample = random_reference(preview, sole_yaws)
    for decoded in both_codecs(sample):
        np.testing.assert_allclose(decoded.sole_yaws_rad, sole_yaws, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(decoded.positions_next, sample.positions_next)
        assert decoded.sole_yaw("r_sole", "next") == pytest.approx(sole_yaws[1, 1], abs=1e-12)


def test_a_reference_without_yaws_keeps_its_bytes_and_decodes_to_zero_yaws():
    tables = np.arange(48.0).reshape(4, 4, 3) * 0.01
    old = ReferenceSample(1_000, 0.05, *tables)
    zeros = ReferenceSample(1_000, 0.05, *tables, sole_yaws_rad=np.zeros((2, 2)))
    assert reference_to_cdr(old) == reference_to_cdr(zeros)
    for decoded in (
        cdr_to_reference(reference_to_cdr(old)),
        msg_to_reference(reference_to_msg(old)),
    ):
        np.testing.assert_array_equal(decoded.sole_yaws_rad, np.zeros((2, 2)))
        assert old.sole_yaw("l_sole") == 0.0 and decoded.sole_yaw("l_sole", "next") == 0.0


@EXAMPLES
@given(
    rates=st.lists(st.floats(-5.0, 5.0), min_size=2 * 4, max_size=2 * 4),
    preview=st.integers(0, 2),
)
def test_the_soles_yaw_rates_ride_in_their_angular_velocities_through_both_codecs(rates, preview):
    yaw_rates = np.array(rates[: 2 * (2 + preview)]).reshape(2 + preview, 2)
    yaws = np.random.default_rng(preview).uniform(-3.0, 3.0, size=(2 + preview, 2))
    sample = random_reference(preview, yaws, yaw_rates)
    msg = reference_to_msg(sample)
    assert [v.angular.z for v in msg.points[-1].velocities] == [0.0, 0.0, *yaw_rates[-1]]
    for decoded in both_codecs(sample):
        if not yaw_rates.any():
            assert decoded.sole_yaw_rates_radps is None  # none given
            continue
        np.testing.assert_array_equal(decoded.sole_yaw_rates_radps, yaw_rates)
        np.testing.assert_allclose(decoded.sole_yaws_rad, sample.sole_yaws_rad, atol=1e-12)


def test_zero_yaw_rates_are_none_given_and_keep_the_bytes():
    tables = np.arange(48.0).reshape(4, 4, 3) * 0.01
    old = ReferenceSample(1_000, 0.05, *tables)
    zeros = ReferenceSample(1_000, 0.05, *tables, sole_yaw_rates_radps=np.zeros((2, 2)))
    assert reference_to_cdr(zeros) == reference_to_cdr(old)
    assert reference_to_msg(zeros) == reference_to_msg(old)
    assert cdr_to_reference(reference_to_cdr(old)).sole_yaw_rates_radps is None
    # rates without yaws (a foot turning back through 0) are written and read
    turning = ReferenceSample(
        1_000, 0.05, *tables, sole_yaw_rates_radps=np.array([[0.0, 0.4], [0.0, 0.5]])
    )
    decoded = cdr_to_reference(reference_to_cdr(turning))
    np.testing.assert_array_equal(decoded.sole_yaw_rates_radps, [[0.0, 0.4], [0.0, 0.5]])
    np.testing.assert_array_equal(decoded.sole_yaws_rad, np.zeros((2, 2)))


@pytest.mark.parametrize("value", [math.nan, math.inf, 1e12])
def test_a_sole_yaw_rate_that_is_not_finite_is_refused_naming_it(value):
    tables = np.arange(48.0).reshape(4, 4, 3) * 0.01
    msg = reference_to_msg(ReferenceSample(1_000, 0.05, *tables))
    msg.points[1].velocities[3].angular.z = value
    field = r"points\[1\]\.velocities\[3\] \(r_sole\)\.angular\.z"
    for decode in (msg_to_reference, lambda m: cdr_to_reference(serialize_message(m))):
        with pytest.raises(MessageError, match=field):
            decode(msg)
    # the com's and the zmp's angular velocities are not used
    msg = reference_to_msg(ReferenceSample(1_000, 0.05, *tables))
    msg.points[0].velocities[0].angular.z = value
    assert msg_to_reference(msg).sole_yaw_rates_radps is None


@pytest.mark.parametrize("case", sorted(BAD_QUATERNIONS))
def test_a_sole_rotation_that_is_no_yaw_is_refused_naming_it(case):
    q, reason = BAD_QUATERNIONS[case]
    tables = np.arange(48.0).reshape(4, 4, 3) * 0.01
    msg = reference_to_msg(ReferenceSample(1_000, 0.05, *tables, sole_yaws_rad=np.ones((2, 2))))
    r = msg.points[1].transforms[2].rotation
    r.x, r.y, r.z, r.w = q
    field = r"points\[1\]\.transforms\[2\] \(l_sole\)\.rotation"
    for decode in (msg_to_reference, lambda m: cdr_to_reference(serialize_message(m))):
        with pytest.raises(MessageError, match=field) as err:
            decode(msg)
        assert reason in str(err.value)
    # the com's and the zmp's rotations are not used
    msg = reference_to_msg(ReferenceSample(1_000, 0.05, *tables))
    r = msg.points[0].transforms[0].rotation
    r.x, r.y, r.z, r.w = q
    assert np.array_equal(msg_to_reference(msg).sole_yaws_rad, np.zeros((2, 2)))


# --- the node graph ---------------------------------------------------------------------------
#: one domain per graph test (Fast DDS computes no ports above 232)
DOMAINS = {"plan": 231, "cmd_vel": 232}


def graph(tmp_path, domain_id: int, **kwargs):
    from ismpc_ros.tools.graph import GraphRun, analyze_bag, run_graph

    kwargs.setdefault("real_time_factor", 0.0)  # lock-step, as fast as the graph answers
    run = GraphRun(out_dir=tmp_path, domain_id=domain_id, timeout_s=240.0, **kwargs)
    result = run_graph(run)
    return result, analyze_bag(result["bag"], load_robot(run.robot).eta)


def stood_on(ticks):
    """(touch-down time, x, y, side, yaw) of each footstep the walk stood on, in order."""
    out = []
    for tick in ticks:
        entry = (
            round(tick["support_ramp_s"][0], 9),
            *tick["support_footstep"],
            tick["support_side"],
            tick["footstep_yaws"][1],
        )
        if not out or out[-1][1:4] != entry[1:4]:
            out.append(entry)
    return out


@pytest.mark.ros
@pytest.mark.slow
def test_the_graph_follows_an_external_plan_with_yawed_footsteps(tmp_path):
    config = load_robot("nao")
    # a curve of 12 steps, 0.4 rad/s, with a step timing of its own (0.55 s), after the first
    # step the walk is committed to from rest (the plan node keeps the swing target: a plan's
    # footsteps landing no later restate it)
    start = GaitSchedule.standing_start(
        config, VelocityFootstepGenerator(config), first_support_side=RIGHT
    )
    start.window(0.0)
    committed = start.upcoming[0]
    generator = VelocityFootstepGenerator(config, (0.04, 0.0), 0.4)
    extra = config.sampling_time_s
    steps, last = [], committed
    for _ in range(12):
        fs = generator.following(last)  # one T_s after `last`, then one period more
        last = replace(
            fs, landing_time_s=fs.landing_time_s + extra, ds_end_time_s=fs.ds_end_time_s + extra
        )
        steps.append(last)
    assert steps[-1].yaw_rad > 2.0
    # STA off: the plan's timing is kept exactly
    result, analysis = graph(
        tmp_path,
        DOMAINS["plan"],
        robot="nao",
        duration_s=steps[-1].landing_time_s + 1.5,
        footstep_plan=candidates_to_path(steps),
        sta=False,
        bridge=False,
    )
    ticks = analysis["ticks"]
    assert len(ticks) == round((steps[-1].landing_time_s + 1.5) / 0.05), result["counts"]
    diag = analysis["diagnostics"]["ismpc_ros: footstep_plan_node"]
    assert diag["source"] == "footstep_plan" and diag["rejected_plans"] == "0"
    walked = stood_on(ticks)[2:]  # after the initial support foot and the committed step
    assert len(walked) >= len(steps)
    for (t, x, y, side, yaw), fs in zip(walked, steps):
        assert side == fs.side
        assert t == pytest.approx(fs.landing_time_s, abs=1e-6)  # timing exact (ns stamps)
        assert math.hypot(x - fs.x_m, y - fs.y_m) < 0.01
        assert abs(yaw - fs.yaw_rad) < ONE_DEGREE
    # IS-MPC's chosen footsteps x_f^1 carry the plan's yaw of the footstep they choose
    by_landing = {round(fs.landing_time_s, 6): fs for fs in (committed, *steps)}
    checked = 0
    for tick in ticks:
        if tick.get("chosen_footstep_yaws") and tick["t"] < steps[-1].landing_time_s:
            target = by_landing[round(tick["adapted_next_landing_s"], 6)]
            assert abs(tick["chosen_footstep_yaws"][0] - target.yaw_rad) < ONE_DEGREE
            x, y = tick["chosen_footsteps"][0]
            assert math.hypot(x - target.x_m, y - target.y_m) < 0.01
            checked += 1
    assert checked > 0.8 * len(steps) * 10  # nearly every cycle of the walk
    # the reference's soles end at the plan's last yaws (both feet parallel, standing)
    final = ticks[-1]["sole_yaws"]
    last = math.remainder(steps[-1].yaw_rad, 2.0 * math.pi)
    for yaw in final:
        assert abs(math.remainder(yaw - last, 2.0 * math.pi)) < ONE_DEGREE


@pytest.mark.ros
@pytest.mark.slow
def test_cmd_vel_turns_in_the_base_frame_then_walks_along_the_new_heading(tmp_path):
    """angular.z turns the robot on the spot; linear.x after 90 degrees walks it along world y.

    The forward command is given when the footstep that completes the quarter turn becomes the
    swing target (the plan node keeps the target and re-plans after it); should the command
    come one step late, the robot has turned one step more, which the checks allow for.
    """
    config = load_robot("nao")
    step_yaw = math.pi / 10.0  # within max_step_yaw_rad = 0.35: five steps make 90 degrees
    yaw_rate = step_yaw / config.step_duration_s
    forward = 0.3  # beyond NAO's 0.16 m/s: clamped by the plan node

    def policy(topic: str, data: bytes):
        if topic != "/adapted_timing":
            return None
        plan = cdr_to_plan(data)
        yaws = plan.yaws_in_world_rad
        if yaws is not None and len(yaws) > 2 and yaws[2] >= 0.5 * math.pi - 1e-6:
            return (forward, 0.0, 0.0)
        return None

    result, analysis = graph(
        tmp_path,
        DOMAINS["cmd_vel"],
        robot="nao",
        duration_s=9.0,
        cmd_vel=(0.0, 0.0, yaw_rate),
        command_policy=policy,
        bridge=False,
    )
    ticks = analysis["ticks"]
    assert len(ticks) == 180, result["counts"]
    landed = stood_on(ticks)
    yaws = [entry[4] for entry in landed]
    # on the spot, step_yaw per step from the first (the command came before the walk)
    heading = yaws[-1]
    turns = round(heading / step_yaw)
    assert heading == pytest.approx(turns * step_yaw, abs=1e-9)
    assert 0.5 * math.pi - 1e-9 <= heading <= 0.5 * math.pi + step_yaw + 1e-9
    turning = [e for e in landed if 0.0 < e[4] < heading - 1e-9]
    for entry in turning:  # the feet stay around the start while turning
        assert math.hypot(entry[1], entry[2]) < config.foot_separation_m
    # then straight along the heading: each footstep 2 v T_s ahead of the one before on its
    # side, in the direction of the heading (the base frame's x axis)
    clamped = 0.5 * config.admissible_x_m / config.step_duration_s
    straight = [e for e in landed if abs(e[4] - heading) < 1e-9]
    assert len(straight) >= 8
    for before, after in zip(straight[2:], straight[4:]):
        dx, dy = after[1] - before[1], after[2] - before[2]
        assert math.hypot(dx, dy) == pytest.approx(
            2.0 * clamped * config.step_duration_s, abs=0.01
        )
        assert abs(math.remainder(math.atan2(dy, dx) - heading, 2.0 * math.pi)) < 0.1
    # the CoM moved along world y (the heading is 90 degrees, or one step more)
    com = np.array([tick["com"] for tick in ticks])
    moved = com[-1] - com[-40]  # the last 2 s
    assert moved[1] > 0.2 and abs(moved[0]) < 0.35 * moved[1]
    diag = analysis["diagnostics"]["ismpc_ros: footstep_plan_node"]
    assert float(diag["yaw_rate_rad_s"]) == 0.0
    assert [float(v) for v in diag["velocity_mps"].strip("[]").split(",")] == pytest.approx(
        [clamped, 0.0]
    )
    assert int(diag["clamped_commands"]) >= 1


# --- the plan node's command and plan inputs, in process --------------------------------------
@pytest.fixture
def nao_context():
    """rclpy with NAO's params file, in this file's first domain (no graph runs meanwhile)."""
    import rclpy
    from factories import params_path

    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    rclpy.init(
        args=["test", "--ros-args", "--params-file", str(params_path("nao"))],
        domain_id=DOMAINS["plan"],
    )
    yield
    rclpy.try_shutdown()


def _diagnostic_values(sent) -> list[dict[str, str]]:
    from diagnostic_msgs.msg import DiagnosticArray

    return [
        {kv.key: kv.value for kv in status.values} | {"message": status.message}
        for _, msg in sent
        if isinstance(msg, DiagnosticArray)
        for status in msg.status
    ]


def test_the_plan_node_clamps_a_turn_once_and_refuses_a_non_finite_one(nao_context):
    from geometry_msgs.msg import Twist

    from ismpc_ros.nodes.footstep_plan_node import FootstepPlanNode

    node = FootstepPlanNode()
    try:
        sent = []
        for pub in list(node.publishers):
            pub.publish = lambda msg, topic=pub.topic_name: sent.append((topic, msg))
        config = node.config
        limit = config.max_step_yaw_rad / config.step_duration_s  # 0.7 rad/s on NAO
        twist = Twist()
        twist.linear.x, twist.angular.z = 0.05, 5.0
        for _ in range(3):  # the same command three times: clamped three times, said once
            node.on_cmd_vel(twist)
        assert node.velocity.yaw_rate_rad_s == pytest.approx(limit)
        assert node.clamped_commands == 3
        warned = [v for v in _diagnostic_values(sent) if v["message"] == "cmd_vel clamped"]
        assert len(warned) == 1
        assert float(warned[0]["cmd_vel_requested_rad_s"]) == 5.0
        assert float(warned[0]["cmd_vel_clamped_rad_s"]) == pytest.approx(limit)
        # the candidates turn by max_step_yaw_rad a step, in the base frame
        window = node.schedule.window(0.0)
        steps = np.diff(window.yaws_in_world_rad[1:])
        assert steps == pytest.approx([config.max_step_yaw_rad] * len(steps))
        for bad in (math.nan, math.inf, 1e7):
            twist.angular.z = bad
            node.on_cmd_vel(twist)
        assert node.health.rejected == 3
        assert node.velocity.yaw_rate_rad_s == pytest.approx(limit)  # the last valid command
        twist.angular.z = -0.2  # within the limits: taken as it is, no WARN
        node.on_cmd_vel(twist)
        assert node.velocity.yaw_rate_rad_s == -0.2 and node.clamped_commands == 3
    finally:
        node.destroy_node()


def test_an_external_plan_is_read_at_the_walks_turn_count(nao_context):
    from ismpc_ros.nodes.footstep_plan_node import FootstepPlanNode

    node = FootstepPlanNode()
    try:
        # a robot that has turned round once: its support footstep at 2 pi + 0.3
        support = node.schedule.support
        node.schedule.support = replace(support, yaw_rad=2.0 * math.pi + 0.3)
        steps = [
            CandidateFootstep(0.0, 0.05, LEFT, 1.0, 1.2, 0.5),
            CandidateFootstep(0.0, -0.05, RIGHT, 1.5, 1.7, 0.7),
        ]
        read = path_to_candidates(candidates_to_path(steps), 0.4, 0.5)
        assert [fs.yaw_rad for fs in node.aligned(read)] == pytest.approx(
            [2.0 * math.pi + 0.5, 2.0 * math.pi + 0.7]
        )
        node.schedule.support = support  # yaw 0: the plan as it is read
        assert node.aligned(read) is read
    finally:
        node.destroy_node()

"""The gait reference's preview: the plan it carries, its message, the bridge that follows it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ismpc_ros.core.candidate_generator import CandidateFootstep
from ismpc_ros.core.footsteps import LEFT, RIGHT
from ismpc_ros.core.reference_preview import preview_points
from ismpc_ros.core.simulation import ClosedLoop, feet_in_world
from ismpc_ros.robots import load_robot
from ismpc_ros.robots.nao.bridge import gait_reference, gait_reference_of
from msg_adapters.errors import MessageError
from msg_adapters.references import (
    ReferenceSample,
    cdr_to_reference,
    msg_to_reference,
    reference_to_cdr,
    reference_to_msg,
)

STEPS = 6


def loop_preview(config, loop, t: float, record: dict):
    """The preview of the tick the loop has just run at t, and the feet (left, right) after it."""
    after = dict(record, swing_foot=loop.swing.position.tolist())
    left, right = (np.asarray(p) for p in feet_in_world(after))
    points = preview_points(
        config,
        t,
        loop.state,
        loop.last_solution,
        loop.schedule.window(t),
        {LEFT: left, RIGHT: right},
        int(record["support_side"]),
        loop.swing,
        STEPS,
        dict(loop.gait.foot_yaws),
    )
    return points, left, right


def walk_with_previews(robot: str, ticks: int):
    """A LIP walk without STA: each tick's preview, and what the loop did next."""
    config = load_robot(robot)
    loop = ClosedLoop(config, velocity_mps=(0.1, 0.0))
    previews, actual = {}, {}
    for k in range(ticks):
        t = k * config.sampling_time_s
        record = loop.step()
        swing = (loop.swing.position.copy(), loop.swing.velocity.copy())
        previews[k], left, right = loop_preview(config, loop, t, record)
        actual[k + 1] = (loop.state.copy(), left, right)
        # the gait generator's swing foot is the loop's own: the preview copies it
        assert np.array_equal(swing[0], loop.swing.position)
        assert np.array_equal(swing[1], loop.swing.velocity)
    return config, loop, previews, actual


@pytest.mark.parametrize("robot", ["nao", "hrp4"])
def test_the_preview_is_the_walk_the_controller_then_makes(robot):
    # an undisturbed walk follows its plan: each instant of a preview is what the loop did at
    # that instant, landings included (the receding horizon moves the CoM by a millimetre,
    # and HRP-4's chosen footsteps, which its speed-bound swing heads for, by 2 mm)
    _, _, previews, actual = walk_with_previews(robot, 120)
    com_errors, feet_errors = [], []
    for k, points in previews.items():
        assert len(points) == STEPS
        for j, point in enumerate(points, start=2):
            if k + j not in actual:
                continue
            state, left, right = actual[k + j]
            com_errors.append(np.abs(point.state[:, 0] - state[:, 0]).max())
            feet_errors.append(
                max(np.abs(point.feet[LEFT] - left).max(), np.abs(point.feet[RIGHT] - right).max())
            )
    assert max(com_errors) < 3e-3
    assert max(feet_errors) < 3e-3
    # the previews cross landings: the feet move in them, both feet
    moved = {
        side
        for points in previews.values()
        for a, b in zip(points[:-1], points[1:])
        for side in (LEFT, RIGHT)
        if np.abs(a.feet[side] - b.feet[side]).max() > 1e-3
    }
    assert moved == {LEFT, RIGHT}


def test_the_preview_com_is_the_lip_under_the_planned_zmp_velocities():
    # quadrature: x'' = eta^2 (x - z), z' = u_j integrated numerically from the state of
    # t_{k+1}, u_j the QP's ZMP velocities u_{k+1}, u_{k+2}, .., against the exact LIP steps
    config = load_robot("nao")
    loop = ClosedLoop(config, velocity_mps=(0.1, 0.0))
    for _ in range(25):
        record = loop.step()
    solution = loop.last_solution
    points, _, _ = loop_preview(config, loop, 24 * config.sampling_time_s, record)
    eta2 = config.eta**2
    delta = config.sampling_time_s
    velocities = solution.zmp_velocities_mps
    y = np.concatenate([loop.state[:, 0], loop.state[:, 1], loop.state[:, 2]])
    for j, point in enumerate(points, start=1):

        def rhs(_t, y, u=velocities[j]):
            return np.concatenate([y[2:4], eta2 * (y[:2] - y[4:6]), u])

        y = solve_ivp(rhs, (0.0, delta), y, rtol=1e-12, atol=1e-14).y[:, -1]
        assert np.allclose(point.state, np.column_stack([y[:2], y[2:4], y[4:6]]), atol=1e-9)
        assert np.array_equal(point.zmp_velocity_mps, velocities[j + 1])


def test_a_finite_plan_ends_in_a_still_preview():
    # two footsteps, then the plan closes the feet and stands: the previews that reach past
    # the last landing keep that foot where it landed, and once standing nothing moves
    config = load_robot("nao")
    half = 0.5 * config.foot_separation_m
    steps = [
        CandidateFootstep(
            0.03 * j,
            (half if j % 2 else -half),
            LEFT if j % 2 else RIGHT,
            config.step_duration_s * j,
            config.step_duration_s * j + config.double_support_duration_s,
        )
        for j in (1, 2)
    ]
    loop = ClosedLoop(config, footstep_plan=steps)
    still = 0
    for k in range(int(round(3.0 / config.sampling_time_s))):
        t = k * config.sampling_time_s
        record = loop.step()
        assert "fell" not in record
        points, left, right = loop_preview(config, loop, t, record)
        if not loop.schedule.window(t).next_is_step:
            still += 1
            for point in points:
                assert np.array_equal(point.feet[LEFT], left)
                assert np.array_equal(point.feet[RIGHT], right)
                assert not point.feet_velocity[LEFT].any()
                assert not point.feet_velocity[RIGHT].any()
    assert still > 10


def _tables(rng, n):
    return [(rng.normal(size=(4, 3)), rng.normal(size=(4, 3))) for _ in range(n)]


def test_the_bridge_samples_the_preview_at_its_rows_and_continues_from_the_last():
    rng = np.random.default_rng(3)
    rows = _tables(rng, 2 + 4)
    delta_ns = 50_000_000
    ref = gait_reference(1_000_000_000, delta_ns, *rows[0], *rows[1], rows[2:])
    assert ref.preview_end_ns == 1_000_000_000 + 5 * delta_ns
    for i, (positions, _) in enumerate(rows):
        com, left, right = ref.sample(1_000_000_000 + i * delta_ns)
        assert np.allclose(com, positions[0]) and np.allclose(left, positions[2])
        assert np.allclose(right, positions[3])
    # velocity of the Hermite pieces matches the rows' velocities (finite differences)
    h = 10  # ns
    for i, (_, velocities) in enumerate(rows[1:-1], start=1):
        t = 1_000_000_000 + i * delta_ns
        forward = (ref.sample(t + h)[0] - ref.sample(t)[0]) / (h * 1e-9)
        backward = (ref.sample(t)[0] - ref.sample(t - h)[0]) / (h * 1e-9)
        assert np.allclose(forward, velocities[0], atol=1e-3)
        assert np.allclose(backward, velocities[0], atol=1e-3)
    # past the last row: on at its velocity
    last_p, last_v = rows[-1]
    com, _, _ = ref.sample(ref.preview_end_ns + 10_000_000)
    assert np.allclose(com, last_p[0] + 0.01 * last_v[0])
    # without a preview, the reference is what it always was: past t_{k+1}, on at its velocity
    plain = gait_reference(1_000_000_000, delta_ns, *rows[0], *rows[1])
    assert plain.preview_end_ns == plain.end_ns
    com, _, _ = plain.sample(plain.end_ns + 20_000_000)
    assert np.allclose(com, rows[1][0][0] + 0.02 * rows[1][1][0])
    t = 1_000_000_000 + 20_000_000
    assert np.allclose(plain.sample(t)[0], ref.sample(t)[0])


def test_the_preview_round_trips_through_both_codecs():
    rng = np.random.default_rng(5)
    rows = _tables(rng, 2 + 3)
    sample = ReferenceSample(
        7_000_000_000, 0.05, *rows[0], *rows[1], tuple((p, v) for p, v in rows[2:])
    )
    for decoded in (
        cdr_to_reference(reference_to_cdr(sample)),
        msg_to_reference(reference_to_msg(sample)),
    ):
        assert decoded.t_ns == sample.t_ns and decoded.delta_s == pytest.approx(0.05)
        assert len(decoded.preview) == 3
        for (p, v), (q, w) in zip(sample.preview, decoded.preview):
            assert np.array_equal(p, q) and np.array_equal(v, w)
        ref = gait_reference_of(decoded)
        assert ref.preview_end_ns == sample.t_ns + 4 * 50_000_000
    plain = ReferenceSample(7_000_000_000, 0.05, *rows[0], *rows[1])
    assert cdr_to_reference(reference_to_cdr(plain)).preview == ()


def test_a_preview_point_off_its_instant_is_refused():
    rng = np.random.default_rng(6)
    rows = _tables(rng, 3)
    msg = reference_to_msg(ReferenceSample(0, 0.05, *rows[0], *rows[1], (rows[2],)))
    msg.points[2].time_from_start.nanosec = 120_000_000  # not 2 x 50 ms
    with pytest.raises(MessageError, match=r"points\[2\].time_from_start"):
        msg_to_reference(msg)
    msg = reference_to_msg(ReferenceSample(0, 0.05, *rows[0], *rows[1], (rows[2],) * 70))
    with pytest.raises(MessageError, match="points"):
        msg_to_reference(msg)


def test_the_body_walks_through_stalls_on_the_preview_that_fell_it_without():
    # the offline body, references held up by seeded stalls (1 per second, 50-200 ms): with
    # one period of extrapolation IS-MPC fails, with the preview the walk goes on
    from ismpc_ros.research.latency_study import StallModel, run_latency_walk

    stalls = StallModel(rate_hz=1.0, seed=0)
    without = run_latency_walk("extrapolate", stalls, duration_s=4.0)
    assert without["fell"], without
    with_preview = run_latency_walk("preview", stalls, duration_s=4.0)
    assert not with_preview["fell"], with_preview
    assert with_preview["bridge"]["extrapolated_commands"] > 0
    assert with_preview["stalls"] >= 3


def test_the_preview_turns_the_feet_as_the_walk_does():
    # a turning walk (0.3 rad/s): each preview's sole yaws are those the walk then has
    config = load_robot("nao")
    loop = ClosedLoop(config, velocity_mps=(0.05, 0.0), yaw_rate_rad_s=0.3)
    previews, actual = {}, {}
    for k in range(100):
        t = k * config.sampling_time_s
        record = loop.step()
        assert "fell" not in record
        actual[k + 1] = dict(loop.gait.foot_yaws)
        previews[k], _, _ = loop_preview(config, loop, t, record)
    errors = [
        abs(point.feet_yaw_rad[side] - actual[k + j][side])
        for k, points in previews.items()
        for j, point in enumerate(points, start=2)
        if k + j in actual
        for side in (LEFT, RIGHT)
    ]
    turned = max(abs(y) for yaws in actual.values() for y in yaws.values())
    assert turned > 0.5  # the walk turned
    assert max(errors) < 1e-3

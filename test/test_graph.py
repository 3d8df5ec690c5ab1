"""The node graph across processes on real DDS: each test in its own ROS_DOMAIN_ID."""

from __future__ import annotations

import itertools
import os

import numpy as np
import pytest

from ismpc_ros.core.candidate_generator import CandidateFootstep
from ismpc_ros.core.footsteps import LEFT, RIGHT
from ismpc_ros.core.simulation import Push
from ismpc_ros.research.controllers import run_controller
from ismpc_ros.robots import load_robot
from ismpc_ros.tools.graph import GraphRun, analyze_bag, run_graph
from msg_adapters.plans import candidates_to_path

pytestmark = [pytest.mark.ros, pytest.mark.slow]

_DOMAINS = itertools.count(100 + (os.getpid() % 50) * 2)
V_A_PUSH = (97.5, -136.5, 2.7, 0.1)


def graph(tmp_path, **kwargs):
    kwargs.setdefault("real_time_factor", 0.0)  # lock-step, as fast as the graph answers
    run = GraphRun(out_dir=tmp_path, domain_id=next(_DOMAINS), timeout_s=240.0, **kwargs)
    result = run_graph(run)
    config = load_robot(run.robot)
    return result, analyze_bag(result["bag"], config.eta)


def landings(ticks):
    """(time, x, y, side) of every footstep the walk stood on, from per-cycle support data."""
    out = []
    for tick in ticks:
        entry = (
            round(tick["support_ramp_s"][0], 6),
            *np.round(tick["support_footstep"], 6),
            tick["support_side"],
        )
        if not out or out[-1][1:] != entry[1:]:
            out.append(entry)
    return out


def assert_walks_as_the_core(ticks, core_ticks, keys):
    """Every graph tick has the core's values (to 1e-6) of these tick record keys."""
    by_t = {round(t["t"], 6): t for t in core_ticks}
    for tick in ticks:
        ref = by_t[round(tick["t"], 6)]
        for key in keys:
            np.testing.assert_allclose(
                tick[key], ref[key], rtol=0, atol=1e-6, err_msg=f"{key} at t = {tick['t']}"
            )


def test_graph_reproduces_the_core_simulation_of_the_va_push_with_sta(tmp_path):
    result, analysis = graph(tmp_path, robot="hrp4", duration_s=4.0, push=V_A_PUSH, sta=True)
    ticks = analysis["ticks"]
    assert len(ticks) == 400, result["counts"]
    config = load_robot("hrp4")
    core = run_controller("ismpc-sta", config, 4.0, push=Push(V_A_PUSH[:2], 2.7, 0.1))
    assert not core.fell
    assert_walks_as_the_core(
        ticks,
        core.ticks,
        ("com", "adapted_next_landing_s", "candidate_next_landing_s", "support_footstep"),
    )
    # the step due at 3.0 s was shortened, as in the core simulation (to 2.851 s)
    shortened = [t for t in ticks if t["t"] > 2.7 and t["adapted_next_landing_s"] < 2.9]
    assert shortened
    assert analysis["diagnostics"]["ismpc_ros: lip_plant_node"]["fell"] == "no"


def test_graph_carries_the_next_step_the_sect_5c_rule_re_times(tmp_path):
    # V-B's footprint and a 250 N forward push: STA lands at once and re-times the next step
    # (sta_node), the footstep plan node applies both to its schedule, and the walk goes on
    # exactly as the core's
    footprint = {"footprint_x_m": 0.01, "footprint_y_m": 0.01}
    push = (250.0, 0.0, 3.2, 0.1)
    result, analysis = graph(
        tmp_path, robot="hrp4", duration_s=4.5, push=push, extra_parameters=footprint
    )
    ticks = analysis["ticks"]
    assert len(ticks) == 450, result["counts"]
    config = load_robot("hrp4", footprint)
    core = run_controller("ismpc-sta", config, 4.5, push=Push(push[:2], 3.2, 0.1))
    assert not core.fell
    rule = [t for t in core.ticks if "sta_following_step_s" in t]
    assert rule and rule[0]["sta_following_step_recovers"]
    assert_walks_as_the_core(ticks, core.ticks, ("com", "adapted_next_landing_s"))
    # the footsteps stood on, with their touch-down times: the re-timed step lands when the
    # core's does
    assert [entry[0] for entry in landings(ticks)] == pytest.approx(
        [entry[0] for entry in landings(core.ticks)], abs=1e-6
    )
    assert analysis["diagnostics"]["ismpc_ros: lip_plant_node"]["fell"] == "no"
    sta = analysis["diagnostics"]["ismpc_ros: sta_node"]
    assert int(sta["next_step_retimings"]) == len(rule)


def test_graph_without_sta_fails_where_the_core_fails(tmp_path):
    result, analysis = graph(tmp_path, robot="hrp4", duration_s=3.0, push=V_A_PUSH, sta=False)
    config = load_robot("hrp4")
    core = run_controller("ismpc", config, 3.0, push=Push(V_A_PUSH[:2], 2.7, 0.1))
    assert core.fell and core.failure_time_s == pytest.approx(2.75)
    ticks = analysis["ticks"]
    by_t = {round(t["t"], 6): t for t in core.ticks}
    before = [t for t in ticks if t["t"] < core.failure_time_s - 1e-9]
    assert len(before) == 275
    for tick in before:
        ref = by_t[round(tick["t"], 6)]
        np.testing.assert_allclose(tick["com"], ref["com"], atol=1e-6)
        assert tick["adapted_next_landing_s"] == pytest.approx(ref["candidate_next_landing_s"])
    gait = analysis["diagnostics"]["ismpc_ros: gait_generator_node"]
    assert int(gait["qp_failures"]) > 0 and "infeasible" in gait["message"]


def test_a_plan_from_an_external_publisher_is_followed(tmp_path):
    config = load_robot("nao")
    steps = []
    for j in range(1, 14):
        side = LEFT if j % 2 else RIGHT  # the right foot supports first, the left swings
        steps.append(
            CandidateFootstep(
                0.04 * j,
                0.005 * j + side * 0.05,
                side,
                0.5 * j,
                0.5 * j + config.double_support_duration_s,
            )
        )
    plan = candidates_to_path(steps)
    # STA off: the plan's timing is kept exactly (with STA, NAO's nominal walk shifts some
    # steps by a few ms, see doc/reproduction.md)
    result, analysis = graph(
        tmp_path, robot="nao", duration_s=5.0, footstep_plan=plan, sta=False, bridge=False
    )
    walked = landings(analysis["ticks"])[1:]  # after the initial support foot
    assert len(walked) >= 9
    for (t, x, y, side), expected in zip(walked, steps):
        assert side == expected.side
        assert (x, y) == pytest.approx((expected.x_m, expected.y_m), abs=0.01)
        assert t == pytest.approx(expected.landing_time_s, abs=1e-6)
    diag = analysis["diagnostics"]["ismpc_ros: footstep_plan_node"]
    assert diag["source"] == "footstep_plan"


def test_cmd_vel_changes_the_gait(tmp_path):
    # the gait only: no bridge process; the default velocity (0.1 m/s) makes 0.05 m steps
    config = load_robot("nao")
    assert config.walk_velocity_mps[0] * config.step_duration_s == pytest.approx(0.05)
    _, slow = graph(
        tmp_path / "slow", robot="nao", duration_s=5.0, cmd_vel=(0.03, 0.0), bridge=False
    )
    xs = [x for t, x, _, _ in landings(slow["ticks"]) if t > 3.0]
    assert len(xs) >= 3
    assert float(np.mean(np.diff(xs))) == pytest.approx(0.015, abs=0.005)


def test_the_plant_paces_the_cycles_like_a_robot_loop(tmp_path):
    """real_time_factor 1: one state per control period of wall time, every cycle answered.

    The plant keeps an absolute schedule: a load delays some states and the next ones catch up in
    a burst, so single periods prove nothing and the span is judged loosely from below; a
    lock-step plant sends the 40 states in a few tens of milliseconds.
    """
    from ismpc_ros.tools.bag import BagReader

    result, analysis = graph(
        tmp_path, robot="nao", duration_s=2.0, real_time_factor=1.0, bridge=False
    )
    assert len(analysis["ticks"]) == 40, result["counts"]  # delta = 0.05 s on NAO
    with BagReader(result["bag"]) as bag:
        sent = [m.log_time_ns for m in bag.messages(["/com_state"], decode=False)]
    periods_s = np.diff(np.asarray(sent[1:])) * 1e-9  # the first state waits for discovery
    assert periods_s.sum() >= 0.5 * 0.05 * len(periods_s)


def test_the_nao_bridge_turns_the_walk_into_joint_commands(tmp_path):
    """joint_commands at 83 Hz in the bag; their FK puts the soles and CoM on the references."""
    from ismpc_ros.robots.nao.bridge_check import joint_command_fidelity
    from ismpc_ros.robots.nao.joints import JOINT_STATE_NAMES

    result, analysis = graph(tmp_path, robot="nao", duration_s=4.0, push=(12.0, 0.0, 2.7, 0.1))
    assert len(analysis["ticks"]) == 80
    fidelity = joint_command_fidelity(result["bag"])
    assert fidelity["joint_names"] == list(JOINT_STATE_NAMES)
    assert fidelity["stamp_period_ms"] == [12.048]  # one command every 1/83 s, none lost
    # every instant up to the last clock time (3.95 s: the plant stops at 4 s)
    assert fidelity["commands"] == int(3.95 / 0.012048) + 1
    assert fidelity["checked"] == fidelity["commands"]
    # the shortened step after the push asks for faster joints than NAO's: held back at the
    # velocity limits (and reported); every other command reproduces the references
    assert fidelity["max_sole_error_mm_unlimited"] < 1.0
    assert fidelity["max_com_error_mm_unlimited"] < 2.0
    assert fidelity["max_speed_over_limit"] <= 1.0 + 1e-6
    bridge = analysis["diagnostics"]["ismpc_ros: nao_bridge_node"]
    assert int(bridge["unreachable"]) == 0 and bridge["nao_lola"] == "off"
    assert int(bridge["limited_commands"]) == fidelity["velocity_limited"]
    assert "ik_ms_median" in bridge and "stiffness" in bridge

"""Faults injected into the running graph (``python -m ismpc_ros faults``), one class each.

Every run is a fresh multi-process graph in a domain of its own, paced at real time; the
assertions are on what the record shows (alarms, lost cycles, non-finite values, how the walk
ended), never on how many periods the detection took on this machine: that figure is the
command's table, in doc/reliability.md. The runs go two at a time (each in its own domain, its
own rclpy context), started with the module's first test; each test waits for its own.
"""

from __future__ import annotations

import os
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import pytest

from ismpc_ros.tools.faults import FAULTS_BY_NAME, _finite_floats, analyze, format_table, run_fault

#: the robot of these runs: NAO's 50 ms cycle fits the cross-process round trip on a loaded
#: two-core machine, so a 3 s fault walk takes 3 s (HRP-4's 10 ms cycle ran at a third of real
#: time there); the mechanisms under test are the same for every robot
ROBOT = "nao"
DELTA_S = 0.05  # NAO's control period
#: the faults the tests run, longest first (two at a time), each with its domain offset
RUNS = {
    "now_plan": 23,
    "kill_sta": 21,
    "kill_gait_generator": 22,
    "nan_state": 1,
    "huge_steps_plan": 3,
    "withheld_state": 4,
    "clock_jump_back": 5,
    "huge_cmd_vel": 20,
}


@pytest.fixture(scope="module")
def faults(tmp_path_factory):
    """Each fault's run, as a future: (its output directory, its summary)."""
    out = tmp_path_factory.mktemp("faults")

    def one(name: str) -> tuple[Path, dict]:
        domain = 150 + (os.getpid() + RUNS[name]) % 50
        return out / name, run_fault(FAULTS_BY_NAME[name], ROBOT, out / name, domain)

    with ThreadPoolExecutor(max_workers=2) as pool:
        futures: dict[str, Future] = {name: pool.submit(one, name) for name in RUNS}
        yield futures


def run(name: str, faults: dict[str, Future]) -> dict:
    """That fault's summary, once its graph is done; its exception if it raised one."""
    return faults[name].result()[1]


def assert_no_garbage(result: dict) -> None:
    assert result["nonfinite_messages"] == {}, result
    assert result["cycles_lost"] == 0, result
    assert result["fell"] is None, result


def test_a_bad_state_is_rejected_and_the_walk_goes_on(faults):
    result = run("nan_state", faults)
    assert_no_garbage(result)
    assert result["detected"] is not None and result["detected"]["level"] == "ERROR"
    assert "rejected com_state" in result["detected"]["message"]
    assert result["last_state_s"] == pytest.approx(3.0 - DELTA_S)


def test_a_bad_plan_is_refused_naming_it(faults):
    result = run("huge_steps_plan", faults)
    assert_no_garbage(result)
    alarm = result["detected"]
    assert alarm is not None and alarm["level"] == "ERROR", result
    assert "rejected footstep_plan" in alarm["message"]


def test_a_withheld_state_is_a_stall_and_the_walk_resumes(faults):
    result = run("withheld_state", faults)
    assert_no_garbage(result)
    assert result["detected"]["level"] == "ERROR"
    assert "stalled" in result["detected"]["message"]
    assert result["last_state_s"] == pytest.approx(3.0 - DELTA_S)


def test_a_clock_that_jumps_back_is_reported_and_harmless(faults):
    result = run("clock_jump_back", faults)
    assert_no_garbage(result)
    assert "clock jumped back" in result["detected"]["message"]


def test_a_huge_velocity_is_clamped_with_a_warning(faults):
    result = run("huge_cmd_vel", faults)
    assert_no_garbage(result)
    assert result["detected"]["level"] == "WARN"
    assert "clamped" in result["detected"]["message"]


def test_a_killed_sta_is_an_error_the_walk_goes_on_and_the_restarted_one_rejoins(faults):
    result = run("kill_sta", faults)
    assert_no_garbage(result)
    assert result["detected"]["level"] == "ERROR"
    assert result["last_state_s"] == pytest.approx(4.0 - DELTA_S)
    log = (faults["kill_sta"].result()[0] / "logs" / "restart" / "sta_node.log").read_text()
    assert "Traceback" not in log


def test_a_killed_gait_generator_stops_the_graph_safely_and_its_restart_refuses(faults):
    result = run("kill_gait_generator", faults)
    assert_no_garbage(result)
    assert result["detected"]["level"] == "ERROR"
    assert result["last_state_s"] < 2.0  # stopped, not walking on without a controller
    out = faults["kill_gait_generator"].result()[0]
    log = (out / "logs" / "restart" / "gait_generator_node.log").read_text()
    assert "refusing to take over" in log
    # the bridge held, then ramped the stiffness down
    from ismpc_ros.tools.bag import BagReader

    messages = []
    with BagReader(out / "faults.mcap") as reader:
        for record in reader.messages(["/diagnostics"]):
            for status in record.message.status:
                if status.name.endswith("nao_bridge_node"):
                    messages.append(status.message)
    assert any("stiffness ramps down" in m for m in messages), messages


def test_a_finite_plan_landing_from_now_is_followed_and_ends_standing(faults):
    result = run("now_plan", faults)
    assert_no_garbage(result)
    assert result["last_state_s"] == pytest.approx(6.0 - DELTA_S)


def test_the_table_names_every_fault_and_the_scanner_sees_nan():
    assert not _finite_floats([1.0, float("nan")])
    assert _finite_floats({"a": 1}.values())
    fake = {
        "fault": "x",
        "description": "d",
        "detected": None,
        "cycles_lost": 0,
        "cycles": 3,
        "nonfinite_messages": {},
        "fell": None,
        "expected_stop": False,
        "last_state_s": 1.0,
    }
    assert "| x (d) | not reported |" in format_table([fake])


def test_analyze_counts_lost_cycles(tmp_path):
    """A record with a state but no reference for one cycle loses that cycle."""
    from nav_msgs.msg import Odometry
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from ismpc_ros.tools.bag import BagWriter

    path = tmp_path / "lost.mcap"
    with BagWriter(path) as writer:
        writer.add_topic("/com_state_raw", "nav_msgs/msg/Odometry")
        writer.add_topic("/reference", "trajectory_msgs/msg/MultiDOFJointTrajectory")
        for k in range(5):
            state = Odometry()
            state.header.stamp.nanosec = k * 10_000_000
            writer.write("/com_state_raw", state, k + 1)
            if k != 2:
                reference = MultiDOFJointTrajectory()
                reference.header.stamp.nanosec = k * 10_000_000
                writer.write("/reference", reference, k + 1)
    result = analyze(path, "hrp4", None)
    assert result["cycles"] == 4 and result["cycles_lost"] == 1

"""The bag-replay harness: CI replays the project's recorded logs through the node graph.

No test here passes or fails on wall-clock time: the control period is judged by the nodes'
own thread CPU time (their /diagnostics), and that judging is tested on synthetic diagnostics.
"""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import pytest

from ismpc_ros.core.errors import ConfigError
from ismpc_ros.tools.bag import BagError, BagReader, BagWriter
from ismpc_ros.tools.replay import (
    CONTROLLERS,
    ReplayError,
    UnansweredCycles,
    judge_cpu_deadlines,
    read_inputs,
    recorded_robot,
    replay_bag,
    trim_bag,
    validate,
)

LOGS = Path(__file__).resolve().parent / "logs"
_DOMAINS = itertools.count(160 + (os.getpid() % 20) * 3)


def run(name, tmp_path):
    result = replay_bag(
        LOGS / f"{name}.mcap", None, tmp_path, progress=False, domain_id=next(_DOMAINS)
    )
    return validate(result)


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("name", ["nao_nominal", "nao_push_sta"])
def test_recorded_walks_replay_cycle_by_cycle_without_violation(name, tmp_path):
    report = run(name, tmp_path)
    assert report["cycles"] == 120 and report["robot"] == "nao"
    assert report["violations"] == []
    # the replayed outputs were compared with the recorded ones, cycle by cycle
    assert report["compared_with_recorded"] == {"/adapted_timing": 120, "/reference": 120}
    # every controller node reported its CPU time, so the period was judged for each
    assert report["cpu"]["unjudged"] == []
    assert set(report["cpu"]["nodes"]) >= set(CONTROLLERS)
    # wall-clock figures are reported, not judged
    assert set(report["wall_ms"]) == {"median", "p99", "max"}
    with BagReader(tmp_path / "replay.mcap") as bag:
        assert bag.topics["/com_state"].message_count == 120
        # one reference per cycle; a state the replay offered again (its answer was slow on a
        # loaded machine) may be answered again, with the very same reference
        references: dict[int, object] = {}
        for _topic, _type, _log, msg in bag.messages(topics=("/reference",)):
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            assert references.setdefault(stamp, msg) == msg, stamp
        assert len(references) == 120
        for topic in ("/com_state", "/reference", "/adapted_timing", "/diagnostics"):
            assert {q["durability"] for q in bag.topics[topic].offered_qos_profiles} == {
                "volatile"
            }, topic
        assert bag.custom_data["ismpc_ros.robot"] == "nao"


@pytest.mark.ros
@pytest.mark.slow
def test_the_push_without_sta_is_reported_with_the_failing_cycles(tmp_path):
    report = run("nao_push_no_sta", tmp_path)
    assert not report["ok"]
    checks = {v["check"] for v in report["violations"]}
    assert "no IS-MPC solution (the gait generator held the ZMP)" in checks
    first = min(v["cycle_s"] for v in report["violations"])
    assert 2.7 <= first <= 3.2  # the push starts at 2.7 s
    assert report["pushes_in_bag"] == 2


def test_logs_hold_the_inputs_and_the_outputs_to_compare(tmp_path):
    inputs = read_inputs(LOGS / "nao_push_sta.mcap")
    assert len(inputs["states"]) == 120
    assert len(inputs["wrenches"]) == 2
    assert len(inputs["recorded"]["/reference"]) == 120
    assert inputs["settings"] == {
        "ismpc_ros.robot": "nao",
        "ismpc_ros.sta_enabled": "true",
        "ismpc_ros.plant": "lip",
    }


def test_the_reference_bags_of_rosbag2_are_read_and_rejected_clearly(tmp_path):
    from factories import shared_reference

    bag = shared_reference("bags/talker.mcap")
    if not bag.exists():
        pytest.skip("../shared/reference/bags is not beside the repository")
    inputs = read_inputs(bag)  # topics the harness does not use are ignored
    assert inputs["states"] == {}
    with pytest.raises(BagError, match="no com_state.*/topic .std_msgs/msg/String"):
        replay_bag(bag, "nao", tmp_path, progress=False, domain_id=next(_DOMAINS))


def test_the_robot_comes_from_the_bag_and_another_one_is_refused():
    settings = read_inputs(LOGS / "nao_nominal.mcap")["settings"]
    assert recorded_robot(settings, None) == "nao"
    assert recorded_robot(settings, "nao") == "nao"
    with pytest.raises(ConfigError, match="recorded with robot 'nao'"):
        recorded_robot(settings, "hrp4")
    assert recorded_robot({}, "hrp4") == "hrp4"  # a bag that does not say: the user's
    with pytest.raises(ConfigError, match="pass --robot"):
        recorded_robot({}, None)


def test_a_topic_of_another_type_is_not_read_as_an_input(tmp_path):
    from std_msgs.msg import String

    with BagWriter(tmp_path / "b.mcap") as writer:
        writer.write("/com_state", String(data="not a state"), 1)
    inputs = read_inputs(tmp_path / "b.mcap")
    assert inputs["states"] == {} and inputs["ignored"] == {"/com_state": "std_msgs/msg/String"}


def test_trimming_a_log_keeps_each_channels_offered_qos(tmp_path):
    from nav_msgs.msg import Path as PathMsg
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    latched = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    with BagWriter(tmp_path / "full.mcap", custom_data={"ismpc_ros.robot": "nao"}) as writer:
        writer.add_topic("/footstep_plan", "nav_msgs/msg/Path", latched)
        writer.write("/footstep_plan", PathMsg(), 1)
        writer.write("/cmd_vel_other", PathMsg(), 2)
    trim_bag(tmp_path / "full.mcap", tmp_path / "trim.mcap")
    with BagReader(tmp_path / "trim.mcap") as reader:
        assert set(reader.topics) == {"/footstep_plan"}
        assert reader.topics["/footstep_plan"].offered_qos_profiles[0]["durability"] == (
            "transient_local"
        )
        assert reader.custom_data == {"ismpc_ros.robot": "nao"}


# --- the CPU deadline, judged from the nodes' diagnostics (synthetic: no timing involved) ---


def periodic(node, median=1.0, p99=2.0, maximum=3.0, misses=0, prefix="ismpc_ros: "):
    """A periodic status of a node as health.NodeHealth publishes it."""
    return (
        f"{prefix}{node}",
        {
            "cycle_cpu_ms_median": str(median),
            "cycle_cpu_ms_p99": str(p99),
            "cycle_cpu_ms_max": str(maximum),
            "cpu_deadline_misses": str(misses),
            "cycle_ms_max": "900.0",
        },
    )


def miss(node, t_s, cpu_ms, wall_ms, prefix="ismpc_ros: "):
    """The status a node publishes for one cycle whose thread CPU time exceeded the period."""
    return (
        f"{prefix}{node}",
        {
            "cpu_deadline_miss_t_s": f"{t_s:.6f}",
            "cycle_cpu_ms": str(cpu_ms),
            "cycle_wall_ms": str(wall_ms),
        },
    )


def test_cycles_within_the_period_by_cpu_are_no_violation_however_long_their_wall_time():
    # wall times far above the period (a loaded machine) are figures, never violations
    statuses = [periodic(node, median=2.0, p99=4.0, maximum=9.0) for node in CONTROLLERS]
    judged = judge_cpu_deadlines(statuses, 0.05, startup_until_s=0.05)
    assert judged["violations"] == [] and judged["startup_misses"] == []
    assert judged["unjudged"] == []
    assert judged["nodes"]["sta_node"]["cpu_ms"] == {"median": 2.0, "p99": 4.0, "max": 9.0}


def test_a_cpu_deadline_miss_names_the_cycle_the_node_and_its_cpu_and_wall_times():
    statuses = [periodic(node) for node in CONTROLLERS]
    statuses += [
        miss("sta_node", 1.25, 61.2, 83.4),
        miss("sta_node", 1.25, 61.2, 83.4),
        periodic("sta_node", maximum=61.2, misses=1),
    ]
    judged = judge_cpu_deadlines(statuses, 0.05, startup_until_s=0.05)
    assert judged["violations"] == [
        {
            "cycle_s": 1.25,
            "check": "CPU time exceeds the period",
            "node": "sta_node",
            "cpu_ms": 61.2,
            "wall_ms": 83.4,
            "period_ms": 50.0,
        }
    ]
    assert judged["nodes"]["sta_node"]["cpu_deadline_misses"] == 1


def test_the_first_cycle_is_start_up_and_not_judged():
    statuses = [
        miss("gait_generator_node", 0.05, 70.0, 90.0, prefix="/"),
        periodic("gait_generator_node", misses=1, prefix=""),
    ]
    judged = judge_cpu_deadlines(statuses, 0.05, startup_until_s=0.05)
    assert judged["violations"] == []
    assert [m["node"] for m in judged["startup_misses"]] == ["gait_generator_node"]


def test_misses_counted_but_not_itemized_are_a_violation():
    statuses = [
        miss("footstep_plan_node", 2.0, 55.0, 60.0),
        periodic("footstep_plan_node", misses=3),
    ]
    judged = judge_cpu_deadlines(statuses, 0.05)
    checks = [(v["check"], v["node"]) for v in judged["violations"]]
    assert checks == [
        ("CPU time exceeds the period", "footstep_plan_node"),
        ("CPU deadline misses without their cycle", "footstep_plan_node"),
    ]
    assert judged["violations"][1]["counted"] == 3 and judged["violations"][1]["itemized"] == 1


def test_a_node_without_cpu_figures_is_reported_unjudged_and_malformed_values_do_not_raise():
    statuses = [
        periodic("sta_node"),
        ("ismpc_ros: footstep_plan_node", {"cycles": "3"}),
        (
            "ismpc_ros: gait_generator_node",
            {"cycle_cpu_ms_median": "n/a", "cpu_deadline_misses": "x"},
        ),
    ]
    judged = judge_cpu_deadlines(statuses, 0.05)
    assert judged["violations"] == []
    assert judged["unjudged"] == ["footstep_plan_node", "gait_generator_node"]


def test_a_graph_that_stops_answering_stops_the_replay():
    in_a_row = UnansweredCycles(in_a_row=3, in_all=10)
    assert [in_a_row.stop_after(a) for a in (False, False, True, False, False, False)] == [
        False,
        False,
        False,
        False,
        False,
        True,
    ]
    in_all = UnansweredCycles(in_a_row=3, in_all=4)
    assert [in_all.stop_after(a) for a in (False, True, False, True, False, True, False)] == [
        False,
        False,
        False,
        False,
        False,
        False,
        True,
    ]


@pytest.mark.ros
@pytest.mark.slow
def test_nodes_that_do_not_come_up_in_time_are_a_clear_error_not_a_hang(tmp_path):
    with pytest.raises(ReplayError, match="did not come up within 0 s"):
        replay_bag(
            LOGS / "nao_nominal.mcap",
            None,
            tmp_path,
            progress=False,
            domain_id=next(_DOMAINS),
            startup_timeout_s=0.0,
        )


@pytest.mark.ros
@pytest.mark.slow
def test_a_bag_written_by_rosbags_own_writer_is_replayed(tmp_path):
    """The measured states of a log, copied (same CDR) into a bag that rosbags writes."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from ismpc_ros.tools.bag import BagReader

    typestore = get_typestore(Stores.ROS2_JAZZY)
    path = tmp_path / "by_rosbags"
    with (
        BagReader(LOGS / "nao_nominal.mcap", decode=False) as reader,
        Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer,
    ):
        states = writer.add_connection("/com_state", "nav_msgs/msg/Odometry", typestore=typestore)
        clock = writer.add_connection("/clock", "rosgraph_msgs/msg/Clock", typestore=typestore)
        connections = {"/com_state": states, "/clock": clock}
        for topic, _type, log_ns, data in reader.messages(topics=list(connections)):
            writer.write(connections[topic], log_ns, bytes(data))
    result = replay_bag(path, "nao", tmp_path / "out", progress=False, domain_id=next(_DOMAINS))
    report = validate(result)
    assert report["cycles"] == 120
    assert report["violations"] == []
    assert report["compared_with_recorded"] == {}  # rosbags' bag holds inputs only


@pytest.mark.ros
@pytest.mark.slow
def test_the_command_exits_non_zero_and_the_report_names_cycle_check_values(tmp_path):
    import json
    import subprocess
    import sys

    env = dict(os.environ)
    repo = Path(__file__).resolve().parent.parent
    env["PYTHONPATH"] = str(repo) + os.pathsep + env.get("PYTHONPATH", "")
    env["ROS_DOMAIN_ID"] = str(next(_DOMAINS))
    report = tmp_path / "report.json"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "ismpc_ros",
            "replay",
            str(LOGS / "nao_push_no_sta.mcap"),
            "--report",
            str(report),
            "--out",
            str(tmp_path / "out"),
        ],
        env=env,
        cwd=repo,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 1, done.stdout + done.stderr
    assert "violations" in done.stdout and "t = 2.800 s: no IS-MPC solution" in done.stdout
    content = json.loads(report.read_text())
    first = content["violations"][0]
    assert set(first) >= {"cycle_s", "check"} and first["cycle_s"] == 2.8
    assert content["robot"] == "nao" and content["sta"] is False  # both from the bag
    assert set(content["wall_ms"]) == {"median", "p99", "max"} and "nodes" in content["cpu"]

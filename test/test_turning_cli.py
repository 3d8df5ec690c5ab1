"""--yaw-rate on the command line (issue 19): simulate turns on the LIP, demo through the graph.

run.json's ticks carry every footstep's yaw; bad yaw rates exit 2 with one line, as every
option does; the demo gives the twist to the plan node on cmd_vel (angular.z) before the walk.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ismpc_ros.robots import load_robot
from ismpc_ros.tools.cli import main


def test_simulate_turns_nao_in_place_on_the_lip(tmp_path, capsys):
    code = main(
        [
            "simulate",
            "--robot",
            "nao",
            "--yaw-rate",
            "0.3",
            "--velocity",
            "0",
            "0",
            "--duration",
            "6",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "walked without failure" in out and "turned by" in out
    document = json.loads((tmp_path / "run.json").read_text())
    assert document["settings"]["yaw_rate_rad_s"] == 0.3
    assert document["settings"]["velocity_mps"] == [0.0, 0.0]
    config = load_robot("nao")
    ticks = document["ticks"]
    assert len(ticks) == 120 and not document["fell"]
    for tick in ticks:
        # theta_j of j = -1, 0 and of every candidate, in that order
        assert len(tick["footstep_yaws"]) == 2 + len(tick["candidates"])
        yaws = np.array(tick["footstep_yaws"])
        steps = np.diff(yaws)  # each footstep 0.3 T_s = 0.15 rad after the one before
        assert np.all((np.abs(steps) < 1e-9) | (np.abs(steps - 0.15) < 1e-9)), yaws
        assert math.hypot(*tick["com"]) < 0.5 * config.foot_separation_m  # on the spot
    # footsteps from the first after the committed step turn by 0.15 rad each
    supports = [tick["footstep_yaws"][1] for tick in ticks]
    landed = sorted(set(round(y, 9) for y in supports))
    assert landed[:3] == pytest.approx([0.0, 0.15, 0.3])
    assert supports[-1] == pytest.approx(0.15 * (len(landed) - 1))
    assert supports[-1] > 1.0
    # the swing foot turns toward its target's yaw, never beyond it
    for tick in ticks:
        assert -1e-9 <= tick["swing_foot_yaw"] <= tick["footstep_yaws"][2] + 1e-9


def test_a_circle_walked_by_the_command_line_turns_as_the_core_does(tmp_path):
    from ismpc_ros.core.simulation import simulate
    from ismpc_ros.core.sta import StepTimingAdapter

    code = main(
        [
            "simulate",
            "--robot",
            "hrp4",
            "--yaw-rate",
            "0.1",
            "--velocity",
            "0.1",
            "0",
            "--duration",
            "3",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    ticks = json.loads((tmp_path / "run.json").read_text())["ticks"]
    config = load_robot("hrp4")
    core = simulate(
        config,
        3.0,
        velocity_mps=(0.1, 0.0),
        timing_adapter=StepTimingAdapter(config, enabled=True),
        yaw_rate_rad_s=0.1,
    )
    assert len(ticks) == len(core.ticks) == 300
    for ours, theirs in zip(ticks, core.ticks):
        assert ours["footstep_yaws"] == theirs["footstep_yaws"]
        assert ours["com"] == pytest.approx(theirs["com"], abs=1e-12)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["simulate", "--yaw-rate", "nan"], "parameter 'yaw-rate' = nan: is not finite"),
        (["simulate", "--yaw-rate", "inf"], "parameter 'yaw-rate' = inf: is not finite"),
        (["simulate", "--yaw-rate", "-11"], "exceeds 10 rad/s"),
        (["simulate", "--yaw-rate", "fast"], "argument --yaw-rate: invalid float value"),
        (["simulate", "--yaw-rate"], "argument --yaw-rate: expected one argument"),
        (
            ["simulate", "--yaw-rate", "0.2", "--controller", "dcm-sta"],
            "the DCM baseline (dcm-sta) walks straight",
        ),
        (["demo", "--yaw-rate", "nan"], "parameter 'yaw-rate' = nan: is not finite"),
        (["demo", "--yaw-rate", "20"], "exceeds 10 rad/s"),
        (["demo", "--velocity", "0.1", "nan"], "parameter 'velocity'"),
        (["demo", "--velocity", "0.1"], "argument --velocity: expected 2 arguments"),
    ],
)
def test_a_bad_yaw_rate_is_one_line_and_exit_2(args, message, tmp_path, capsys):
    code = main([*args, "--out", str(tmp_path)])
    assert code == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), captured.err
    assert message in lines[0]
    assert not any(tmp_path.iterdir())  # refused before any work


def test_the_help_lists_the_yaw_rate(capsys):
    for command in ("simulate", "demo"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        assert "--yaw-rate RAD_S" in capsys.readouterr().out


@pytest.mark.ros
@pytest.mark.slow
def test_the_demo_gives_the_twist_to_the_graph(tmp_path, monkeypatch):
    """demo --yaw-rate: the plan node walks the twist from the start, the bag says so."""
    from ismpc_ros.tools.bag import BagReader
    from ismpc_ros.tools.graph import analyze_bag

    monkeypatch.setenv("ROS_DOMAIN_ID", "231")  # this file's graph (test_turning_nodes: 231, 232)
    args = ["demo", "--robot", "nao", "--no-push", "--duration", "3", "--real-time-factor", "0"]
    code = main([*args, "--yaw-rate", "0.4", "--velocity", "0", "0", "--out", str(tmp_path)])
    assert code == 0
    bag = tmp_path / "demo.mcap"
    with BagReader(bag) as reader:
        twists = [msg for _, _, _, msg in reader.messages(topics=("/cmd_vel",))]
    assert twists and all((t.linear.x, t.linear.y, t.angular.z) == (0.0, 0.0, 0.4) for t in twists)
    ticks = analyze_bag(bag, load_robot("nao").eta)["ticks"]
    assert len(ticks) == 60
    # the plan node had the twist before cycle 0: every step turns by 0.4 T_s = 0.2 rad
    first = ticks[0]["footstep_yaws"]
    assert first[:2] == [0.0, 0.0]  # the feet at rest, j = -1 and the standing footstep
    assert np.diff(first[1:]) == pytest.approx([0.2] * (len(first) - 2))
    assert ticks[-1]["footstep_yaws"][1] == pytest.approx(
        0.2 * round(ticks[-1]["footstep_yaws"][1] / 0.2)
    )
    assert ticks[-1]["footstep_yaws"][1] >= 0.4 - 1e-9
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["cmd_vel"] == [0.0, 0.0, 0.4]
    assert summary["recovered"] and summary["cycles_recorded"] == 60
    # the reference carries each sole's yaw rate (its velocity's angular.z: the swing foot's at
    # t_{k+1}, 0 on the ground); Simpson's rule over three consecutive references' rates gives
    # the swing yaw's increment over their two periods (exact: the yaw is a cubic over them)
    from msg_adapters.references import cdr_to_reference

    with BagReader(bag) as reader:
        samples = [
            cdr_to_reference(record.message)
            for record in reader.messages(["/reference"], decode=False)
        ]
    checked = 0
    for first, middle, last in zip(samples, samples[1:], samples[2:]):
        tables = [s.sole_yaw_rates_radps for s in (first, middle, last)]
        if any(table is None for table in tables):
            continue
        assert all(np.array_equal(table[0], table[1]) for table in tables)
        for sole in (0, 1):
            rates = [table[1, sole] for table in tables]  # at t_{k-1}, t_k, t_{k+1}
            if 0.0 in rates:
                continue
            assert all(table[1, 1 - sole] == 0.0 for table in tables)  # one foot turns
            increment = last.sole_yaws_rad[1, sole] - middle.sole_yaws_rad[0, sole]
            simpson = 2 * 0.05 / 6.0 * (rates[0] + 4.0 * rates[1] + rates[2])
            assert simpson == pytest.approx(increment, abs=1e-9), last.t_ns
            checked += 1
    assert checked >= 15

"""The tick replay benchmark (research/tick_replay.py): it replays what the closed loop solved.

Its figures are times and are not judged here; what is checked is that the replay is the
closed loop's work (the same solutions, to the bit, for straight and turning walks) and that
a baseline of the same code gives the same solutions, so its per-tick ratios compare like
with like.
"""

import math

import pytest

from ismpc_ros.core import ismpc
from ismpc_ros.research import tick_replay
from ismpc_ros.research.bench import bench_walks


@pytest.fixture(scope="module")
def report():
    return tick_replay.run(["nao"], num_ticks=60, rounds=2, baseline=ismpc.__file__)


def test_the_replay_solves_what_the_closed_loop_solved(report):
    rows = report["nao"]
    assert list(rows) == ["forward", "turn in place", "circle r = 1 m", "circle r = 0.33 m"]
    for name, row in rows.items():
        assert row["replay_matches_capture"], name
        assert 0.0 < row["median_us"] <= row["p99_us"] < math.inf, name


def test_a_baseline_of_the_same_code_gives_the_same_solutions(report):
    for name, row in report["nao"].items():
        assert row["baseline_max_dzdot_mps"] == 0.0, name
        assert 0.0 < row["ratio_median"] < math.inf, name


def test_the_captured_turning_ticks_solve_the_coupled_qp():
    config = tick_replay.load_robot("nao")
    velocity, omega = bench_walks(config)["circle r = 1 m"]
    ticks, answers = tick_replay.capture(config, velocity, omega, 30)
    assert len(ticks) == len(answers) == 30
    assert all(answer is not None for answer in answers)
    turning = [plan for _, plan, _ in ticks if ismpc.common_yaw(plan) is None]
    assert len(turning) > 20  # the circle's windows hold footsteps of different yaws


def test_the_report_prints_a_row_per_walk(report):
    text = tick_replay.format_report(report)
    for name in report["nao"]:
        assert name in text
    assert "differs" not in text


def test_a_noisy_measurement_reaches_is_mpc_and_the_replay_still_matches():
    config = tick_replay.load_robot("nao")
    velocity, omega = bench_walks(config)["turn in place"]
    clean, _ = tick_replay.capture(config, velocity, omega, 30)
    noisy, answers = tick_replay.capture(config, velocity, omega, 30, state_noise=1e-3)
    # the CoM position and velocity IS-MPC saw are noisy from the first tick
    assert (noisy[0][2] - clean[0][2])[:, :2].std() > 1e-4
    # the ZMP is IS-MPC's own state: the plant integrated the ZMP velocity it was given
    delta = config.sampling_time_s
    for k in range(29):
        integrated = noisy[k][2][:, 2] + delta * answers[k][0]
        assert noisy[k + 1][2][:, 2] == pytest.approx(integrated, abs=1e-12)
    times, replayed = tick_replay.replay(config, noisy, 1, (ismpc,))
    assert tick_replay._same(replayed[0], answers)


@pytest.mark.parametrize(
    "argv", [["--ticks", "5"], ["--state-noise", "nan"], ["--state-noise", "0.5"]]
)
def test_the_command_line_refuses_bad_arguments(argv):
    with pytest.raises(SystemExit) as exit_info:
        tick_replay.main(argv)
    assert exit_info.value.code == 2

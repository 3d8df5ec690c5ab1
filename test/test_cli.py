"""The command line: outputs a user relies on and clear errors for bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ismpc_ros.bench import format_report, run_bench
from ismpc_ros.cli import main

REPO = Path(__file__).resolve().parent.parent


def run_cli(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "ismpc_ros", *args], capture_output=True,
                          text=True, env=env, timeout=300, cwd=REPO)


def test_simulate_writes_run_json_and_png(tmp_path):
    code = main(["simulate", "--robot", "nao", "--duration", "3", "--velocity", "0.06", "0.03",
                 "--out", str(tmp_path)])
    assert code == 0
    document = json.loads((tmp_path / "run.json").read_text())
    assert (tmp_path / "run.png").stat().st_size > 10_000
    assert document["fell"] is False and document["failure"] is None
    assert document["parameters"]["robot_name"] == "nao"
    assert document["settings"]["velocity_mps"] == [0.06, 0.03]
    ticks = document["ticks"]
    assert len(ticks) == 60
    for key in ("t", "com", "com_velocity", "zmp", "x_u", "y_u", "support_footstep",
                "previous_footstep", "candidates", "chosen_footsteps", "qp_status",
                "qp_solve_time_s", "candidate_next_landing_s", "adapted_next_landing_s"):
        assert key in ticks[10], key
    # the footsteps walked advance diagonally
    assert ticks[-1]["support_footstep"][0] > 0.1 and ticks[-1]["support_footstep"][1] > 0.0


def test_a_push_without_sta_reports_the_failure(tmp_path):
    code = main(["simulate", "--robot", "hrp4", "--duration", "5", "--push", "97.5", "-136.5",
                 "2.7", "0.1", "--sta", "off", "--out", str(tmp_path)])
    assert code == 0
    document = json.loads((tmp_path / "run.json").read_text())
    assert document["fell"] is True
    assert 2.7 <= document["failure"]["time_s"] <= 3.0
    assert "infeasible" in document["failure"]["reason"]
    assert document["settings"]["push"] == [97.5, -136.5, 2.7, 0.1]
    assert document["settings"]["controller"] == "ismpc"
    # STA off still monitors F_est, so the failure can be explained from the record
    assert {"xu_min", "xu_max", "yu_min", "yu_max"} <= set(document["ticks"][-1])
    assert {t["sta_status"] for t in document["ticks"]} == {"disabled"}


def test_the_same_push_with_sta_is_recovered_and_the_summary_says_how(tmp_path, capsys):
    code = main(["simulate", "--robot", "hrp4", "--duration", "8", "--push", "97.5", "-136.5",
                 "2.7", "0.1", "--out", str(tmp_path)])
    assert code == 0
    document = json.loads((tmp_path / "run.json").read_text())
    assert document["fell"] is False and document["settings"]["controller"] == "ismpc-sta"
    out = capsys.readouterr().out
    assert "walked without failure" in out and "next landing 3.000 ->" in out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["simulate", "--robot", "atlas"], "unknown robot (known: hrp4, nao)"),
        (["simulate", "--duration", "-1"], "'duration'"),
        (["simulate", "--duration", "nan"], "'duration'"),
        (["simulate", "--push", "1", "2", "nan", "0.1"], "'push'"),
        (["simulate", "--push", "1", "2", "1.0", "-0.1"], "'push'"),
        (["simulate", "--velocity", "nan", "0"], "not finite"),
        (["simulate", "--set", "mass_kg=-3"], "'mass_kg'"),
        (["simulate", "--set", "no_such_key=1"], "'no_such_key'"),
        (["simulate", "--sta", "off", "--controller", "ismpc-sta"], "'sta'"),
        (["sweep", "--axis", "x", "--push-time", "-1"], "'push'"),
        (["sweep", "--axis", "x", "--scan", "0"], "'scan'"),
        (["demo", "--no-push", "--push", "1", "0", "2", "0.1"], "exclude each other"),
        (["demo", "--real-time-factor", "-1"], "'real-time-factor'"),
    ],
)
def test_bad_input_is_one_clear_line_not_a_traceback(args, message):
    result = run_cli(*args)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert message in result.stderr
    assert result.stderr.startswith("error: ")


def test_invalid_params_file_names_the_key(tmp_path, monkeypatch):
    params = tmp_path / "params"
    params.mkdir()
    source = (REPO / "params" / "hrp4.yaml").read_text()
    (params / "bad.yaml").write_text(source.replace("com_height_m: 0.75", "com_height_m: -0.75"))
    monkeypatch.setattr("ismpc_ros.robots.params_directory", lambda: params)
    assert main(["simulate", "--robot", "bad", "--out", str(tmp_path / "out")]) == 2


def test_invalid_params_file_message(tmp_path, monkeypatch, capsys):
    params = tmp_path / "params"
    params.mkdir()
    source = (REPO / "params" / "hrp4.yaml").read_text()
    (params / "bad.yaml").write_text(source.replace("step_duration_min_s: 0.2",
                                                    "step_duration_min_s: 0.9"))
    monkeypatch.setattr("ismpc_ros.robots.params_directory", lambda: params)
    assert main(["simulate", "--robot", "bad", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "step_duration_min_s" in err and "step_duration_max_s" in err


def test_bench_report_has_every_figure():
    report = run_bench(1000, robots=("nao",), backends=["daqp", "quadprog"])
    entry = report["ismpc"]["nao"]
    assert entry["package_backend"] == "daqp"
    assert [row["backend"] for row in entry["rows"]] == ["daqp", "quadprog"]
    for row in entry["rows"]:
        assert row["ticks"] >= 1000 and row["failures"] == 0
        for part in ("build", "solve", "total"):
            assert 0 < row[part]["median_us"] <= row[part]["p99_us"] <= row[part]["max_us"]
    rule = report["sta"]["nao"]["next_step_rule"]
    assert rule["runs"] > 0  # the 16 N push makes QP-STA infeasible, so the search runs
    assert 0 < rule["search"]["median_us"] <= rule["search"]["p99_us"]
    text = format_report(report)
    assert "package backend: daqp" in text and "quadprog" in text
    assert "Sect. V-C next-step search, nao" in text

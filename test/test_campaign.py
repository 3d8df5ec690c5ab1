"""The push campaign (ismpc_ros/research/campaign.py) and the body's model-error knobs.

Offline trials only (run_body_walk in worker processes): the machinery (seeding, pairing,
parallel trials, the table, the outputs, the command line) on a few short trials, and one
frontal push of doc/campaign.md that fells the body without STA and is recovered with it.
Outcomes are asserted, never times.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("mujoco")

from ismpc_ros.core.errors import ConfigError  # noqa: E402
from ismpc_ros.research.campaign import (  # noqa: E402
    NO_MODEL_ERRORS,
    CampaignSpec,
    Trial,
    body_walk_settings,
    draw_trials,
    format_table,
    graph_parameters,
    largest_withstood,
    lip_trial,
    merge_reports,
    offline_trial,
    pendulum_fall_time_s,
    run_campaign,
    sta_changes,
    summarize,
    wilson_interval,
    write_outputs,
)
from ismpc_ros.research.campaign import main as campaign_main  # noqa: E402
from ismpc_ros.robots.nao.body import nao_body_constants, nao_urdf_path  # noqa: E402
from ismpc_ros.sim.mujoco_body import BodyError, MujocoBody, SimOptions  # noqa: E402
from ismpc_ros.tools.cli import main  # noqa: E402

#: the frontal push of doc/campaign.md that separates the modes (nominal body): a force on the
#: torso of FRONTAL_IMPULSE_NS over FRONTAL_DURATION_S, starting at FRONTAL_TIME_S
FRONTAL_IMPULSE_NS = 2.4
FRONTAL_DURATION_S = 0.1
FRONTAL_TIME_S = 2.75


def test_wilson_interval_matches_known_values_and_scipy():
    low, high = wilson_interval(9, 10)  # the paper's 9 of 10: the textbook 0.596-0.982
    assert low == pytest.approx(0.5958, abs=1e-4) and high == pytest.approx(0.9821, abs=1e-4)
    low, high = wilson_interval(2, 10)
    assert low == pytest.approx(0.0567, abs=1e-4) and high == pytest.approx(0.5098, abs=1e-4)
    from scipy.stats import binomtest

    for k, n in ((0, 20), (6, 20), (18, 20), (20, 20), (1, 3), (37, 50)):
        ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-9)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    for bad in ((3, 2), (-1, 5)):
        with pytest.raises(ConfigError):
            wilson_interval(*bad)


def test_trials_are_seeded_paired_and_within_their_ranges():
    spec = CampaignSpec(trials=12, impulses_ns=(1.0, 2.0), engine="offline", seed=3)
    trials = draw_trials(spec)
    assert trials == draw_trials(spec)  # the seed decides everything
    other = draw_trials(replace(spec, seed=4))
    assert [t.phase_in_cycle for t in other] != [t.phase_in_cycle for t in trials]
    assert len(trials) == 2 * 12 * 2 and [t.index for t in trials] == list(range(48))
    drawn = (
        "phase_in_cycle",
        "mass_scale",
        "com_offset_m",
        "friction",
        "joint_noise_rad",
        "orientation_noise_rad",
        "noise_seed",
        "push_time_s",
    )
    by_draw: dict[int, list[Trial]] = {}
    for t in trials:
        by_draw.setdefault(t.draw, []).append(t)
    for group in by_draw.values():  # both modes and both sizes meet the same body and phase
        assert len(group) == 4 and {(t.level, t.sta) for t in group} == {
            (1.0, True),
            (1.0, False),
            (2.0, True),
            (2.0, False),
        }
        for name in drawn:
            assert len({getattr(t, name) for t in group}) == 1, name
    errors = spec.model_errors
    for t in trials:
        assert errors.mass_scale[0] <= t.mass_scale <= errors.mass_scale[1]
        assert math.hypot(*t.com_offset_m[:2]) <= errors.com_offset_max_m and not t.com_offset_m[2]
        assert errors.friction[0] <= t.friction <= errors.friction[1]
        assert 0.0 <= t.orientation_noise_rad <= errors.orientation_noise_max_rad
        assert 2.5 <= t.push_time_s < 3.5 and t.duration_s == pytest.approx(2.5 + 1.0 + 3.0)
        assert t.force_n == pytest.approx((t.level / 0.04, 0.0))
    phases = sorted(t.phase_in_cycle for t in trials if t.level == 1.0 and t.sta)
    assert phases[0] < 0.25 and phases[-1] > 0.75  # spread over the cycle
    nominal = draw_trials(replace(spec, model_errors=NO_MODEL_ERRORS))
    assert all(t.mass_scale == 1.0 and t.friction == 1.0 for t in nominal)
    assert all(not any(t.com_offset_m) and not t.joint_noise_rad for t in nominal)
    left = draw_trials(replace(spec, direction="left"))[0]
    assert left.force_n == pytest.approx((0.0, left.level / 0.04))


def test_pendulum_trials_are_released_to_strike_at_the_drawn_time():
    spec = CampaignSpec(
        trials=3, pendulum=(2.0, 0.6), pendulum_angles_deg=(20.0, 40.0), engine="offline"
    )
    for t in draw_trials(spec):
        mass, length, angle, release = t.pendulum
        assert (mass, length) == (2.0, 0.6) and angle == t.level
        assert release + pendulum_fall_time_s(length, angle) == pytest.approx(t.push_time_s)
    # small angles: a quarter of the period 2 pi sqrt(L/g)
    assert pendulum_fall_time_s(0.6, 0.5) == pytest.approx(
        0.5 * math.pi * math.sqrt(0.6 / 9.81), rel=1e-5
    )
    assert pendulum_fall_time_s(0.6, 60.0) > pendulum_fall_time_s(0.6, 20.0)


def test_bad_campaigns_are_refused():
    for changes in (
        {"robot": "hrp4"},
        {"direction": "up"},
        {"engine": "dcm"},
        {"engine": "lip", "pendulum": (2.0, 0.6), "pendulum_angles_deg": (30.0,)},
        {"trials": 0},
        {"impulses_ns": (-1.0,)},
        {"push_duration_s": 0.0},
        {"pendulum": (2.0, 0.6), "pendulum_angles_deg": ()},
        {"sta_modes": ()},
        {"velocity_fusion_s": -0.01},
        {"velocity_fusion_s": float("nan")},
    ):
        with pytest.raises(ConfigError):
            CampaignSpec(**changes)


def test_graph_parameters_go_to_the_sim_node_only():
    trial = draw_trials(CampaignSpec(trials=1, engine="offline", seed=5))[0]
    params = graph_parameters(trial)
    assert all(key.startswith("nao_sim_node:") for key in params)
    assert params["nao_sim_node:mass_scale"] == trial.mass_scale
    assert params["nao_sim_node:com_offset_m"] == list(trial.com_offset_m)
    assert all(isinstance(v, float) for v in params["nao_sim_node:com_offset_m"])
    assert params["nao_sim_node:seed"] == trial.noise_seed
    # the estimator's velocity fusion, when asked, goes to the estimator node alone
    fused = draw_trials(CampaignSpec(trials=1, engine="offline", velocity_fusion_s=0.05))[0]
    assert fused.velocity_fusion_s == 0.05
    params = graph_parameters(fused)
    assert params.pop("state_estimator_node:velocity_fusion_time_constant_s") == 0.05
    assert all(key.startswith("nao_sim_node:") for key in params)
    assert body_walk_settings(fused, 1.0).velocity_fusion_time_constant_s == 0.05
    assert body_walk_settings(trial, 1.0).velocity_fusion_time_constant_s == 0.0


def test_sta_changes_are_step_durations_from_the_push_on():
    ticks = [
        (2.0, 2.5, 2.49, 1),  # adapted before the push: counted apart
        (2.6, 2.99, 2.99, -1),
        (2.65, 2.99, 2.9, -1),
        (2.7, 2.9, 2.89, -1),  # the candidate follows the adaptation: the same step
        (2.9, 3.39, 3.39, 1),
        (3.0, 3.39, 3.49, 1),
        (3.5, 3.99, 3.99, -1),  # a nominal step after them: unchanged
    ]
    out = sta_changes(ticks, push_time_s=2.55, step_duration_s=0.5)
    assert out["adapted_cycles_before_push"] == 1 and out["adapted_cycles"] == 3
    assert out["first_adapted_s"] == 2.65
    assert [s["duration_s"] for s in out["steps"]] == [pytest.approx(0.4), pytest.approx(0.6)]
    assert out["shortest_change_s"] == pytest.approx(-0.1)
    assert out["longest_change_s"] == pytest.approx(0.1)
    assert sta_changes(ticks[:1], push_time_s=2.55)["steps"] == []


def test_model_error_knobs_change_the_body_as_asked_and_default_to_none():
    constants = nao_body_constants()
    nominal = MujocoBody(nao_urdf_path(), constants)
    same = MujocoBody(nao_urdf_path(), constants, SimOptions(mass_scale=1.0))
    for name in ("body_mass", "body_inertia", "body_ipos"):
        assert np.array_equal(getattr(nominal.model, name), getattr(same.model, name))
    heavy = MujocoBody(nao_urdf_path(), constants, SimOptions(mass_scale=1.05))
    assert heavy.total_mass_kg == pytest.approx(1.05 * nominal.total_mass_kg)
    moved = MujocoBody(nao_urdf_path(), constants, SimOptions(com_offset_m=(0.01, -0.005, 0.0)))
    for body in (nominal, moved):
        body.reset()
    shift = moved.com()[0] - nominal.com()[0]
    np.testing.assert_allclose(shift, [0.01, -0.005, 0.0], atol=1e-9)  # the torso is level
    noisy = MujocoBody(nao_urdf_path(), constants, SimOptions(joint_noise_rad=0.01, seed=1))
    noisy.reset()
    nominal.reset()
    error = noisy.observe().joint_positions_rad - nominal.observe().joint_positions_rad
    assert 0.005 < float(np.std(error)) < 0.02
    for bad in ({"mass_scale": 3.0}, {"com_offset_m": (0.1, 0.0, 0.0)}, {"joint_noise_rad": -1}):
        with pytest.raises(BodyError):
            SimOptions(**bad)


def test_a_small_seeded_campaign_runs_its_trials_in_parallel_and_tabulates_them(tmp_path):
    spec = CampaignSpec(
        trials=2,
        impulses_ns=(0.3,),
        engine="offline",
        workers=2,
        seed=11,
        window_start_s=1.0,
        recovery_s=1.0,
        out_dir=str(tmp_path),
    )
    seen: list[int] = []
    report = run_campaign(spec, progress=False, on_record=lambda r: seen.append(r["wall_s"]))
    records = report["records"]
    assert len(seen) == 4 and [r["trial"]["index"] for r in records] == [0, 1, 2, 3]
    # a small push on a body with its model errors: recovered in both modes
    assert all(r["outcome"] == "recovered" for r in records)
    assert {r["trial"]["sta"] for r in records} == {True, False}
    assert all(r["push"]["phase_in_step"] is not None for r in records)
    assert all(r["sta"]["adapted_cycles"] == 0 for r in records if not r["trial"]["sta"])
    rows = report["rows"]
    assert [(r["sta"], r["trials"], r["recovered"]) for r in rows] == [(False, 2, 2), (True, 2, 2)]
    assert rows[0]["wilson_95"] == pytest.approx(wilson_interval(2, 2), abs=1e-4)
    assert report["withstood"]["front STA on"]["largest"] == 0.3
    table = format_table(rows)
    assert table.count("\n") == 3 and "| front | 0.3 | on | 2/2 | 100% |" in table
    # a trial run again, alone in this process, gives the record the pool gave
    again = offline_trial(Trial(**records[1]["trial"]))
    for key in ("outcome", "push", "sta", "walked_s", "controller_stop_s", "fall_s"):
        assert again[key] == records[1][key], key
    paths = write_outputs(report, tmp_path, tmp_path / "out.json")
    assert json.loads((tmp_path / "out.json").read_text())["rows"] == json.loads(json.dumps(rows))
    assert (tmp_path / "campaign.png").stat().st_size > 0 and "table" in paths
    assert merge_reports([tmp_path / "campaign.json"]) == json.loads(json.dumps(rows))
    assert campaign_main([str(tmp_path / "campaign.json"), "--png", str(tmp_path / "m.png")]) == 0
    assert (tmp_path / "m.png").stat().st_size > 0


def frontal_trial(sta: bool) -> Trial:
    """The documented frontal push on the nominal body."""
    return Trial(
        index=0,
        draw=0,
        seed=0,
        sta=sta,
        direction="front",
        level=FRONTAL_IMPULSE_NS,
        push_time_s=FRONTAL_TIME_S,
        phase_in_cycle=0.25,
        push_duration_s=FRONTAL_DURATION_S,
        pendulum=None,
        duration_s=5.0,
        mass_scale=1.0,
        com_offset_m=(0.0, 0.0, 0.0),
        friction=1.0,
        gyro_noise_radps=0.0,
        accel_noise_mps2=0.0,
        orientation_noise_rad=0.0,
        joint_noise_rad=0.0,
        noise_seed=0,
    )


def test_the_lip_engine_runs_the_trials_on_the_controllers_model():
    """Sect. VII's separation where the model is exact: 1.1 N s forward on the NAO LIP.

    The first four draws of seed 0 (doc/campaign.md: over 20 draws 2/20 without STA, 19/20
    with): STA recovers all four, without it three stop; the LIP ignores the body's draws.
    """
    spec = CampaignSpec(engine="lip", impulses_ns=(1.1,), trials=4, workers=1)
    report = run_campaign(spec)
    records = report["records"]
    assert {r["engine"] for r in records} == {"lip"}
    with_sta = [r for r in records if r["trial"]["sta"]]
    without = [r for r in records if not r["trial"]["sta"]]
    assert [r["outcome"] for r in with_sta] == ["recovered"] * 4
    assert sorted(r["outcome"] for r in without) == ["controller_stop"] * 3 + ["recovered"]
    for r in without:
        if r["outcome"] == "controller_stop":
            assert "x: infeasible" in r["controller_stop_reason"]
            assert r["controller_stop_s"] > r["push"]["time_s"]
    assert all(r["sta"]["steps"] for r in with_sta)  # every recovery re-timed a step
    # a trial gives the pool's record alone, whatever the body's draws say
    first = next(r for r in records if r["trial"]["index"] == 0)
    trial = next(t for t in draw_trials(spec) if t.index == 0)
    alone = lip_trial(replace(trial, mass_scale=1.05, friction=0.6, joint_noise_rad=0.001))
    for key in ("outcome", "controller_stop_s", "push", "sta"):
        assert alone[key] == first[key], key


def _phases(records):
    """{draw: {sta: phase_in_step}} of a campaign's records."""
    out: dict[int, dict[bool, float]] = {}
    for r in records:
        out.setdefault(r["trial"]["draw"], {})[r["trial"]["sta"]] = r["push"]["phase_in_step"]
    return out


def test_phase_paired_trials_meet_the_same_phase_of_their_own_gait():
    """STA's gait drifts before any push; paired trials push at the drawn phase of each gait."""
    spec = CampaignSpec(engine="lip", impulses_ns=(0.3,), trials=4, workers=1)
    drifted = _phases(run_campaign(spec)["records"])
    paired_report = run_campaign(replace(spec, phase_paired=True))
    paired = _phases(paired_report["records"])
    assert max(abs(p[True] - p[False]) for p in drifted.values()) > 0.1
    assert max(abs(p[True] - p[False]) for p in paired.values()) < 0.07
    for r in paired_report["records"]:
        trial = r["trial"]
        assert trial["phase_paired"]
        assert trial["window_start_s"] <= trial["push_time_s"] < trial["window_start_s"] + 1.2
        assert r["outcome"] == "recovered"  # a small push: the machinery, not the outcome
    with pytest.raises(ConfigError):
        CampaignSpec(phase_paired=True, pendulum=(2.0, 0.6), pendulum_angles_deg=(30.0,))
    # on the body (the probe is the offline loop, whose records the graph's equal)
    body = replace(
        spec, engine="offline", trials=1, phase_paired=True, window_start_s=1.0, recovery_s=0.5
    )
    on_body = _phases(run_campaign(body)["records"])[0]
    assert abs(on_body[True] - on_body[False]) < 0.07, on_body


def test_a_frontal_push_fells_the_body_without_sta_and_is_recovered_with_it():
    without = offline_trial(frontal_trial(sta=False))
    assert without["outcome"] == "controller_stop"
    assert "infeasible" in without["controller_stop_reason"]
    assert FRONTAL_TIME_S < without["controller_stop_s"] < FRONTAL_TIME_S + 1.0
    with_sta = offline_trial(frontal_trial(sta=True))
    assert with_sta["outcome"] == "recovered" and with_sta["walked_s"] == pytest.approx(5.0)
    assert with_sta["sta"]["adapted_cycles"] > 0  # STA re-timed steps after the push


def test_the_campaign_command_line(tmp_path):
    for argv in (
        ["campaign", "--robot", "hrp4"],
        ["campaign", "--impulse", "-1"],
        ["campaign", "--impulse", "1", "--pendulum", "2", "0.6", "30"],
        ["campaign", "--pendulum", "2", "0.6"],
        ["campaign", "--trials", "0"],
        ["campaign", "--direction", "up"],
        ["campaign", "--workers", "0"],
        ["campaign", "--velocity-fusion", "-1"],
    ):
        assert main(argv) == 2, argv
    out = tmp_path / "run"
    argv = ["campaign", "--engine", "offline", "--trials", "1", "--impulse", "0.2"]
    argv += [
        "--sta",
        "on",
        "--workers",
        "1",
        "--out",
        str(out),
        "--json",
        str(tmp_path / "c.json"),
        "--velocity-fusion",
        "0.05",
    ]
    assert main(argv) == 0
    report = json.loads((tmp_path / "c.json").read_text())
    assert len(report["records"]) == 1 and report["records"][0]["trial"]["sta"] is True
    assert report["spec"]["velocity_fusion_s"] == 0.05
    assert report["records"][0]["trial"]["velocity_fusion_s"] == 0.05
    assert (out / "table.md").read_text().startswith("| direction |")
    assert summarize(report["records"]) == report["rows"]
    assert largest_withstood(report["rows"]) == report["withstood"]

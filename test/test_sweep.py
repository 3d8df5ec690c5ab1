"""Push sweeps: what counts as withstood."""

from __future__ import annotations

from dataclasses import replace

import pytest

from ismpc_ros.core.errors import ConfigError
from ismpc_ros.sweep import RESOLUTION_N, SEARCH_LIMIT_N, SweepSpec, recovered, sweep, withstands

SPEC = SweepSpec("hrp4", "ismpc-sta", "x")


def search(judge, scan=None):
    return sweep(SPEC, progress=False, scan_step_n=scan, judge=judge)


def check_edges(result, judge):
    """Each side's bound is withstood, and a force 1 N farther out was seen failing."""
    runs = {r["force_n"]: r["withstood"] for r in result["runs"]}
    assert all(judge(f) == ok for f, ok in runs.items())
    for bound, sign in zip(result["interval_n"], (-1, 1)):
        assert bound == 0.0 or runs[bound] is True
        if abs(bound) < SEARCH_LIMIT_N:
            beyond = [f for f, ok in runs.items()
                      if not ok and 0.0 < sign * f - abs(bound) <= RESOLUTION_N + 1e-9]
            assert beyond, (bound, sorted(runs))


def test_bisection_finds_the_edges_of_an_interval_to_1_n():
    def judge(f):
        return -123.4 <= f <= 287.6

    for scan in (None, 10.0):
        result = search(judge, scan)
        lo, hi = result["interval_n"]
        assert -123.4 <= lo <= -123.4 + RESOLUTION_N
        assert 287.6 - RESOLUTION_N <= hi <= 287.6
        check_edges(result, judge)


def test_the_scan_stops_at_the_first_failure_where_bisection_may_not():
    # withstood up to 200 N, then again in [480, 600] N (a hole, as STA's landings between
    # ticks make): bisection from [0, 1000] lands in the far piece, the scan does not
    def judge(f):
        return abs(f) <= 200.0 or 480.0 <= f <= 600.0

    bisected = search(judge)
    assert 599.0 <= bisected["interval_n"][1] <= 600.0
    scanned = search(judge, 25.0)
    assert 199.0 <= scanned["interval_n"][1] <= 200.0
    assert -200.0 <= scanned["interval_n"][0] <= -199.0
    check_edges(scanned, judge)
    assert scanned["scan_step_n"] == 25.0


def test_a_hole_narrower_than_the_scan_step_can_go_unseen():
    # the documented limit of --scan: 202 and 203 N fail, but the 5 N grid steps over them
    def judge(f):
        return abs(f) <= 201.0 or 204.0 <= abs(f) <= 240.0

    assert search(judge, 5.0)["interval_n"][1] == pytest.approx(240.0, abs=RESOLUTION_N)
    assert search(judge, 1.0)["interval_n"][1] == pytest.approx(201.0, abs=RESOLUTION_N)


def test_a_controller_that_withstands_everything_reaches_the_search_limit():
    for scan in (None, 250.0):
        result = search(lambda f: True, scan)
        assert result["interval_n"] == [-SEARCH_LIMIT_N, SEARCH_LIMIT_N]


def test_a_scan_step_outside_the_resolution_and_limit_is_refused():
    with pytest.raises(ConfigError, match="'scan'"):
        search(lambda f: True, 0.5)


def walk(velocity, seconds=3.0, delta=0.01):
    return [{"t": k * delta, "com": [velocity[0] * k * delta, velocity[1] * k * delta]}
            for k in range(int(seconds / delta) + 1)]


def test_recovered_when_the_last_second_walks_at_the_commanded_velocity():
    assert recovered(walk((0.1, 0.0)), (0.1, 0.0))
    assert recovered(walk((0.14, 0.04)), (0.1, 0.0))
    assert not recovered(walk((0.1, 0.3)), (0.1, 0.0))  # sidestepping away
    assert not recovered(walk((0.0, 0.0)), (0.1, 0.0))  # stopped


@pytest.mark.slow
def test_the_vb_push_defeats_the_dcm_method_pushed_at_the_start_of_its_single_support():
    spec = SweepSpec("hrp4", "dcm-sta", "y", push_time_s=3.2, footprint_m=0.01)
    assert not withstands(spec, 226.2)  # as the paper reports
    assert withstands(spec, 150.0)
    # pushed 0.2 s into its step (the other timeline), it sidesteps forever at the
    # capturability edge: no failure, but no recovery either
    late = SweepSpec("hrp4", "dcm-sta", "y", push_time_s=3.4, footprint_m=0.01)
    strict = SweepSpec("hrp4", "dcm-sta", "y", push_time_s=3.4, footprint_m=0.01,
                       require_recovery=True)
    assert withstands(late, 226.2) and not withstands(strict, 226.2)


@pytest.mark.slow
def test_the_lateral_limits_with_sta_are_set_by_the_zmp_transfer_speed():
    """The support-to-swing pushes the paper withstands and we do not, withstood at 2.5 m/s.

    STA puts the foot down early; the ZMP then has to cross up to 0.28 m, and the double
    support eps_t of QP-STA (and the next-step rule) shortens that double support only as far
    as a ZMP moving at v_z_max allows. With
    the paper's 1.5 m/s, the Sect. V-B push (0, 226.2) N and a (0, -230) N push in Sect. V-A
    win; with 2.5 m/s both are withstood, and nothing else changed.
    """
    fast = (("zmp_velocity_max_mps", 2.5),)
    cases = (SweepSpec("hrp4", "ismpc-sta", "y", push_time_s=3.2, footprint_m=0.01),
             SweepSpec("hrp4", "ismpc-sta", "y", push_time_s=2.7))
    for spec, force in zip(cases, (226.2, -230.0)):
        assert not withstands(spec, force)
        assert withstands(replace(spec, overrides=fast), force)

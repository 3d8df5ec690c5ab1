"""Push sweeps: what counts as withstood."""

from __future__ import annotations

import pytest

from ismpc_ros.sweep import SweepSpec, recovered, withstands


def walk(velocity, seconds=3.0, delta=0.01):
    return [{"t": k * delta, "com": [velocity[0] * k * delta, velocity[1] * k * delta]}
            for k in range(int(seconds / delta) + 1)]


def test_recovered_when_the_last_second_walks_at_the_commanded_velocity():
    assert recovered(walk((0.1, 0.0)), (0.1, 0.0))
    assert recovered(walk((0.14, 0.04)), (0.1, 0.0))
    assert not recovered(walk((0.1, 0.3)), (0.1, 0.0))  # sidestepping away
    assert not recovered(walk((0.0, 0.0)), (0.1, 0.0))  # stopped


@pytest.mark.slow
def test_the_dcm_sidestep_after_the_vb_push_is_not_a_recovery():
    spec = SweepSpec("hrp4", "dcm-sta", "y", push_time_s=3.2, footprint_m=0.01)
    assert withstands(spec, 226.2)  # it does not fail...
    strict = SweepSpec("hrp4", "dcm-sta", "y", push_time_s=3.2, footprint_m=0.01,
                       require_recovery=True)
    assert not withstands(strict, 226.2)  # ...but it does not come back either

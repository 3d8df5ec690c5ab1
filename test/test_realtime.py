"""Real-time scheduling of the real-time path's processes (nodes/realtime.py)."""

from __future__ import annotations

import os
import resource
import subprocess
import sys

import pytest

from ismpc_ros.nodes.realtime import (
    MAX_PRIORITY,
    realtime_priority_of,
    set_realtime_priority,
)

needs_linux = pytest.mark.skipif(
    not hasattr(os, "sched_setscheduler"), reason="SCHED_FIFO is Linux's"
)


def test_zero_leaves_the_scheduling_alone_and_bad_priorities_are_refused():
    before = os.sched_getscheduler(0) if hasattr(os, "sched_getscheduler") else None
    assert set_realtime_priority(0) is None
    if before is not None:
        assert os.sched_getscheduler(0) == before
    for bad in (-1, MAX_PRIORITY + 1, 1.5, "50"):
        with pytest.raises(ValueError, match="realtime priority"):
            set_realtime_priority(bad)  # type: ignore[arg-type]


def _may_use_fifo() -> bool:
    soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
    return os.geteuid() == 0 or soft == resource.RLIM_INFINITY or soft >= 10


@needs_linux
def test_every_thread_of_a_process_goes_fifo_or_the_refusal_says_why():
    # a child with threads of its own: all of them change, or none and the reason is given
    code = "import threading, time\n" + (
        "threads = [threading.Thread(target=time.sleep, args=(30,), daemon=True) "
        "for _ in range(3)]\n[t.start() for t in threads]\nprint('up', flush=True)\n"
        "time.sleep(30)\n"
    )
    child = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=os.environ
    )
    try:
        assert child.stdout.readline().strip() == "up"
        refused = set_realtime_priority(10, child.pid)
        tasks = [int(t) for t in os.listdir(f"/proc/{child.pid}/task")]
        assert len(tasks) >= 4
        if _may_use_fifo():
            assert refused is None
            assert all(os.sched_getscheduler(t) == os.SCHED_FIFO for t in tasks)
            assert all(os.sched_getparam(t).sched_priority == 10 for t in tasks)
            assert realtime_priority_of(child.pid) == 10
        else:
            assert refused is not None and "not permitted" in refused
            assert realtime_priority_of(child.pid) == 0
    finally:
        child.kill()
        child.wait()


@needs_linux
def test_a_process_that_is_gone_is_said_not_raised():
    child = subprocess.Popen([sys.executable, "-c", "pass"], env=os.environ)
    child.wait()
    refused = set_realtime_priority(10, child.pid)
    assert refused is not None and "cannot list the threads" in refused

"""Real-time scheduling for the processes on a robot's real-time path.

On a robot PC the path from the sensors to the joints (the state estimator's cycle, the bridge's
answer to each joint_states packet) must not wait behind other work; the IS-MPC chain's own
lateness is covered by the reference's preview (core/reference_preview.py). Measured on two
loaded cores (doc/robot_clock.md): at normal priority a few percent of the bridge's commands
miss their 12 ms packet, and a NAO body whose commands come that irregularly falls within
seconds (research/latency_study.py reproduces it offline: 5% of the commands one packet late
make IS-MPC infeasible at 2.9 s, while a regular delay of up to three packets walks).

``set_realtime_priority`` puts every thread of a process under SCHED_FIFO, as ros2_control's
controller manager and most robot drivers run their loops; Linux's real-time throttling
(sched_rt_runtime_us) keeps 5% of each second for the rest of the machine. It needs
CAP_SYS_NICE or an rtprio limit (``ulimit -r``, /etc/security/limits.conf); without, it says why
and the process runs on at its normal priority. No ROS.
"""

from __future__ import annotations

import os

#: the highest SCHED_FIFO priority accepted (the kernel's range is 1-99; leave the top to it)
MAX_PRIORITY = 90


def set_realtime_priority(priority: int, pid: int = 0) -> str | None:
    """SCHED_FIFO at `priority` for every thread of process `pid` (0: this process).

    Threads created afterwards inherit it from their creator. 0 leaves the scheduling alone.

    Returns:
        None when done (or when priority is 0), else why not, in a phrase.

    Raises:
        ValueError: a priority outside [0, MAX_PRIORITY].

    """
    if not isinstance(priority, int) or not 0 <= priority <= MAX_PRIORITY:
        raise ValueError(
            f"realtime priority {priority!r} must be an integer in [0, {MAX_PRIORITY}]"
        )
    if priority == 0:
        return None
    if not hasattr(os, "sched_setscheduler"):
        return "SCHED_FIFO is not available on this platform"
    pid = pid or os.getpid()
    try:
        tasks = [int(tid) for tid in os.listdir(f"/proc/{pid}/task")]
    except OSError as exc:
        return f"cannot list the threads of process {pid} ({exc.strerror})"
    param = os.sched_param(priority)
    for tid in tasks:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
        except ProcessLookupError:
            continue  # the thread has ended
        except PermissionError:
            return (
                "not permitted (needs CAP_SYS_NICE or an rtprio limit, e.g. `ulimit -r "
                f"{priority}`)"
            )
        except OSError as exc:
            return f"refused ({exc.strerror})"
    return None


def realtime_priority_of(pid: int = 0) -> int:
    """The SCHED_FIFO priority of a process's main thread (0: not real-time)."""
    pid = pid or os.getpid()
    if os.sched_getscheduler(pid) != os.SCHED_FIFO:
        return 0
    return os.sched_getparam(pid).sched_priority

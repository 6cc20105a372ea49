"""The scheduling priority of the wall-clock processes (``--realtime``).

On the wall clock the motion capture goes world -> zenoh -> bridge -> vehicle within
the fusion horizon (0.15 s), and the vehicle's loop keeps 100 Hz. On a busy machine at
the default priority they wait their turn behind every CPU-bound process: beside the
test suite's other stacks on 2 cores the samples came 0.15-0.2 s late, the drone held
on its prediction without any stall, and the vehicle's loop stalled 0.5 s (measured).
As PX4 on Linux asks for real-time scheduling for its tasks, these processes ask for a
higher priority (nice REALTIME_NICE) before they start a thread; without the right to
(CAP_SYS_NICE, or RLIMIT_NICE in /etc/security/limits.conf) they run on at theirs and
say so. The lockstep needs none: vehicle time waits for its slowest process.
"""
from __future__ import annotations

import os

REALTIME_NICE = -10


def raise_for_wall_clock(nice: int = REALTIME_NICE) -> str:
    """Raise this process's priority to ``nice`` if it is lower and we may, for each of
    its threads; call it before its sockets and zenoh start (new threads take their
    creator's). Returns a line for the log."""
    try:
        now = os.getpriority(os.PRIO_PROCESS, 0)
    except (AttributeError, OSError):
        return "priority: unchanged (not supported on this system)"
    if now <= nice:
        return f"priority: nice {now} (wall clock)"
    try:
        # every thread there is (Linux keeps nice per thread; one started by an import,
        # a runtime's worker, would stay at ours and the threads it starts with it)
        for tid in _threads():
            os.setpriority(os.PRIO_PROCESS, tid, nice)
    except OSError:
        return (f"priority: nice {now}; nice {nice} for the wall clock needs CAP_SYS_NICE "
                "or RLIMIT_NICE (on a busy machine motion capture may come late)")
    return f"priority: nice {nice} (wall clock)"


def _threads() -> list[int]:
    """This process's thread ids (Linux: /proc/self/task), or [0] (the caller)."""
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]

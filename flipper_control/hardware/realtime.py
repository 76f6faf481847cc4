"""SCHED_FIFO for every thread of this process (the DDS threads, the executor, the I/O).

Threads created afterwards inherit the policy from their creator. Linux only; it needs
root or CAP_SYS_NICE (or an rtprio limit in /etc/security/limits.conf).
"""

import os
from pathlib import Path
import resource

CAP_SYS_NICE = 23   # bit of the capability sets in /proc/<pid>/status (linux/capability.h)


def make_process_realtime(priority: int) -> str | None:
    """Apply SCHED_FIFO at priority to all threads; return None or why it failed."""
    try:
        for task in Path('/proc/self/task').iterdir():
            os.sched_setscheduler(int(task.name), os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as error:
        return f'{type(error).__name__}: {error.strerror or error}'
    return None


def normal_scheduling() -> None:
    """Put the calling thread back on SCHED_OTHER (work that must not preempt at RT)."""
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def realtime_refusal(priority: int) -> str | None:
    """Say why SCHED_FIFO at priority would be refused to this process, or None.

    Asked before a run (flipper_doctor) without changing this process's own scheduling.
    """
    status = Path('/proc/self/status').read_text()
    effective = int(next(line.split()[1] for line in status.splitlines()
                         if line.startswith('CapEff:')), 16)
    limit = resource.getrlimit(resource.RLIMIT_RTPRIO)[0]
    if effective >> CAP_SYS_NICE & 1 or limit == resource.RLIM_INFINITY or limit >= priority:
        return None
    return f'no CAP_SYS_NICE and an rtprio limit of {limit}'

"""Real-time scheduling (Linux ``SCHED_FIFO``) of a thread or of a whole process, where the
system allows it.

In Python a thread on ``SCHED_FIFO`` still needs the interpreter lock to run. When a thread
at normal priority holds that lock and a busy process preempts it, the real-time thread
waits for it, whatever its priority: beside busy processes, a 100 Hz loop on FIFO alone
gets the lock back milliseconds after its wake-up (``bench/bench_loop_timing.py`` measures
it). :func:`raise_process_priority` puts every other thread of
the process on a lower FIFO priority, so no holder of the lock is preempted by a normal
process; threads made afterwards inherit it.
"""

from __future__ import annotations

import logging
import os


def check_priority(priority: int) -> int:
    """``priority`` if it is an integer 0..99 (0: normal scheduling), else ValueError."""
    if isinstance(priority, bool) or not (isinstance(priority, int) and 0 <= priority <= 99):
        raise ValueError(f"thread priority must be an integer 0..99, got {priority!r}")
    return priority


def _refused(what: str, priority: int, err: BaseException, log: logging.Logger) -> None:
    log.warning(
        "%s: real-time priority %d refused (%s); it runs at normal priority (allow it:"
        " an rtprio limit, e.g. in /etc/security/limits.d, or set the node's"
        " thread_priority and process_priority to 0 to ask for none)",
        what,
        priority,
        err,
    )


def raise_thread_priority(priority: int, what: str, log: logging.Logger) -> bool:
    """Put the calling thread on ``SCHED_FIFO`` at ``priority`` (1-99; 0 does nothing).

    Returns whether it runs at that priority now. Where the system refuses (no ``rtprio``
    allowance, or not Linux) the thread keeps its scheduling and ``log`` is told once, with
    the way to allow it."""
    if check_priority(priority) == 0:
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as err:
        _refused(what, priority, err, log)
        return False
    return True


def _thread_ids() -> list[int]:
    try:
        return sorted(int(t) for t in os.listdir("/proc/self/task"))
    except OSError:  # not Linux: the calling thread only
        return [0]


def raise_process_priority(priority: int, what: str, log: logging.Logger) -> int:
    """Put every thread of this process on normal scheduling onto ``SCHED_FIFO`` at
    ``priority`` (1-99; 0 does nothing); threads already real-time keep their priority.

    Threads made afterwards by any of them inherit the priority (Linux's default), the
    interpreter's, rclpy's and the middleware's alike. Returns how many threads were moved;
    where the system refuses, none is and ``log`` is told once, with the way to allow it.
    """
    if check_priority(priority) == 0:
        return 0
    moved = 0
    for tid in _thread_ids():
        try:
            if os.sched_getscheduler(tid) in (os.SCHED_FIFO, os.SCHED_RR):
                continue
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        except ProcessLookupError:  # the thread ended meanwhile
            continue
        except (OSError, AttributeError) as err:
            _refused(what, priority, err, log)
            return moved
        moved += 1
    return moved

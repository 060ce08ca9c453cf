"""Real-time scheduling of a thread (Linux ``SCHED_FIFO``), where the system allows it."""

from __future__ import annotations

import logging
import os


def check_priority(priority: int) -> int:
    """``priority`` if it is an integer 0..99 (0: normal scheduling), else ValueError."""
    if isinstance(priority, bool) or not (isinstance(priority, int) and 0 <= priority <= 99):
        raise ValueError(f"thread priority must be an integer 0..99, got {priority!r}")
    return priority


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
        log.warning(
            "%s: real-time priority %d refused (%s); it runs at normal priority (allow it:"
            " an rtprio limit, e.g. in /etc/security/limits.d, or set the node's"
            " thread_priority to 0 to ask for none)",
            what,
            priority,
            err,
        )
        return False
    return True

"""Whether this system grants real-time scheduling, for the tests of the priorities."""

from __future__ import annotations

import os
import threading


def fifo_allowed() -> bool:
    """Whether this system lets a thread of this process take SCHED_FIFO (probed on a
    thread of its own, which is then discarded)."""
    out: list[bool] = []

    def probe() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
            out.append(True)
        except (OSError, AttributeError):
            out.append(False)

    t = threading.Thread(target=probe)
    t.start()
    t.join()
    return out[0]

"""The simulated clock: simulated time that the rig advances and everyone else reads."""

from __future__ import annotations

import math
import threading
import time


class SimClock:
    """Thread-safe simulated time in seconds, advanced only by its owner (the rig).

    Parameters
    ----------
    start_s : float
        Initial time (s).
    """

    def __init__(self, start_s: float = 0.0) -> None:
        self._now_s = float(start_s)
        self._cond = threading.Condition()
        #: the earliest time a waiter waits for: waiters are woken when it is reached, not
        #: at every step (a 100 Hz loop beside 1 kHz physics would wake ten times a period)
        self._wake_s = math.inf

    def now_s(self) -> float:
        """Current simulated time (s). Reading one float needs no lock; only the owner writes."""
        return self._now_s

    def __call__(self) -> float:
        """:meth:`now_s`: the clock is a driver's time source, as ``time.monotonic`` is."""
        return self._now_s

    def advance(self, dt_s: float) -> float:
        """Advance by ``dt_s`` (s, > 0) and wake the waiters whose time it reaches (with
        any others: they wait again); returns the new time."""
        if not dt_s > 0:
            raise ValueError(f"clock can only advance by a positive step, got {dt_s} s")
        with self._cond:
            now = self._now_s = self._now_s + dt_s
            if now >= self._wake_s:
                self._wake_s = math.inf  # the woken that still wait say when again
                self._cond.notify_all()
            return now

    def wait_until(self, t_s: float, timeout_s: float) -> bool:
        """Block until simulated time reaches ``t_s`` or ``timeout_s`` wall seconds pass.

        Returns
        -------
        bool
            True if the time was reached.
        """
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._now_s < t_s:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                if t_s < self._wake_s:
                    self._wake_s = t_s
                self._cond.wait(remaining)
            return True

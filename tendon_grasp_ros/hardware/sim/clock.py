"""The simulated clock: simulated time that the rig advances and everyone else reads."""

from __future__ import annotations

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

    def now_s(self) -> float:
        """Current simulated time (s). Reading one float needs no lock; only the owner writes."""
        return self._now_s

    def __call__(self) -> float:
        """:meth:`now_s`: the clock is a driver's time source, as ``time.monotonic`` is."""
        return self._now_s

    def advance(self, dt_s: float) -> float:
        """Advance by ``dt_s`` (s, > 0) and wake waiters; returns the new time."""
        if not dt_s > 0:
            raise ValueError(f"clock can only advance by a positive step, got {dt_s} s")
        with self._cond:
            self._now_s += dt_s
            self._cond.notify_all()
            return self._now_s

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
                self._cond.wait(remaining)
            return True

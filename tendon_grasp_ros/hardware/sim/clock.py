"""The simulated clock: simulated time that the rig advances and everyone else reads."""

from __future__ import annotations

import heapq
import itertools
import math
import threading


class SimClock:
    """Thread-safe simulated time in seconds, advanced only by its owner (the rig).

    Parameters
    ----------
    start_s : float
        Initial time (s).
    """

    def __init__(self, start_s: float = 0.0) -> None:
        self._now_s = float(start_s)
        self._lock = threading.Lock()
        #: (time, order, lock held until that time) of each waiter, earliest first: a waiter
        #: is woken alone, when its own time is reached (a 100 Hz loop beside 1 kHz physics is
        #: not woken at every step, nor at another waiter's time)
        self._waiters: list[tuple[float, int, threading.Lock]] = []
        self._order = itertools.count()
        #: the earliest time a waiter waits for (inf: none); read by every step
        self._wake_s = math.inf

    def now_s(self) -> float:
        """Current simulated time (s). Reading one float needs no lock; only the owner writes."""
        return self._now_s

    def __call__(self) -> float:
        """:meth:`now_s`: the clock is a driver's time source, as ``time.monotonic`` is."""
        return self._now_s

    def advance(self, dt_s: float) -> float:
        """Advance by ``dt_s`` (s, > 0) and wake the waiters whose time it reaches; returns
        the new time."""
        if not dt_s > 0:
            raise ValueError(f"clock can only advance by a positive step, got {dt_s} s")
        with self._lock:
            now = self._now_s = self._now_s + dt_s
            if now >= self._wake_s:
                waiters = self._waiters
                while waiters and waiters[0][0] <= now:
                    heapq.heappop(waiters)[2].release()
                self._wake_s = waiters[0][0] if waiters else math.inf
            return now

    def wait_until(self, t_s: float, timeout_s: float) -> bool:
        """Block until simulated time reaches ``t_s`` or ``timeout_s`` wall seconds pass.

        Returns
        -------
        bool
            True if the time was reached.
        """
        with self._lock:
            if self._now_s >= t_s:
                return True
            gate = threading.Lock()
            gate.acquire()
            entry = (t_s, next(self._order), gate)
            heapq.heappush(self._waiters, entry)
            self._wake_s = self._waiters[0][0]
        if gate.acquire(timeout=max(timeout_s, 0.0)):
            return True
        with self._lock:  # timed out: leave the queue, unless the time came meanwhile
            try:
                self._waiters.remove(entry)
            except ValueError:
                return True
            heapq.heapify(self._waiters)
            self._wake_s = self._waiters[0][0] if self._waiters else math.inf
            return self._now_s >= t_s

    def waiting(self) -> int:
        """How many threads wait for a time not reached yet."""
        return len(self._waiters)

"""Throttled messages for standard-library loggers (the drivers and loops; rclpy loggers have
``throttle_duration_sec`` of their own).

A message that can repeat every tick or every frame is logged at most once per period per
key; the next one that is logged says how many were held back meanwhile.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

#: Default period (s) between two messages of one key.
THROTTLE_PERIOD_S = 1.0


class ThrottledLogger:
    """Log through ``logger`` at most once per ``period_s`` per key; thread-safe.

    Parameters
    ----------
    logger : logging.Logger
        Where the messages go.
    period_s : float
        Shortest time (s) between two messages of one key.
    clock : callable
        Wall-clock time source (s).
    """

    def __init__(
        self,
        logger: logging.Logger,
        period_s: float = THROTTLE_PERIOD_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.logger = logger
        self.period_s = period_s
        self.clock = clock
        self._lock = threading.Lock()
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def log(self, level: int, key: str, msg: str, *args: object, exc_info: bool = False) -> bool:
        """Log ``msg % args`` at ``level`` unless ``key`` was logged less than a period ago;
        returns whether it was logged."""
        now = self.clock()
        with self._lock:
            last = self._last.get(key)
            if last is not None and now - last < self.period_s:
                self._held[key] = self._held.get(key, 0) + 1
                return False
            self._last[key] = now
            held = self._held.pop(key, 0)
        if held:
            msg = f"{msg} (and {held} more since the last report)"
        self.logger.log(level, msg, *args, exc_info=exc_info)
        return True

    def warning(self, key: str, msg: str, *args: object) -> bool:
        return self.log(logging.WARNING, key, msg, *args)

    def error(self, key: str, msg: str, *args: object) -> bool:
        return self.log(logging.ERROR, key, msg, *args)

    def exception(self, key: str, msg: str, *args: object) -> bool:
        """:meth:`error` with the traceback of the exception being handled."""
        return self.log(logging.ERROR, key, msg, *args, exc_info=True)

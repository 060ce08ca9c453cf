"""A fixed-rate loop on its own thread, against absolute deadlines, with timing statistics.

Iteration ``k`` is due at :math:`t_0 + k\\,T`. After each callback the next deadline is the
first one still in the future: periods missed while the callback (or the thread) was late
are skipped, not caught up in a burst, and counted as overruns. A stream's loop may instead
skip only the deadlines that passed before it woke (``deadline_from="wake"``, an rclpy
timer's rule): a deadline that passes during the callback is run at once. The callback
receives the measured time and the measured step since its previous call, which is what a dt-aware
controller integrates over. On the wall clock the loop can wake early and poll up to the deadline
(:class:`~tendon_grasp_ros.control.clocks.MonotonicClock` ``spin_margin_s``).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tendon_grasp_ros.common.log_throttle import ThrottledLogger
from tendon_grasp_ros.common.realtime import check_priority, raise_thread_priority
from tendon_grasp_ros.control.clocks import LoopClock, MonotonicClock

#: Periods kept for the percentile statistics.
TIMING_WINDOW = 2000
#: Wall seconds to wait for the loop thread to end on stop().
JOIN_TIMEOUT_S = 2.0
#: What a late iteration's next deadline is counted from (see FixedRateLoop).
DEADLINE_RULES = ("end", "wake")


@dataclass(frozen=True)
class LoopTiming:
    """Timing of a fixed-rate loop: periods (s) over the last window, totals since start.

    ``overruns``: iterations that ended after the next deadline (woke after it, for a loop
    whose deadlines count from the wake); ``missed_periods``: the deadlines skipped because
    of them; ``max_period_error_s``: worst |period - nominal|;
    ``exec_p99_s``: the wall time the callback takes (its 99th percentile), whatever the
    loop's clock (a simulated clock stands still while the callback runs).
    """

    iterations: int
    overruns: int
    missed_periods: int
    period_p50_s: float
    period_p99_s: float
    period_max_s: float
    period_error_p99_s: float
    max_period_error_s: float
    exec_p99_s: float
    errors: int


class TimingStats:
    """Accumulates loop periods and execution times; thread-safe snapshots."""

    def __init__(self, period_s: float, window: int = TIMING_WINDOW) -> None:
        self.period_s = period_s
        self._periods: deque[float] = deque(maxlen=window)
        self._exec: deque[float] = deque(maxlen=window)
        self._lock = threading.Lock()
        self.iterations = 0
        self.overruns = 0
        self.missed_periods = 0
        self.errors = 0
        self._max_error_s = 0.0

    def record(self, period_s: float | None, exec_s: float, missed: int) -> None:
        """Account one iteration (``period_s`` None for the first)."""
        with self._lock:
            self.iterations += 1
            if period_s is not None:
                self._periods.append(period_s)
                self._max_error_s = max(self._max_error_s, abs(period_s - self.period_s))
            self._exec.append(exec_s)
            if missed:
                self.overruns += 1
                self.missed_periods += missed

    def snapshot(self) -> LoopTiming:
        """The statistics now (NaN percentiles before the second iteration)."""
        with self._lock:
            p = np.array(self._periods)
            e = np.array(self._exec)
            counts = (self.iterations, self.overruns, self.missed_periods)
            max_err, errors = self._max_error_s, self.errors
        if p.size == 0:
            p50 = p99 = pmax = err99 = math.nan
        else:
            p50, p99 = np.percentile(p, [50, 99])
            pmax = float(p.max())
            err99 = float(np.percentile(np.abs(p - self.period_s), 99))
        ex99 = float(np.percentile(e, 99)) if e.size else math.nan
        return LoopTiming(*counts, float(p50), float(p99), pmax, err99, max_err, ex99, errors)


class FixedRateLoop:
    """Calls ``callback(now_s, dt_s)`` at ``rate_hz`` on a thread of its own.

    Parameters
    ----------
    callback : callable
        ``callback(now_s, dt_s)``: time of this call and time since the previous call on
        ``clock`` (0.0 on the first call). Exceptions are counted and logged (at most once a
        second); the loop goes on.
    rate_hz : float
        Loop rate (Hz), > 0.
    clock : LoopClock, optional
        Time base; the wall monotonic clock by default, a ``SimLoopClock`` in simulation.
    name : str
        Thread name, used in log messages.
    logger : logging.Logger, optional
        Where callback errors go.
    priority : int
        Real-time priority of the loop thread (Linux ``SCHED_FIFO``, 1-99) as ros2_control
        runs its loop; 0 (the nodes' default) keeps the normal scheduling. In Python the
        thread also needs the interpreter lock, which a preempted thread of normal priority
        can hold: the nodes' ``process_priority`` puts the process's other threads on a
        lower FIFO priority (:func:`~tendon_grasp_ros.common.realtime.raise_process_priority`).
        Beside busy processes the loop on FIFO alone still waits for a lock its process's
        preempted threads hold, and those threads starve; with the rest of the process on a
        lower FIFO priority it keeps its period (``bench/bench_loop_timing.py --busy 2
        --thread-priorities 0 50 50/10`` measures the three settings side by side). Where the
        system refuses the priority (no ``rtprio`` allowance) the loop runs at normal
        priority and says so once; :attr:`realtime` tells which.
    deadline_from : str
        Which deadlines a late iteration skips. ``"end"`` (the controller's): every one
        before the callback ended, so no two steps run back to back. ``"wake"`` (a sensor
        stream's, and an rclpy timer's): only those before the loop woke; one that passed
        during the callback runs at once. On a loaded machine a thread often wakes a
        scheduler tick (4 ms) late, which at 250 Hz is a whole period: counted from the end,
        each such wake skips a sample; counted from the wake, the stream keeps its rate, as
        an rclpy timer does (``bench/bench_jr3_node.py --busy 2`` compares them).
    """

    def __init__(
        self,
        callback: Callable[[float, float], None],
        rate_hz: float,
        clock: LoopClock | None = None,
        name: str = "fixed-rate-loop",
        logger: logging.Logger | None = None,
        priority: int = 0,
        deadline_from: str = "end",
    ) -> None:
        if not rate_hz > 0 or not math.isfinite(rate_hz):
            raise ValueError(f"loop rate must be a finite number > 0 Hz, got {rate_hz}")
        if deadline_from not in DEADLINE_RULES:
            raise ValueError(
                f"deadline_from must be one of {DEADLINE_RULES}, got {deadline_from!r}"
            )
        self._from_wake = deadline_from == "wake"
        self.priority = check_priority(priority)
        #: True while the loop thread runs at its real-time ``priority``.
        self.realtime = False
        self.callback = callback
        self.period_s = 1.0 / rate_hz
        self.clock = clock or MonotonicClock()
        self.name = name
        self.log = logger or logging.getLogger(name)
        self._throttled = ThrottledLogger(self.log)
        self.timing = TimingStats(self.period_s)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        """Start the loop thread (RuntimeError if it already runs)."""
        if self.running:
            raise RuntimeError(f"loop '{self.name}' already runs; stop() it first")
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Ask the loop to end and wait for it (bounded). Idempotent."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(JOIN_TIMEOUT_S)
            if self._thread.is_alive():
                self.log.error("loop '%s' did not stop within %.1f s", self.name, JOIN_TIMEOUT_S)
        self._thread = None

    def _run(self) -> None:
        self.realtime = raise_thread_priority(self.priority, f"loop '{self.name}'", self.log)
        try:
            self._loop()
        finally:
            self.realtime = False

    def _loop(self) -> None:
        clock, period = self.clock, self.period_s
        start = clock.now_s()
        k, last = 0, None
        while not self._stop.is_set():
            if not clock.sleep_until(start + k * period, self._stop):
                break
            now = clock.now_s()
            wall = time.perf_counter()
            try:
                self.callback(now, 0.0 if last is None else now - last)
            except Exception:
                self.timing.errors += 1
                self._throttled.exception("callback", "loop '%s' callback failed", self.name)
            exec_s = time.perf_counter() - wall
            # next deadline: the first one after the callback finished (or after the wake)
            ref = now if self._from_wake else clock.now_s()
            next_k = max(k + 1, math.floor((ref - start) / period) + 1)
            self.timing.record(None if last is None else now - last, exec_s, next_k - k - 1)
            last, k = now, next_k

    def __enter__(self) -> FixedRateLoop:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


class SteppedLoop(FixedRateLoop):
    """The same loop, stepped by its caller (a lockstep simulation) instead of a thread.

    Takes :class:`FixedRateLoop`'s arguments; :meth:`start` and :meth:`stop` do nothing, and
    each :meth:`step` is one iteration at the caller's time, timed as the thread would time
    it, so a node's diagnostics and achieved rate read the same on both.
    """

    _last: float | None = None

    def start(self) -> None:
        """Nothing to start: the caller steps the loop."""

    def stop(self) -> None:
        """Nothing to stop."""

    def step(self, now_s: float) -> None:
        """One iteration at ``now_s`` on the loop's clock (errors propagate to the caller)."""
        last, self._last = self._last, now_s
        dt = 0.0 if last is None else now_s - last
        wall = time.perf_counter()
        self.callback(now_s, dt)
        self.timing.record(None if last is None else dt, time.perf_counter() - wall, 0)

"""Time sources of the fixed-rate loops: the wall monotonic clock or the simulated clock.

A loop clock gives ``now_s()`` on the time base of the drivers (``time.monotonic`` on the
rig, the :class:`~tendon_grasp_ros.hardware.sim.clock.SimClock` in simulation), sleeps until
an absolute time on that base, and knows ``epoch_offset_s``: the constant that turns its
time into seconds since the Unix epoch, for message stamps and ``/clock``. A loop takes the
clock of the driver it serves (:func:`loop_clock_of`), so its ticks and the driver's stamps
share one time base.
"""

from __future__ import annotations

import math
import threading
import time
import weakref
from collections.abc import Callable
from typing import Protocol

from tendon_grasp_ros.hardware.sim.clock import SimClock

#: Longest single wall-clock wait (s) while sleeping on the simulated clock, so that a stop
#: request or a stalled simulation is noticed.
SIM_WAIT_SLICE_S = 0.05
#: Largest accepted spin margin (s) of the wall clock.
MAX_SPIN_MARGIN_S = 0.005


class LoopClock(Protocol):
    """What a fixed-rate loop needs from a time source."""

    epoch_offset_s: float

    def now_s(self) -> float:
        """Current time (s) on the drivers' time base."""

    def sleep_until(self, t_s: float, stop: threading.Event) -> bool:
        """Sleep until ``t_s``; False if ``stop`` was set first."""


class MonotonicClock:
    """``time.monotonic``; sleeps with ``Event.wait`` (woken early by ``stop``).

    Parameters
    ----------
    spin_margin_s : float
        Wake this long before the deadline and poll the clock up to it while holding the
        interpreter, so the wait for the GIL after the sleep falls before the deadline
        (costs that fraction of one core; 0: plain sleep).
    """

    def __init__(self, spin_margin_s: float = 0.0) -> None:
        if not 0.0 <= spin_margin_s <= MAX_SPIN_MARGIN_S:
            raise ValueError(
                f"spin_margin_s must be in [0, {MAX_SPIN_MARGIN_S}] s, got {spin_margin_s}"
            )
        self.spin_margin_s = spin_margin_s
        self.epoch_offset_s = time.time() - time.monotonic()

    def now_s(self) -> float:
        return time.monotonic()

    def sleep_until(self, t_s: float, stop: threading.Event) -> bool:
        wake = t_s - self.spin_margin_s
        remaining = wake - time.monotonic()
        while remaining > 0:
            if stop.wait(remaining):
                return False
            remaining = wake - time.monotonic()
        while time.monotonic() < t_s:  # hold the interpreter: no GIL hand-over now
            pass
        return not stop.is_set()


class SimLoopClock:
    """The simulated clock of a rig; its epoch is the wall time when this was made, in whole
    seconds (so stamps round the same way in every run: a lockstep run is repeatable).

    Parameters
    ----------
    clock : SimClock
        The rig's clock (advanced by the rig, read by everyone).
    """

    def __init__(self, clock: SimClock) -> None:
        self.clock = clock
        self.epoch_offset_s = float(math.floor(time.time() - clock.now_s()))

    def now_s(self) -> float:
        return self.clock.now_s()

    def sleep_until(self, t_s: float, stop: threading.Event) -> bool:
        while not stop.is_set():
            if self.clock.wait_until(t_s, SIM_WAIT_SLICE_S):
                return not stop.is_set()
        return False


_sim_clocks: weakref.WeakKeyDictionary[SimClock, SimLoopClock] = weakref.WeakKeyDictionary()
_sim_lock = threading.Lock()


def sim_loop_clock(clock: SimClock) -> SimLoopClock:
    """The one :class:`SimLoopClock` of ``clock`` (shared, so every node of a simulated rig
    stamps on the same epoch)."""
    with _sim_lock:
        if clock not in _sim_clocks:
            _sim_clocks[clock] = SimLoopClock(clock)
        return _sim_clocks[clock]


def loop_clock_of(time_source: Callable[[], float], spin_margin_s: float = 0.0) -> LoopClock:
    """The loop clock on the time base of a driver, given the driver's own time source (its
    ``clock``: ``time.monotonic`` on the rig, the rig's :class:`SimClock` in simulation).

    ``spin_margin_s`` applies to the wall clock (see :class:`MonotonicClock`); the simulated
    clock is advanced by the rig and needs none. ValueError for any other time source.
    """
    if isinstance(time_source, SimClock):
        return sim_loop_clock(time_source)
    if time_source is time.monotonic:
        return MonotonicClock(spin_margin_s)
    raise ValueError(
        f"no loop clock for the time source {time_source!r}: a driver keeps time with "
        "time.monotonic or a simulated rig's SimClock"
    )

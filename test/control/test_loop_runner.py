"""Fixed-rate loop: absolute deadlines, skipped periods, statistics, clocks."""

from __future__ import annotations

import logging
import threading
import time
import uuid
from dataclasses import replace

import pytest
from realtime_probe import fifo_allowed
from waits import wait_for

from tendon_grasp_ros.control import (
    FixedRateLoop,
    MonotonicClock,
    SimLoopClock,
    SteppedLoop,
    loop_clock_of,
    sim_loop_clock,
)
from tendon_grasp_ros.hardware import load_rig_config, make_motor_array
from tendon_grasp_ros.hardware.sim import SimClock, SimRig, load_sim_config
from tendon_grasp_ros.hardware.sim.demo_fingers import demo_fingers

PERIOD_S = 0.01
WAIT_S = 5.0  # wall bound of every wait
EPS_S = 1e-9
LOG = logging.getLogger("test_loop_runner")


class ManualClock:
    """A clock that jumps to each deadline at once; callbacks advance it to model work."""

    epoch_offset_s = 0.0

    def __init__(self) -> None:
        self.t = 0.0

    def now_s(self) -> float:
        return self.t

    def sleep_until(self, t_s: float, stop: threading.Event) -> bool:
        if stop.is_set():
            return False
        self.t = max(self.t, t_s)
        return True


class LateClock(ManualClock):
    """A ManualClock whose wake for the deadline ``late_at`` comes ``late_s`` after it."""

    def __init__(self, late_at: float, late_s: float) -> None:
        super().__init__()
        self.late_at, self.late_s = late_at, late_s

    def sleep_until(self, t_s: float, stop: threading.Event) -> bool:
        ok = super().sleep_until(t_s, stop)
        if abs(t_s - self.late_at) < 1e-9:
            self.t += self.late_s
        return ok


def run_manual(
    work_s: dict[int, float], calls: int, clock: ManualClock | None = None, **loop_kw
) -> tuple[list[tuple[float, float]], FixedRateLoop]:
    """Run ``calls`` iterations on a ManualClock; call ``i`` takes ``work_s.get(i, 0)``."""
    clock = clock or ManualClock()
    seen: list[tuple[float, float]] = []
    done = threading.Event()

    def callback(now_s: float, dt_s: float) -> None:
        seen.append((now_s, dt_s))
        clock.t += work_s.get(len(seen) - 1, 0.0)
        if len(seen) == calls:
            loop._stop.set()
            done.set()

    loop = FixedRateLoop(callback, 1.0 / PERIOD_S, clock, name="manual", **loop_kw)
    loop.start()
    assert done.wait(WAIT_S)
    loop.stop()
    return seen, loop


def test_calls_land_on_absolute_deadlines() -> None:
    seen, loop = run_manual({}, 20)
    assert [t for t, _ in seen] == pytest.approx([k * PERIOD_S for k in range(20)], abs=EPS_S)
    assert seen[0][1] == 0.0
    assert all(dt == pytest.approx(PERIOD_S) for _, dt in seen[1:])
    timing = loop.timing.snapshot()
    assert timing.overruns == 0 and timing.missed_periods == 0 and timing.iterations == 20


def test_overrun_skips_missed_periods_and_reports_measured_dt() -> None:
    # call 3 (at 30 ms) works 25 ms: deadlines 40 and 50 ms are missed, next call at 60 ms
    seen, loop = run_manual({3: 0.025}, 8)
    times = [t for t, _ in seen]
    assert times == pytest.approx([0.0, 0.01, 0.02, 0.03, 0.06, 0.07, 0.08, 0.09], abs=EPS_S)
    assert seen[4][1] == pytest.approx(0.03)
    timing = loop.timing.snapshot()
    assert (timing.overruns, timing.missed_periods) == (1, 2)
    assert timing.period_max_s == pytest.approx(0.03)
    assert timing.max_period_error_s == pytest.approx(0.02)


def test_a_stream_loop_runs_a_deadline_passed_during_its_callback_at_once() -> None:
    # deadlines from the wake: call 3 (at 30 ms) works 25 ms; the 40 ms deadline passed
    # during it, so it runs when the call ends (55 ms); the 50 ms one had passed before that
    # wake and is skipped; the grid goes on at 60
    seen, loop = run_manual({3: 0.025}, 8, deadline_from="wake")
    times = [t for t, _ in seen]
    assert times == pytest.approx([0.0, 0.01, 0.02, 0.03, 0.055, 0.06, 0.07, 0.08], abs=EPS_S)
    assert seen[4][1] == pytest.approx(0.025) and seen[5][1] == pytest.approx(0.005)
    timing = loop.timing.snapshot()
    assert (timing.overruns, timing.missed_periods) == (1, 1)


@pytest.mark.parametrize("rule", ["end", "wake"])
def test_deadlines_passed_before_a_late_wake_are_skipped_by_either_rule(rule: str) -> None:
    # the wake for the 30 ms deadline comes 15 ms late (45 ms): the 40 ms one is gone
    seen, loop = run_manual({}, 6, LateClock(0.03, 0.015), deadline_from=rule)
    times = [t for t, _ in seen]
    assert times == pytest.approx([0.0, 0.01, 0.02, 0.045, 0.05, 0.06], abs=EPS_S)
    timing = loop.timing.snapshot()
    assert (timing.overruns, timing.missed_periods) == (1, 1)


def test_an_unknown_deadline_rule_is_refused_with_the_choices() -> None:
    with pytest.raises(ValueError, match="deadline_from must be one of"):
        FixedRateLoop(lambda now, dt: None, 100.0, ManualClock(), deadline_from="start")


def test_callback_errors_are_counted_and_the_loop_goes_on() -> None:
    calls = []
    done = threading.Event()

    def callback(now_s: float, dt_s: float) -> None:
        calls.append(now_s)
        if len(calls) == 2:
            raise RuntimeError("boom")
        if len(calls) == 5:
            done.set()

    loop = FixedRateLoop(callback, 1000.0, ManualClock(), name="errors", logger=LOG)
    with loop:
        assert done.wait(WAIT_S)
    assert loop.timing.snapshot().errors == 1
    assert not loop.running


def test_wall_clock_rate_and_statistics() -> None:
    loop = FixedRateLoop(lambda now, dt: None, 100.0, MonotonicClock(), name="wall")
    t0 = time.monotonic()
    with loop:
        deadline = time.monotonic() + WAIT_S
        while loop.timing.iterations < 50 and time.monotonic() < deadline:
            time.sleep(0.01)
    elapsed = time.monotonic() - t0
    timing = loop.timing.snapshot()
    assert timing.iterations >= 50
    # iterations are on the absolute grid: never more than one per period on average
    assert timing.iterations + timing.missed_periods <= elapsed / PERIOD_S + 2
    assert timing.period_p50_s == pytest.approx(PERIOD_S, abs=0.003)


def test_sim_clock_drives_the_loop() -> None:
    sim = SimClock()
    seen: list[float] = []
    loop = FixedRateLoop(lambda now, dt: seen.append(now), 100.0, SimLoopClock(sim), name="sim")
    with loop:
        for _ in range(100):  # 0.1 s of simulated time in 1 ms steps, as the rig does
            sim.advance(0.001)
            deadline = time.monotonic() + WAIT_S
            while (
                seen
                and seen[-1] + PERIOD_S <= sim.now_s() + EPS_S
                and (time.monotonic() < deadline)
            ):
                time.sleep(0.0005)
        assert sim.wait_until(0.1, WAIT_S)
    assert len(seen) >= 10
    # each call happens at the first simulated millisecond at or after its deadline
    assert seen[:10] == pytest.approx([k * PERIOD_S for k in range(10)], abs=1.5e-3)
    assert all(b > a for a, b in zip(seen, seen[1:]))


def test_execution_time_is_wall_time_on_every_clock() -> None:
    """``exec_p99_s`` (the controller's diagnostics) is the callback's wall time, also on a
    simulated clock that stands still while the callback runs, and on a stepped loop."""
    work_s = 0.003
    sim = SimClock()
    loop = FixedRateLoop(lambda now, dt: time.sleep(work_s), 100.0, SimLoopClock(sim))
    with loop:
        for _ in range(50):
            sim.advance(0.001)
            deadline = time.monotonic() + WAIT_S
            while loop.timing.iterations * PERIOD_S <= sim.now_s() - PERIOD_S and (
                time.monotonic() < deadline
            ):
                time.sleep(0.0005)
    threaded = loop.timing.snapshot()
    assert threaded.iterations >= 3
    assert work_s <= threaded.exec_p99_s < 0.5
    stepped = SteppedLoop(lambda now, dt: time.sleep(work_s), 100.0, SimLoopClock(SimClock()))
    for k in range(3):
        stepped.step(k * PERIOD_S)
    assert work_s <= stepped.timing.snapshot().exec_p99_s < 0.5


def test_stop_returns_while_the_sim_clock_is_frozen() -> None:
    loop = FixedRateLoop(lambda now, dt: None, 100.0, SimLoopClock(SimClock()), name="frozen")
    loop.start()
    t0 = time.monotonic()
    loop.stop()
    assert time.monotonic() - t0 < 1.0 and not loop.running


def test_bad_rate_and_double_start() -> None:
    with pytest.raises(ValueError, match="loop rate"):
        FixedRateLoop(lambda now, dt: None, 0.0)
    loop = FixedRateLoop(lambda now, dt: None, 100.0, SimLoopClock(SimClock()))
    with loop, pytest.raises(RuntimeError, match="already runs"):
        loop.start()


def test_a_loop_keeps_the_time_of_the_driver_it_serves() -> None:
    cfg = replace(load_rig_config(), sim_bus_channel=f"test_loop_{uuid.uuid4().hex}")
    wall = loop_clock_of(time.monotonic)
    assert isinstance(wall, MonotonicClock)
    assert abs(wall.epoch_offset_s + time.monotonic() - time.time()) < 1
    with pytest.raises(ValueError, match="time source"):
        loop_clock_of(time.time)  # not a time base a driver stamps with
    with SimRig(load_sim_config(), cfg, demo_fingers(), LOG) as rig:
        array = make_motor_array("sim", cfg, LOG, watchdog=False, receive_thread=False)
        try:
            clock = loop_clock_of(array.clock)
            assert clock is sim_loop_clock(rig.clock)  # one epoch for every node of the rig
            assert loop_clock_of(rig.jr3.clock) is clock
            rig.step(5)
            assert clock.now_s() == pytest.approx(0.005) == array.clock()
        finally:
            array.close()


def _policy_in_loop(loop_priority: int) -> tuple[bool, list[int]]:
    import os

    seen: list[int] = []
    loop = FixedRateLoop(
        lambda now, dt: seen.append(os.sched_getscheduler(0)), 200.0, priority=loop_priority
    )
    with loop:
        assert wait_for(lambda: len(seen) >= 3, 2.0)
        realtime = loop.realtime
    return realtime, seen


def test_a_priority_puts_the_loop_thread_on_fifo_where_the_system_allows_it() -> None:
    import os

    realtime, seen = _policy_in_loop(5)
    allowed = fifo_allowed()
    assert realtime is allowed
    assert set(seen) == {os.SCHED_FIFO if allowed else os.SCHED_OTHER}
    realtime, seen = _policy_in_loop(0)  # none asked: normal scheduling
    assert realtime is False and set(seen) == {os.SCHED_OTHER}
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # the caller's thread is untouched


def test_a_refused_priority_is_warned_once_and_the_loop_runs(monkeypatch, caplog) -> None:
    import os

    def refuse(*args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    calls: list[float] = []
    loop = FixedRateLoop(lambda now, dt: calls.append(now), 200.0, name="prio-test", priority=50)
    with caplog.at_level(logging.WARNING), loop:
        assert wait_for(lambda: len(calls) >= 3, 2.0)
        assert loop.realtime is False
    warned = [r for r in caplog.records if "real-time priority 50 refused" in r.getMessage()]
    assert len(warned) == 1 and "thread_priority" in warned[0].getMessage()


@pytest.mark.parametrize("bad", [-1, 100, 1.5, True])
def test_a_priority_outside_0_to_99_is_refused(bad) -> None:
    with pytest.raises(ValueError, match=r"0\.\.99"):
        FixedRateLoop(lambda now, dt: None, 100.0, priority=bad)

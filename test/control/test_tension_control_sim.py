"""Tension control on the simulated rig: the real MotorArray over the virtual CAN bus, the
controller ticked at 100 Hz of simulated time, the rig stepped by the test."""

from __future__ import annotations

import re
from collections.abc import Iterator

import numpy as np
import pytest
from sim_bench import (
    PERIOD_S,
    PRETENSION_N,
    STALE_S,
    ZERO_A,
    LoopBench,
)

from tendon_grasp_ros.hardware import (
    DriverError,
    DriverFaultError,
)
from tendon_grasp_ros.hardware.motor_array import name_tendons, stale_telemetry

SS_TOL = 0.02  # steady-state error: 2 %
SETTLE_S = 0.5  # settling time (2 % band)


@pytest.fixture(params=[False, True], ids=["no-noise", "default-noise"])
def bench(request: pytest.FixtureRequest) -> Iterator[LoopBench]:
    b = LoopBench(noise=request.param)
    try:
        yield b
    finally:
        b.close()


def settling_time_s(t: np.ndarray, x: np.ndarray, target: np.ndarray) -> float:
    """Time after which every tendon stays inside the 2 % band of ``target``."""
    outside = np.flatnonzero(~np.all(np.abs(x - target) <= SS_TOL * target, axis=1))
    return 0.0 if outside.size == 0 else float(t[min(outside[-1] + 1, len(t) - 1)] - t[0])


def test_holds_setpoints_within_2_percent_and_settles_in_half_a_second(bench: LoopBench) -> None:
    bench.start()
    target = np.linspace(2.0, 10.0, len(bench.names))
    t_step = bench.rig.clock.now_s()
    bench.loop.set_setpoints(dict(zip(bench.names, target)), t_step, bench.session)
    samples = bench.run(0.3)
    true_t = []
    for _ in range(10):  # 0.1 s chunks; re-send set-points as a publisher would
        bench.loop.set_setpoints(
            dict(zip(bench.names, target)), bench.rig.clock.now_s(), bench.session
        )
        for s in bench.run(0.1):
            samples.append(s)
            true_t.append(bench.rig.tensions_n())
    t = np.array([s.now_s for s in samples])
    measured = np.array([s.tension_n for s in samples])
    assert settling_time_s(t, measured, target) < SETTLE_S
    hold = measured[t > t_step + 0.8]
    assert np.all(np.abs(hold.mean(axis=0) - target) <= SS_TOL * target)
    true_hold = np.array(true_t)[-50:]
    assert np.all(np.abs(true_hold.mean(axis=0) - target) <= SS_TOL * target)
    assert all(s.enabled and s.fault is None for s in samples)
    assert np.all(np.array([s.current_a for s in samples]) <= 2.0)


def test_emergency_stop_zeroes_and_latches(bench: LoopBench) -> None:
    bench.start()
    bench.loop.set_setpoints({n: 6.0 for n in bench.names}, bench.rig.clock.now_s(), bench.session)
    bench.run(0.3)
    assert not bench.motors_at_zero()
    bench.loop.emergency_stop()
    after = bench.run(0.2)
    assert bench.motors_at_zero() and bench.rig.firmware.estop
    assert all(np.all(s.current_a == ZERO_A) and not s.enabled for s in after)
    assert "emergency stop" in after[-1].fault
    assert np.all(bench.rig.tensions_n() < 0.05)
    with pytest.raises(DriverFaultError, match="emergency stop"):
        bench.loop.enable()
    assert "emergency stop" in bench.loop.clear_fault()
    assert not bench.run(0.05)[-1].enabled  # cleared, still disabled
    bench.session = bench.loop.enable()
    bench.loop.set_setpoints({n: 3.0 for n in bench.names}, bench.rig.clock.now_s(), bench.session)
    held = bench.run(0.4)[-1]  # within the set-point timeout
    assert np.allclose(held.tension_n, 3.0, rtol=0.05)


@pytest.mark.parametrize("fault", ["silence", "break_tendon"])
def test_channel_faults_zero_every_motor_and_latch(bench: LoopBench, fault: str) -> None:
    bench.start()
    bench.loop.set_setpoints({n: 5.0 for n in bench.names}, bench.rig.clock.now_s(), bench.session)
    bench.run(0.3)
    victim = bench.names[2]
    getattr(bench.rig.faults, fault)(victim)
    silent = [victim] if fault == "silence" else []
    samples = bench.run(0.5, silent=silent)
    tripped = [i for i, s in enumerate(samples) if s.fault is not None]
    assert tripped, "the fault was not detected"
    # stale after 50 ms; a broken tendon after 20 frames (100 ms) of slack under current
    assert tripped[0] * PERIOD_S <= (0.1 if fault == "silence" else 0.2)
    assert victim in samples[-1].fault
    assert bench.motors_at_zero()
    assert all(np.all(s.current_a == ZERO_A) for s in samples[tripped[0] :])
    bench.rig.faults.clear()
    bench.run(0.1)
    assert samples[-1].fault == bench.loop.fault  # latched until cleared
    with pytest.raises(DriverFaultError):
        bench.loop.enable()


def test_bus_off_trips_host_and_the_drivers_stop(bench: LoopBench) -> None:
    bench.start()
    bench.loop.set_setpoints({n: 5.0 for n in bench.names}, bench.rig.clock.now_s(), bench.session)
    bench.run(0.3)
    bench.rig.faults.bus_off()
    samples = bench.run(0.1, quiet=True)
    # no driver acknowledges the host's frames: its controller's error frame trips it (the
    # telemetry timeout is the slower line behind)
    assert samples[-1].fault is not None
    assert re.search("no acknowledgement|older than", samples[-1].fault), samples[-1].fault
    assert np.all(samples[-1].current_a == ZERO_A)
    # bus-off, the drivers no longer hear the zero command: they stop their motors themselves
    assert not bench.rig.firmware.bus_enabled and bench.motors_at_zero()


def test_lost_heartbeat_stops_the_drivers(bench: LoopBench) -> None:
    """The drivers' own watchdog: a host that stops sending heartbeats (hung, unplugged)
    leaves no motor driven after ``heartbeat_timeout_s``."""
    bench.start()
    bench.loop.set_setpoints({n: 5.0 for n in bench.names}, bench.rig.clock.now_s(), bench.session)
    bench.run(0.3)
    assert bench.rig.firmware.driven().all()
    timeout = bench.rig.config.firmware.heartbeat_timeout_s
    bench.rig.run_for(timeout * 0.8)  # no host step: no heartbeat, no command
    assert not bench.rig.firmware.watchdog_tripped
    bench.rig.run_for(timeout * 0.4)
    assert bench.rig.firmware.watchdog_tripped and bench.motors_at_zero()


def test_stale_setpoints_fall_back_to_pretension(bench: LoopBench) -> None:
    bench.start()
    bench.loop.set_setpoints({n: 6.0 for n in bench.names}, bench.rig.clock.now_s(), bench.session)
    before = bench.run(0.4)[-1]
    assert np.allclose(before.setpoint_n, 6.0) and not before.setpoint_stale.any()
    after = bench.run(0.6)[-1]
    assert after.setpoint_stale.all() and np.allclose(after.setpoint_n, PRETENSION_N)
    assert np.allclose(after.tension_n, PRETENSION_N, rtol=0.05)


def test_partial_setpoints_and_floor(bench: LoopBench) -> None:
    bench.start()
    now = bench.rig.clock.now_s()
    bench.loop.set_setpoints({bench.names[0]: 4.0, bench.names[1]: -2.0}, now, bench.session)
    s = bench.run(0.3)[-1]
    assert s.setpoint_n[0] == 4.0 and s.setpoint_n[1] == PRETENSION_N
    assert np.allclose(s.setpoint_n[2:], PRETENSION_N) and s.setpoint_stale[2:].all()
    assert s.tension_n[0] == pytest.approx(4.0, rel=0.05)
    with pytest.raises(ValueError, match="unknown tendon"):
        bench.loop.set_setpoints({"f9_t9": 1.0}, now, bench.session)
    with pytest.raises(ValueError, match="finite"):
        bench.loop.set_setpoints({bench.names[0]: float("nan")}, now, bench.session)


def test_enable_refused_without_telemetry() -> None:
    b = LoopBench(noise=False)
    try:
        with pytest.raises(DriverError) as info:
            b.loop.enable()
        assert str(info.value) == "cannot enable: no fresh telemetry from every tendon (12)"
        s = b.loop.tick(0.0, 0.0)
        assert not s.enabled and np.all(np.isnan(s.tension_n)) and np.all(s.current_a == 0)
    finally:
        b.close()


def test_a_fault_of_every_tendon_is_told_in_one_short_line() -> None:
    """Telemetry lost on every channel: the latched fault (the /diagnostics message, the
    enable refusal) says "every tendon" rather than listing twelve quoted names, so the
    whole line shows where a string is cut at 128 characters (``ros2 topic echo``)."""
    b = LoopBench(noise=False)
    try:
        b.start()
        for name in b.names:
            b.rig.faults.silence(name)
        b.run(0.2, quiet=True)
        assert b.loop.fault == f"telemetry of every tendon (12) older than {STALE_S} s"
        assert len(b.loop.fault) < 128
    finally:
        b.close()


def test_some_tendons_are_named_plainly() -> None:
    names = [f"f{f}_t{t}" for f in (1, 2) for t in range(1, 7)]
    assert name_tendons(names[::-1], names) == "every tendon (12)"
    assert name_tendons(names[:2], names) == "f1_t1, f1_t2"
    assert name_tendons(names[:1], names[:1]) == "f1_t1"  # one tendon of one: its name


def test_a_tendon_silent_before_the_others_is_named_in_a_stale_fault() -> None:
    """Stale telemetry of several tendons: the one that went quiet first (by more than a
    fifth of the limit) is named, one that went quiet with the others is not."""
    names = [f"f{f}_t{t}" for f in (1, 2) for t in range(1, 7)]
    ages = np.full(12, 0.062)
    ages[3] = 0.081
    text = stale_telemetry(names, ages, 0.05)
    assert text == (
        "telemetry of every tendon (12) older than 0.05 s"
        " (oldest f1_t4: 0.081 s, the others 0.062 s)"
    )
    assert len(text) < 128
    ages[3] = 0.065  # within 10 ms of the others: quiet together
    assert stale_telemetry(names, ages, 0.05) == "telemetry of every tendon (12) older than 0.05 s"
    ages[:6] = 0.01  # finger 1 fresh
    ages[7], ages[9] = 0.09, np.inf
    assert stale_telemetry(names, ages, 0.05) == (
        "telemetry of f2_t1, f2_t2, f2_t3, f2_t4, f2_t5, f2_t6 older than 0.05 s"
        " (f2_t4 never heard)"
    )
    assert stale_telemetry(names, np.full(12, 0.05), 0.05) is None  # at the limit: fresh
    assert stale_telemetry(names[:1], [np.inf], 0.05) == "telemetry of f1_t1 older than 0.05 s"

"""The real MotorArray driver against the simulated firmware on a virtual CAN bus."""

from __future__ import annotations

import logging
import threading
import uuid
from collections.abc import Callable, Iterator
from dataclasses import replace

import can
import numpy as np
import pytest
from sim_bench import DriverBench, make_driver_bench
from trial_config import calibrated_cells
from waits import wait_for

from tendon_grasp_ros.hardware import (
    DriverError,
    DriverFaultError,
    DriverIOError,
    DriverTimeoutError,
    load_rig_config,
    make_jr3,
    make_motor_array,
)
from tendon_grasp_ros.hardware.sim import SimRig, load_sim_config
from tendon_grasp_ros.hardware.sim.demo_fingers import demo_fingers

LOG = logging.getLogger("test_motor_array")
CHUNK_S = 0.01  # simulated time between host watchdog checks
WAIT_S = 2.0  # wall-time bound of every wait
CURRENT_LSB_A = 0.001  # DBC resolution of currents
TENSION_LSB_N = 0.002  # DBC resolution of tensions
FAULTY = "f1_t3"  # not the last channel, so later channels prove its frame was handled


@pytest.fixture
def bench() -> Iterator[DriverBench]:
    with make_driver_bench() as b:
        yield b


def enabled_at(b: DriverBench, current_a: float) -> None:
    b.array.enable()
    b.array.set_currents(np.full(12, current_a))
    assert wait_for(
        lambda: np.allclose(b.rig.firmware.setpoint_a, current_a), WAIT_S, poll_s=0.001
    )


def test_commands_arrive_and_telemetry_returns(bench: DriverBench) -> None:
    b = bench
    currents = np.linspace(0.1, 1.2, 12)
    b.array.enable()
    b.array.set_currents(currents)
    assert wait_for(
        lambda: np.allclose(b.rig.firmware.setpoint_a, currents, atol=CURRENT_LSB_A),
        WAIT_S,
        poll_s=0.001,
    )
    assert b.rig.firmware.channel_enable.all()
    b.advance(0.3)
    motor = b.rig.config.motor
    steady_n = motor.torque_constant_nm_per_a * currents / motor.spool_radius_m
    noise_n = 6 * b.rig.config.load_cell.noise_std_n + TENSION_LSB_N
    np.testing.assert_allclose(b.array.tensions_n(), steady_n, atol=noise_n)
    currents_meas = [s.current_a for s in b.array.samples().values()]
    np.testing.assert_allclose(currents_meas, currents, atol=2 * CURRENT_LSB_A)
    stats = b.array.stats()["f2_t6"]
    rate_hz = b.rig.config.firmware.telemetry_rate_hz
    assert stats.received == pytest.approx(0.3 * rate_hz, abs=2) and stats.lost == 0
    assert b.array.fault is None
    assert np.all(b.array.ages_s() <= 1.0 / rate_hz + 1e-9)


def test_commands_by_name_and_bad_input(bench: DriverBench) -> None:
    b = bench
    with pytest.raises(DriverError, match="not enabled"):
        b.array.set_currents(np.zeros(12))
    b.array.enable()
    b.array.set_currents({"f2_t2": 0.7})
    assert wait_for(
        lambda: b.rig.firmware.setpoint_a[7] == pytest.approx(0.7), WAIT_S, poll_s=0.001
    )
    assert np.count_nonzero(b.rig.firmware.setpoint_a) == 1
    with pytest.raises(ValueError, match="beyond the limit"):
        b.array.set_currents(np.full(12, 50.0))
    with pytest.raises(ValueError, match="expected 12 currents"):
        b.array.set_currents([0.1, 0.2])
    with pytest.raises(ValueError, match="unknown tendon"):
        b.array.set_currents({"thumb": 0.1})
    with pytest.raises(ValueError, match="finite"):
        b.array.set_currents(np.full(12, np.nan))


def test_counter_gap_counts_lost_frames(bench: DriverBench) -> None:
    b = bench
    b.advance(0.05)
    b.rig.faults.drop_frames(FAULTY, 3)
    b.advance(0.05, skip=[FAULTY])
    b.advance(0.05)
    stats = b.array.stats()
    assert stats[FAULTY].lost == 3 and stats[FAULTY].max_gap_frames == 3
    assert stats["f1_t1"].lost == 0
    assert b.array.fault is None


def test_out_of_order_frame_is_counted_and_ignored(bench: DriverBench) -> None:
    b = bench
    b.advance(0.05)
    last = b.array.samples()["f1_t1"]
    with can.Bus(interface="virtual", channel=b.rig.bus_channel) as intruder:
        intruder.send(b.rig.protocol.encode_telemetry(0, 9.0, 0.0, {}, last.counter - 2))
        assert wait_for(lambda: b.array.stats()["f1_t1"].out_of_order == 1, WAIT_S, poll_s=0.001)
    latest = b.array.samples()["f1_t1"]
    assert latest.tension_n != 9.0 and latest.counter != (last.counter - 2) % 256


def test_a_telemetry_frame_too_short_to_read_trips_an_enabled_array(bench: DriverBench) -> None:
    """A telemetry frame shorter than its DBC message is never read with its missing bits
    as zeros: counted (and reported) while disabled, a trip while enabled. The receive
    thread survives it."""
    b = bench
    b.advance(0.05)
    short = can.Message(arbitration_id=0x182, data=b"\x01\x02", is_extended_id=False)
    with can.Bus(interface="virtual", channel=b.rig.bus_channel) as intruder:
        intruder.send(short)
        assert wait_for(lambda: b.array.malformed_frames == 1, WAIT_S, poll_s=0.001)
        assert b.array.fault is None
        enabled_at(b, 0.5)
        intruder.send(short)
        assert wait_for(lambda: b.array.fault is not None, WAIT_S, poll_s=0.001)
    assert "channel 2 (f1_t3): malformed frame 0x182" in b.array.fault
    assert "2 data bytes, the DBC defines 6" in b.array.fault
    assert wait_for(b.motors_at_zero, WAIT_S, poll_s=0.001)
    b.advance(0.05)  # the telemetry is still read
    assert b.array.malformed_frames == 2 and np.all(b.array.ages_s() <= CHUNK_S)


def test_the_drivers_ignore_a_command_frame_too_short_to_read(bench: DriverBench) -> None:
    b = bench
    enabled_at(b, 0.5)
    with can.Bus(interface="virtual", channel=b.rig.bus_channel) as intruder:
        intruder.send(can.Message(arbitration_id=0x100, data=b"\xff", is_extended_id=False))
        assert wait_for(lambda: b.rig.firmware.malformed == 1, WAIT_S, poll_s=0.001)
        assert wait_for(lambda: b.array.malformed_frames == 1, WAIT_S, poll_s=0.001)
    assert b.rig.firmware.setpoint_a[0] == pytest.approx(0.5)
    assert b.array.fault is None  # not a frame of a driver
    enabled_at(b, 0.3)  # the drivers still take commands


def test_a_channel_back_from_a_long_silence_is_heard_at_once(bench: DriverBench) -> None:
    """Its counter ran on while it was silent: 0.8 s at 200 Hz is 160 frames, past half the
    8-bit counter's modulus, so the counter alone would call every frame back "out of
    order" for the next 0.64 s. Received after more than the telemetry timeout, the first
    frame back is the channel's present state."""
    b = bench
    b.advance(0.05)
    b.rig.faults.silence(FAULTY)
    b.advance(0.8, skip=[FAULTY])
    b.rig.faults.clear()
    resumed_s = b.rig.clock.now_s()
    b.advance(0.05)
    stats = b.array.stats()[FAULTY]
    assert stats.out_of_order == 0 and stats.resyncs == 1, stats
    assert b.array.samples()[FAULTY].stamp_s > resumed_s
    assert b.array.stats()["f1_t1"].resyncs == 0
    b.array.enable()  # every channel current: the skew check finds none silent
    b.advance(0.1)
    assert b.array.fault is None, b.array.fault


def test_close_commands_zero_and_is_idempotent(bench: DriverBench) -> None:
    b = bench
    enabled_at(b, 0.8)
    b.array.close()
    assert wait_for(b.motors_at_zero, WAIT_S, poll_s=0.001)
    assert not b.rig.firmware.bus_enabled
    b.array.close()
    with pytest.raises(DriverError, match="closed"):
        b.array.enable()


def _drop_many(b: DriverBench) -> None:
    b.rig.faults.drop_frames(FAULTY, 10)


def _silence(b: DriverBench) -> None:
    b.rig.faults.silence(FAULTY)


def _delay(b: DriverBench) -> None:
    b.rig.faults.delay_frames(FAULTY, 0.3)


def _break(b: DriverBench) -> None:
    b.rig.faults.break_tendon(FAULTY)


def _freeze(b: DriverBench) -> None:
    b.rig.faults.freeze_load_cell(FAULTY)
    b.array.set_currents(np.full(12, 1.0))


def _bus_off(b: DriverBench) -> None:
    b.rig.faults.bus_off()


NO_SKEW = {"telemetry_skew_s": 0.0}  # the slower checks behind the skew check


@pytest.mark.parametrize(
    ("inject", "reason", "motor"),
    [
        (_drop_many, "silent or late", {}),
        (_drop_many, "10 consecutive telemetry frames lost", NO_SKEW),
        (_silence, "silent or late", {}),
        (_silence, "stale", NO_SKEW),
        (_delay, "silent or late", {}),
        (_delay, "stale", NO_SKEW),
        (_break, "after it was taut: tendon broken", {}),
        (_break, "for 20 frames after it was taut", {"broken_tendon_sudden_frames": 0}),
        (_freeze, "driver reports LoadCellStale", {}),
        (_bus_off, "no acknowledgement", {}),
    ],
    ids=[
        "dropped-frames",
        "dropped-frames-counter",
        "silent-channel",
        "silent-channel-timeout",
        "delayed-frames",
        "delayed-frames-timeout",
        "broken-tendon",
        "broken-tendon-window",
        "frozen-load-cell",
        "bus-off",
    ],
)
def test_injected_fault_trips_to_zero(
    inject: Callable[[DriverBench], None], reason: str, motor: dict
) -> None:
    with make_driver_bench(**motor) as b:
        _trips_to_zero(b, inject, reason)


def test_on_trip_is_called_once_per_latched_fault_after_the_zero_went_out(
    bench: DriverBench,
) -> None:
    calls = []

    def on_trip(reason: str) -> None:
        calls.append((reason, bench.array.enabled, bench.array.fault))
        raise RuntimeError("a broken callback")  # must not undo or hide the trip

    bench.array.on_trip = on_trip
    enabled_at(bench, 0.5)
    bench.array.trip("first")
    bench.array.trip("second")  # latched already
    assert calls == [("first", False, "first")]
    assert wait_for(bench.motors_at_zero, WAIT_S, poll_s=0.001)
    bench.array.reset_fault()
    bench.array.emergency_stop()
    assert [c[0] for c in calls] == ["first", "emergency stop requested"]


def test_a_frozen_cell_the_drivers_do_not_flag_is_told_by_its_unchanged_reading() -> None:
    """Drivers without the LoadCellStale bit repeat a frozen reading unflagged: the host's
    check trips once the current has moved under it for frozen_load_cell_frames frames."""
    with make_driver_bench(firmware={"flag_stale_load_cell": False}) as b:
        frames = b.array.config.motor.frozen_load_cell_frames
        assert frames > 1
        _trips_to_zero(b, _freeze, "load cell frozen at")
        assert f"for {frames} frames while motor current moved" in b.array.fault


def test_a_flagged_frozen_cell_trips_on_the_first_frame_after_it_froze() -> None:
    with make_driver_bench() as b:
        enabled_at(b, 0.5)
        b.advance(0.3)
        period_s = 1.0 / b.rig.config.firmware.telemetry_rate_hz
        b.rig.faults.freeze_load_cell(FAULTY)  # the reading is still the true one
        b.rig.run_for(period_s)  # one telemetry frame of every channel
        assert wait_for(lambda: b.array.fault is not None, WAIT_S), "no trip"
        assert FAULTY in b.array.fault and "LoadCellStale" in b.array.fault, b.array.fault
        assert wait_for(b.motors_at_zero, WAIT_S, poll_s=0.001)


def _trips_to_zero(b: DriverBench, inject: Callable[[DriverBench], None], reason: str) -> None:
    enabled_at(b, 0.5)
    b.advance(0.3)
    assert b.array.fault is None
    inject(b)
    skip = [FAULTY] if inject is not _bus_off else list(b.array.tendon_names)
    for _ in range(100):
        if b.array.fault:
            break
        b.advance(CHUNK_S, skip=skip)
        if inject is _bus_off:  # let the bus threads carry the host's frame and the error
            wait_for(lambda: b.array.error_frames > 0, 0.05, poll_s=0.001)
    assert b.array.fault is not None and reason in b.array.fault, b.array.fault
    if inject is _bus_off:
        # The drivers no longer hear the host: gone bus-off, they stop their motors.
        b.rig.run_for(0.002)
        assert not b.rig.firmware.bus_enabled
        assert np.all(b.rig.firmware.drive_currents_a() == 0)
        assert b.array.error_frames >= 1  # counted for the controller's diagnostics
    else:
        assert wait_for(b.motors_at_zero, WAIT_S, poll_s=0.001)
    with pytest.raises(DriverFaultError, match="tripped"):
        b.array.set_currents(np.full(12, 0.5))
    with pytest.raises(DriverFaultError):
        b.array.enable()


def test_reset_fault_then_enable_drives_again(bench: DriverBench) -> None:
    b = bench
    enabled_at(b, 0.5)
    b.array.trip("operator test")
    assert wait_for(b.motors_at_zero, WAIT_S, poll_s=0.001)
    b.array.reset_fault()
    enabled_at(b, 0.4)
    assert b.rig.firmware.driven().all()


def test_jr3_saturation_is_flagged_and_trip_zeroes_motors(bench: DriverBench) -> None:
    b = bench
    jr3 = make_jr3("sim", replace(load_rig_config(), sim_bus_channel=b.rig.bus_channel), LOG)
    enabled_at(b, 0.5)
    b.advance(0.05)
    assert not jr3.read().saturated
    b.rig.faults.apply_external_wrench([0.0, 0.0, 500.0, 0.0, 0.0, 0.0])
    b.advance(0.02)
    w = jr3.read()
    assert w.saturated and w.near_saturation
    b.array.trip("JR3 saturated")
    assert wait_for(b.motors_at_zero, WAIT_S, poll_s=0.001)


def test_emergency_stop_latches_drivers_off(bench: DriverBench) -> None:
    b = bench
    enabled_at(b, 0.5)
    b.array.emergency_stop()
    assert wait_for(lambda: b.rig.firmware.estop, WAIT_S, poll_s=0.001)
    assert wait_for(b.motors_at_zero, WAIT_S, poll_s=0.001)
    assert "emergency stop" in b.array.fault


def test_send_error_is_chained_and_latched(
    bench: DriverBench, monkeypatch: pytest.MonkeyPatch
) -> None:
    b = bench
    b.array.enable()

    def broken_send(msg: can.Message, timeout: float | None = None) -> None:
        raise can.CanOperationError("transmit buffer full")

    monkeypatch.setattr(b.array.bus, "send", broken_send)
    with pytest.raises(DriverIOError) as info:
        b.array.set_currents(np.zeros(12))
    assert isinstance(info.value.__cause__, can.CanError)
    assert "CAN send failed" in b.array.fault
    monkeypatch.undo()


def test_watchdog_thread_trips_on_stale_telemetry() -> None:
    """The driver's own watchdog thread (not the receive thread's skew check, which trips
    first when the silenced channel was heard since the enable: a race on a slow machine,
    so it is off here; its case is the "silent-channel" one above)."""
    channel = f"test_ma_{uuid.uuid4().hex}"
    rig_cfg = replace(load_rig_config(), sim_bus_channel=channel)
    rig_cfg = replace(rig_cfg, motor=replace(rig_cfg.motor, **NO_SKEW))
    with (
        SimRig(calibrated_cells(load_sim_config()), rig_cfg, demo_fingers(), LOG) as rig,
        make_motor_array("sim", rig_cfg, LOG) as array,
    ):
        rig.start(real_time_factor=1.0)
        array.wait_for_telemetry(WAIT_S)
        array.enable()
        array.set_currents(np.full(12, 0.3))
        rig.faults.silence("f2_t1")
        assert wait_for(lambda: array.fault is not None, WAIT_S, poll_s=0.001)
        assert "f2_t1" in array.fault and "stale" in array.fault
        assert wait_for(lambda: not rig.firmware.channel_enable.any(), WAIT_S, poll_s=0.001)
        rig.stop()


def test_wait_for_telemetry_times_out_as_timeout_error(bench: DriverBench) -> None:
    with pytest.raises(TimeoutError):
        bench.array.wait_for_telemetry(0.05)
    with pytest.raises(DriverTimeoutError, match="older than"):
        bench.array.tensions_n()


def test_factories_choose_by_name_and_explain_mistakes() -> None:
    cfg = replace(load_rig_config(), sim_bus_channel=f"nothing_{uuid.uuid4().hex}")
    with pytest.raises(ValueError, match="choose one of"):
        make_motor_array("ethercat", cfg, LOG)
    with pytest.raises(ValueError, match="choose one of"):
        make_jr3("usb", cfg, LOG)
    with pytest.raises(DriverError, match="no simulated rig"):
        make_motor_array("sim", cfg, LOG)
    bad_bus = replace(cfg, bus=replace(cfg.bus, interface="socketcan", channel="nosuchcan9"))
    with pytest.raises(DriverIOError):
        make_motor_array("can", bad_bus, LOG)


def test_the_receive_thread_takes_the_given_priority_where_the_system_allows_it() -> None:
    """``receive_priority`` (the controller gives its loop's ``thread_priority``): the thread
    reading the frames is put on SCHED_FIFO on its first frame, as the loop is, where the
    system allows it, so the telemetry the loop reads is not held back by a lower one."""
    import os

    from tendon_grasp_ros.common.realtime import raise_thread_priority

    channel = f"test_ma_{uuid.uuid4().hex}"
    rig_cfg = replace(load_rig_config(), sim_bus_channel=channel)
    rig = SimRig(calibrated_cells(load_sim_config()), rig_cfg, demo_fingers(), LOG)
    array = make_motor_array("sim", rig_cfg, LOG, watchdog=False, receive_priority=7)
    try:
        b = DriverBench(rig, array)
        b.advance(0.05)  # frames arrive: the receive thread has met its first
        # the array's own Notifier thread (the rig's firmware has one on the same bus)
        mine = [t for t in array._notifier._readers if isinstance(t, threading.Thread)]
        assert len(mine) == 1, array._notifier._readers
        allowed: list[bool] = []
        probe = threading.Thread(target=lambda: allowed.append(raise_thread_priority(1, "p", LOG)))
        probe.start()
        probe.join()
        policy = os.sched_getscheduler(mine[0].native_id)
        assert policy == (os.SCHED_FIFO if allowed[0] else os.SCHED_OTHER)
        if allowed[0]:
            assert os.sched_getparam(mine[0].native_id).sched_priority == 7
    finally:
        array.close()
        rig.close()

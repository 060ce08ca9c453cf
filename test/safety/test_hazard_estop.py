"""An e-stop is never lost on the bus: a frame the bus refuses (a full transmit queue) keeps
no channel from its zero command, is sent again at every watchdog step, and until the whole
safe state is out no heartbeat goes out, so the drivers' own heartbeat watchdog stops the
motors even if the host never gets another frame out.

The bus's ``send`` is wrapped (:class:`SendFaults`): it refuses the frames a plan picks, as
python-can's SocketCAN bus refuses a frame when the transmit queue is full, and records the
frames that went out, in order, with whether the array owed any of its safe state then."""

from __future__ import annotations

import logging
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import can
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sim_bench import DriverBench, make_driver_bench
from trial_config import calibrated_cells
from waits import wait_for

from tendon_grasp_ros.hardware import DriverFaultError, DriverIOError, MotorArray, load_rig_config
from tendon_grasp_ros.hardware.protocol import RigProtocol
from tendon_grasp_ros.hardware.sim import SimRig, load_sim_config
from tendon_grasp_ros.hardware.sim.bus import SimBus
from tendon_grasp_ros.hardware.sim.demo_fingers import demo_fingers

LOG = logging.getLogger("test_hazard_estop")
WAIT_S = 2.0  # wall-time bound of every wait
CHUNK_S = 0.01  # simulated time between the driver bench's watchdog checks
DRIVEN_A = 0.5
MIDDLE = "f1_t3"  # not the last channel: the channels after it prove it was skipped over
BUS = "bus_control"  # the plan's key of the BusControl frames (the e-stop, a disable)
HEARTBEAT = "heartbeat"


def frame_key(protocol: RigProtocol, frame: can.Message) -> int | str:
    """What a plan calls ``frame``: its channel for a command, else its kind."""
    decoded = protocol.decode(frame)
    if decoded.kind == "command":
        return decoded.channel
    return BUS if decoded.kind == "bus_control" else HEARTBEAT


@dataclass
class Sent:
    """A frame that went out, decoded, and whether the array owed a safe-state frame as it
    went out (of a heartbeat: whether it was sent while some of the safe state was owed)."""

    key: int | str
    signals: dict[str, float]
    pending: bool


@dataclass
class SendFaults:
    """The send of ``array``'s bus, refusing the frames ``refuse`` picks (called with the
    frame's plan key) and recording the frames that go out."""

    array: MotorArray
    refuse: Callable[[int | str], bool] = lambda key: False
    sent: list[Sent] = field(default_factory=list)
    refused: int = 0
    #: what :meth:`fail_times` has still to refuse, per key
    left: dict[int | str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._send = self.array.bus.send
        self.array.bus.send = self.send  # this bus only (an instance attribute)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        protocol = self.array.protocol
        key = frame_key(protocol, msg)
        if self.refuse(key):
            self.refused += 1
            raise can.CanOperationError("Failed to transmit: No buffer space available")
        self._send(msg, timeout)
        pending = self.array.safe_state_pending
        self.sent.append(Sent(key, protocol.decode(msg).signals, pending))

    def fail_times(self, plan: dict[int | str, int]) -> None:
        """Refuse the frames of each key of ``plan`` that many times, then send them."""
        self.left = left = dict(plan)

        def refuse(key: int | str) -> bool:
            if left.get(key, 0) > 0:
                left[key] -= 1
                return True
            return False

        self.refuse = refuse

    def since(self, n: int) -> list[Sent]:
        return self.sent[n:]


def zero_commands(sent: list[Sent]) -> set[int]:
    """The channels of the zero commands (enable bit cleared) among ``sent``."""
    return {
        s.key
        for s in sent
        if isinstance(s.key, int) and s.signals["CurrentSetpoint"] == 0 and not s.signals["Enable"]
    }


def enabled_at(b: DriverBench, current_a: float) -> None:
    b.array.enable()
    b.array.set_currents(np.full(12, current_a))
    assert wait_for(
        lambda: np.allclose(b.rig.firmware.setpoint_a, current_a), WAIT_S, poll_s=0.001
    )
    assert b.rig.firmware.driven().all()


@pytest.fixture
def bench() -> Iterator[DriverBench]:
    with make_driver_bench() as b:
        yield b


# -- (a) one refused frame ------------------------------------------------------------------
@pytest.mark.parametrize("refused", [BUS, MIDDLE], ids=["estop-frame", "middle-zero"])
def test_a_refused_frame_of_the_estop_keeps_no_channel_from_its_zero(
    bench: DriverBench, refused: str
) -> None:
    """The e-stop frame (or a middle channel's zero command) refused once: emergency_stop
    does not raise, the fault was latched before any frame went out, every other frame went
    out, and the next watchdog step sends the refused one; the heartbeat waits for it."""
    b = bench
    enabled_at(b, DRIVEN_A)
    key = BUS if refused == BUS else b.array.config.channels[refused]
    faults = SendFaults(b.array)
    faults.fail_times({key: 1})
    latched = []  # at each send: was the fault latched already?
    by_plan = faults.refuse
    faults.refuse = lambda k: latched.append(b.array.fault is not None) or by_plan(k)
    b.array.emergency_stop()  # must not raise
    assert faults.refused == 1 and len(latched) == 13 and all(latched)
    assert "emergency stop" in b.array.fault
    assert b.array.safe_state_pending
    others = set(b.array.channels) - {key}
    assert zero_commands(faults.sent) == others  # the later channels were not skipped
    if refused == BUS:
        # every channel at zero already, the e-stop itself owed
        assert wait_for(b.motors_at_zero, WAIT_S, poll_s=0.001)
        assert not b.rig.firmware.estop
    before = len(faults.sent)
    b.array.check()
    after = faults.since(before)
    assert [s.key for s in after][-1] == HEARTBEAT, after
    assert key in {s.key for s in after[:-1]}  # the owed frame first, then the heartbeat
    assert not b.array.safe_state_pending and not after[-1].pending
    assert all(s.signals["EStop"] for s in faults.sent if s.key == BUS)
    assert wait_for(lambda: b.rig.firmware.estop, WAIT_S, poll_s=0.001)
    assert wait_for(b.motors_at_zero, WAIT_S, poll_s=0.001)
    assert "emergency stop" in b.array.fault  # still latched


def test_trip_and_disable_try_every_channel(bench: DriverBench) -> None:
    """A trip with one channel's zero refused sends the others; a disable whose frame is
    refused raises DriverIOError only after trying every channel, and trips."""
    b = bench
    enabled_at(b, DRIVEN_A)
    middle = b.array.config.channels[MIDDLE]
    faults = SendFaults(b.array)
    faults.fail_times({middle: 1})
    b.array.trip("operator test")  # must not raise
    assert zero_commands(faults.sent) == set(b.array.channels) - {middle}
    assert faults.sent[-1].key == BUS and b.array.safe_state_pending
    b.array.check()
    assert not b.array.safe_state_pending
    assert wait_for(b.motors_at_zero, WAIT_S, poll_s=0.001)

    b.array.reset_fault()
    enabled_at(b, DRIVEN_A)
    faults.fail_times({middle: 1})
    before = len(faults.sent)
    with pytest.raises(DriverIOError, match="could not command zero") as info:
        b.array.disable()
    assert isinstance(info.value.__cause__, can.CanError)
    assert zero_commands(faults.since(before)) == set(b.array.channels) - {middle}
    assert "CAN send failed" in b.array.fault and b.array.safe_state_pending
    b.array.check()
    assert not b.array.safe_state_pending
    assert wait_for(b.motors_at_zero, WAIT_S, poll_s=0.001)


def test_a_refused_command_trips_every_channel_to_zero(bench: DriverBench) -> None:
    """A current command the bus refuses mid-way (one channel's frame) raises as before,
    and every channel, those before it included, is commanded zero."""
    b = bench
    enabled_at(b, DRIVEN_A)
    middle = b.array.config.channels[MIDDLE]
    faults = SendFaults(b.array)
    faults.fail_times({middle: 1})
    with pytest.raises(DriverIOError):
        b.array.set_currents(np.full(12, 1.0))
    assert "CAN send failed" in b.array.fault
    assert zero_commands(faults.sent) == set(b.array.channels)
    assert wait_for(b.motors_at_zero, WAIT_S, poll_s=0.001)


def test_the_fault_is_not_cleared_while_the_safe_state_is_unconfirmed(bench: DriverBench) -> None:
    b = bench
    enabled_at(b, DRIVEN_A)
    faults = SendFaults(b.array, refuse=lambda key: True)
    b.array.emergency_stop()
    b.array.reset_fault()  # the bus still refuses: the fault stays
    assert "emergency stop" in b.array.fault
    with pytest.raises(DriverFaultError):
        b.array.enable()
    faults.refuse = lambda key: False
    b.array.reset_fault()  # sends the owed frames first, then clears
    assert b.array.fault is None and not b.array.safe_state_pending
    assert wait_for(lambda: b.rig.firmware.estop, WAIT_S, poll_s=0.001)
    assert wait_for(b.motors_at_zero, WAIT_S, poll_s=0.001)


def test_close_tries_every_channel(bench: DriverBench) -> None:
    b = bench
    enabled_at(b, DRIVEN_A)
    middle = b.array.config.channels[MIDDLE]
    faults = SendFaults(b.array)
    faults.fail_times({middle: 1})
    b.array.close()  # logs, does not raise
    assert zero_commands(faults.sent) == set(b.array.channels) - {middle}
    assert faults.sent[-1].key == BUS  # the bus-wide disable, after the refused frame


# -- (b) every frame refused for a while ----------------------------------------------------
def test_while_no_frame_goes_out_the_drivers_watchdog_stops_the_motors(
    bench: DriverBench,
) -> None:
    """Every send refused from the e-stop on: the motors are still driven (no frame got
    through), no heartbeat goes out, and the drivers' heartbeat watchdog latches every
    channel off within its timeout. Once the bus takes frames again the owed zeros and
    e-stop go out at the next watchdog step and the heartbeat resumes."""
    b = bench
    fw = b.rig.firmware
    enabled_at(b, DRIVEN_A)
    b.advance(0.05)
    b.array.check()  # the last heartbeat, taken by the drivers at t0
    beats = b.array._heartbeat_counter  # every one the array sent
    assert wait_for(lambda: fw.heartbeats_received == beats, WAIT_S, poll_s=0.001)
    faults = SendFaults(b.array, refuse=lambda key: True)
    t0 = b.rig.clock.now_s()
    b.array.emergency_stop()
    assert b.array.safe_state_pending and "emergency stop" in b.array.fault
    assert fw.driven().all()  # the hazard: nothing reached the drivers
    timeout_s = b.rig.config.firmware.heartbeat_timeout_s
    while not fw.watchdog_tripped and b.rig.clock.now_s() - t0 < 2 * timeout_s:
        b.advance(CHUNK_S)
    tripped_after_s = b.rig.clock.now_s() - t0
    assert fw.watchdog_tripped
    assert tripped_after_s <= timeout_s + 2 * CHUNK_S
    assert np.all(fw.drive_currents_a() == 0) and not fw.driven().any()
    assert fw.heartbeats_received == beats and faults.sent == []
    assert faults.refused > round(timeout_s / CHUNK_S)  # sent again at every check
    assert b.array.safe_state_pending

    faults.refuse = lambda key: False
    b.advance(CHUNK_S)
    assert not b.array.safe_state_pending
    keys = [s.key for s in faults.sent]
    assert set(keys[:-2]) == set(b.array.channels) and keys[-2:] == [BUS, HEARTBEAT]
    assert zero_commands(faults.sent) == set(b.array.channels)
    assert wait_for(lambda: fw.heartbeats_received == beats + 1, WAIT_S, poll_s=0.001)
    assert wait_for(b.motors_at_zero, WAIT_S, poll_s=0.001) and fw.estop
    b.advance(3 * CHUNK_S)
    assert wait_for(lambda: fw.heartbeats_received == beats + 4, WAIT_S, poll_s=0.001)
    assert "emergency stop" in b.array.fault


# -- (c) any refusals, as a property --------------------------------------------------------
RIG_CONFIG = load_rig_config()
SIM_CONFIG = calibrated_cells(load_sim_config())
PERIOD_S = RIG_CONFIG.motor.heartbeat_period_s
KEYS = [*RIG_CONFIG.channels.values(), BUS, HEARTBEAT]
MAX_PERIODS = 200


@contextmanager
def lockstep_rig() -> Iterator[tuple[SimRig, MotorArray]]:
    """A rig and its driver without threads: the rig hands the firmware the frames sent
    since its previous step, the driver takes the telemetry when polled."""
    cfg = replace(RIG_CONFIG, sim_bus_channel=f"test_hz_{uuid.uuid4().hex}")
    rig = SimRig(SIM_CONFIG, cfg, demo_fingers(), LOG, receive_thread=False)
    array = MotorArray(
        cfg,
        LOG,
        clock=rig.clock,
        bus=SimBus(channel=rig.bus_channel),
        watchdog=False,
        receive_thread=False,
    )
    try:
        yield rig, array
    finally:
        array.close()
        rig.close()


def period(rig: SimRig, array: MotorArray) -> None:
    """One watchdog period: the physics, the telemetry read, the watchdog step."""
    rig.run_for(PERIOD_S)
    array.poll()
    array.check()


@settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    plan=st.dictionaries(st.sampled_from(KEYS), st.integers(1, 6), max_size=len(KEYS)),
    first_all=st.integers(0, 40),
)
def test_any_refusals_during_an_estop_end_with_every_channel_at_zero(
    plan: dict[int | str, int], first_all: int
) -> None:
    """For any frames refused, any number of times each (``plan``), after the first
    ``first_all`` sends of any frame are refused: once the refusals stop, within two
    watchdog periods every channel's last command is zero with the enable bit clear and the
    e-stop went out, and between the e-stop and then no heartbeat went out while a frame of
    the safe state was owed."""
    with lockstep_rig() as (rig, array):
        array.check()
        period(rig, array)
        array.enable()
        array.set_currents(np.full(12, DRIVEN_A))
        period(rig, array)
        rig.step()  # the firmware takes the frames of the last check
        assert rig.firmware.driven().all() and array.fault is None

        faults = SendFaults(array)
        faults.fail_times(plan)
        left_all = [first_all]
        by_plan = faults.refuse

        def refuse(key: int | str) -> bool:
            if left_all[0] > 0:
                left_all[0] -= 1
                return True
            return by_plan(key)

        faults.refuse = refuse
        array.emergency_stop()
        assert "emergency stop" in array.fault
        for _ in range(MAX_PERIODS):
            if left_all[0] == 0 and not any(faults.left.values()):
                break  # no send is refused from here on
            period(rig, array)
        else:
            pytest.fail(f"refusals left after {MAX_PERIODS} periods: {faults.left}")
        for _ in range(2):
            period(rig, array)
        rig.step()

        assert not array.safe_state_pending
        last: dict[int, dict[str, float]] = {}
        estop_out = False
        for s in faults.sent:
            if isinstance(s.key, int):
                assert not s.signals["Enable"], "a channel enabled after the e-stop"
                last[s.key] = s.signals
            elif s.key == BUS:
                estop_out = estop_out or bool(s.signals["EStop"])
            else:
                assert not s.pending, "heartbeat sent while the safe state was owed"
                assert set(last) == set(array.channels) and estop_out, (
                    "heartbeat sent before every zero and the e-stop went out"
                )
        assert set(last) == set(array.channels)
        assert all(v["CurrentSetpoint"] == 0 and not v["Enable"] for v in last.values())
        assert estop_out and faults.sent[-1].key == HEARTBEAT  # the heartbeat resumed
        fw = rig.firmware
        assert fw.estop and np.all(fw.setpoint_a == 0) and not fw.channel_enable.any()
        assert np.all(fw.drive_currents_a() == 0)
        assert "emergency stop" in array.fault

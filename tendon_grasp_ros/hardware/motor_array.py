"""Driver of the motor array: current commands out, load-cell telemetry in, over one CAN bus.

Safety rule: the array never leaves a motor driven when it cannot talk to it. On close, on
an error it cannot recover from, on stale telemetry, on a channel that falls silent while the
others report (skew of the frames' bus timestamps), on a CAN error frame that means the
drivers cannot be reached (no acknowledgement, bus-off, error-passive, overflow), on a
counter gap, a driver fault bit, a frozen load cell or a broken tendon it *trips*: it
commands zero current with the enable bit cleared on every channel, sends a bus-wide
disable, and latches the reason until
:meth:`MotorArray.reset_fault`.

The safe state is never lost on the bus. A trip and an emergency stop latch the fault
before any frame is sent; then every frame of the safe state is tried, each on its own (a
channel whose frame the bus refused, a full transmit queue, does not keep the next from its
zero), the bus-wide disable or e-stop last; :meth:`MotorArray.disable` and
:meth:`MotorArray.close` send the same frames the same way and trip if the bus refuses one.
What the bus refused stays owed (:attr:`MotorArray.safe_state_pending`): the watchdog step
sends it again every period and, until all of it is out, withholds the heartbeat, so the
drivers' own heartbeat watchdog stops the motors even if the host never gets a frame out
again. Once every frame went out the heartbeat resumes, the motors at zero and the fault
still latched (it cannot be cleared before).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Self

import can
import numpy as np

from tendon_grasp_ros.common.errors import (
    DriverError,
    DriverFaultError,
    DriverIOError,
    DriverTimeoutError,
)
from tendon_grasp_ros.common.log_throttle import ThrottledLogger
from tendon_grasp_ros.common.realtime import check_priority, raise_thread_priority
from tendon_grasp_ros.hardware.can_errors import read_error_frame
from tendon_grasp_ros.hardware.protocol import RigProtocol
from tendon_grasp_ros.hardware.rig_config import RigConfig
from tendon_grasp_ros.hardware.telemetry import ChannelMonitor, ChannelStats, TelemetrySample


def name_tendons(names: Sequence[str], of: Sequence[str]) -> str:
    """``names`` (some of the tendons ``of``) as a fault text says them: ``every tendon
    (12)`` when they are all of them, else the names joined by commas. A fault is read in
    one line (``/diagnostics``, a service answer), where a list of 12 quoted names would
    hide what follows it."""
    if len(names) > 1 and set(names) == set(of):
        return f"every tendon ({len(names)})"
    return ", ".join(names)


def stale_telemetry(names: Sequence[str], ages_s, limit_s: float) -> str | None:
    """What is stale of the telemetry of ``names`` whose latest samples are ``ages_s`` old
    (s; inf: never heard), against ``limit_s``; None when nothing is.

    With several stale, one older than all the others by more than a fifth of the limit is
    named with its age beside theirs: a whole bus gone quiet for a moment (a busy host)
    after one channel fell silent reads otherwise as the bus alone, and an operator looks
    for the channel that went quiet first. Ages closer than that (channels that went quiet
    together, a frame apart) name none."""
    stale = [(n, float(a)) for n, a in zip(names, ages_s) if not a <= limit_s]
    if not stale:
        return None
    text = f"telemetry of {name_tendons([n for n, _ in stale], names)} older than {limit_s} s"
    if len(stale) == 1:
        return text
    stale.sort(key=lambda na: na[1])
    (oldest, age), others = stale[-1], [a for _, a in stale[:-1]]
    if not age > others[-1] + limit_s / 5:
        return text
    if not math.isfinite(age):
        return f"{text} ({oldest} never heard)"
    lo, hi = others[0], others[-1]
    span = f"{lo:.3f} s" if hi - lo < 5e-4 else f"{lo:.3f}-{hi:.3f} s"
    return f"{text} (oldest {oldest}: {age:.3f} s, the others {span})"


#: Poll period (s) of :meth:`MotorArray.wait_for_telemetry`.
WAIT_POLL_S = 0.001
#: Status bits of the latches that ``EnableAll`` clears (the drivers' Overspeed latch too: a
#: mended tendon yanks its spool back and latches it, and the frames sent before the drivers
#: saw the enable still carry it). A latch that outlives the enable trips as before; the
#: drivers cut an overspeeding motor themselves meanwhile.
BUS_LATCH_SIGNALS = ("WatchdogTripped", "EStopActive", "Overspeed")
#: Longest wait (s) of one frame for room in the transmit queue.
SEND_TIMEOUT_S = 0.01


class MotorArray:
    """The motor array on a python-can bus, with a watchdog thread.

    Parameters
    ----------
    config : RigConfig
        Bus, DBC, channel map and safety thresholds.
    logger : logging.Logger
        Where the driver reports.
    clock : callable, optional
        Time source (s) for stamps and ages; ``time.monotonic`` on the rig, the simulated
        clock's ``now_s`` in simulation.
    interface, channel : str, optional
        Override ``config.bus``.
    bus : can.BusABC, optional
        An open bus to use instead (the ``sim`` factory passes the simulated rig's); the
        array shuts it down on :meth:`close`.
    watchdog : bool
        Run the heartbeat/watchdog thread (tests may call :meth:`check` themselves).
    receive_thread : bool
        Receive telemetry on a notifier thread (default). Without it the caller hands the
        frames in with :meth:`poll` (a lockstep simulation steps rig and driver in turn).

    Raises
    ------
    DriverIOError
        If the bus cannot be opened.
    """

    def __init__(
        self,
        config: RigConfig,
        logger: logging.Logger,
        *,
        clock: Callable[[], float] = time.monotonic,
        interface: str | None = None,
        channel: str | None = None,
        bus: can.BusABC | None = None,
        watchdog: bool = True,
        receive_thread: bool = True,
        receive_priority: int = 0,
    ) -> None:
        """``receive_priority``: SCHED_FIFO priority of the thread that reads the frames
        (0: normal scheduling), given with the control loop's so the telemetry the loop
        reads is not left behind by a thread of lower priority."""
        self.config = config
        self.receive_priority = check_priority(receive_priority)
        self.log = logger
        self._throttled = ThrottledLogger(logger)  # messages that can repeat every check
        self.clock = clock
        self.protocol = RigProtocol(config.dbc_path)
        self._status_faults = self.protocol.status_faults
        for name, ch in config.channels.items():
            if ch >= self.protocol.channel_count:
                raise ValueError(
                    f"{config.source}: tendon '{name}' on channel {ch}, but the DBC "
                    f"{config.dbc_path.name} defines channels 0..{self.protocol.channel_count - 1}"
                )
        self.tendon_names = config.tendon_names
        self.channels = tuple(config.channels[n] for n in self.tendon_names)
        self._tendon_of = {ch: name for name, ch in config.channels.items()}
        interface = interface or config.bus.interface
        bus_channel = channel or config.bus.channel
        try:
            self.bus = bus or can.Bus(
                interface=interface, channel=bus_channel, bitrate=config.bus.bitrate_bps
            )
        except (can.CanError, OSError, ValueError) as err:
            raise DriverIOError(
                f"cannot open CAN bus {interface}:{bus_channel} ({err}); check the device is "
                "up (ip link set can0 up type can bitrate ...)"
            ) from err
        modulus = self.protocol.counter_modulus(self.protocol.telemetry[0])
        self._monitors = {ch: ChannelMonitor(modulus, config.motor) for ch in self.channels}
        self._lock = threading.RLock()
        #: Called once per latched fault, after the zero command was sent (or, for the
        #: frames the bus refused, left to the watchdog to send again); a quick callable of
        #: the reason: the controller node publishes that zero at once.
        self.on_trip: Callable[[str], None] | None = None
        self._counters = {ch: 0 for ch in self.channels}
        #: bus timestamp of each channel's latest frame since the last enable
        self._bus_stamps: dict[int, float] = {}
        self.error_frames = 0
        #: frames of the DBC too short for their message (never read as zeros)
        self.malformed_frames = 0
        self._control_counter = 0
        self._heartbeat_counter = 0
        self._enabled = False
        self._enabled_since_s = 0.0
        self._fault: str | None = None
        self._closed = False
        #: the safe state still owed: the channels whose zero command the bus refused, and
        #: the BusControl frame (None: none owed; True: the e-stop, False: a disable)
        self._unsent_zero: set[int] = set()
        self._unsent_bus: bool | None = None
        self._send_error: Exception | None = None  # the bus's latest refusal
        self._unconfirmed_reported = False
        self._updated = threading.Condition(self._lock)
        self._notifier = (
            can.Notifier(self.bus, [_Receiver(self)], timeout=0.05) if receive_thread else None
        )
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if watchdog:
            self._thread = threading.Thread(
                target=self._watch, name="motor-array-watchdog", daemon=True
            )
            self._thread.start()

    # -- commands ---------------------------------------------------------------------------
    def enable(self) -> None:
        """Enable all channels at zero current. Refused while a fault is latched."""
        with self._lock:
            self._raise_if_fault()
            self._enabled = True
            self._enabled_since_s = self.clock()
            self._bus_stamps.clear()
            self._send(self.protocol.encode_bus_control(True, False, self._next_control()))
            self._send_all(np.zeros(len(self.channels)), enable=True)

    def disable(self) -> None:
        """Command zero current and clear the enable bit on every channel, then send the
        bus-wide disable; every frame is tried, whichever the bus refuses.

        Raises
        ------
        DriverIOError
            If the bus refused a frame: the array has tripped (the refused frames are sent
            again by the watchdog, the heartbeat withheld meanwhile).
        """
        with self._lock:
            self._enabled = False
            if self._request_safe_state(estop=False):
                return
            err = self._send_error
            self._latch_and_notify(f"CAN send failed ({err})")
            self._report_unconfirmed()
            raise DriverIOError(
                f"could not command zero on every channel ({self._unsent_text()} not sent);"
                " the watchdog sends them again, the heartbeat withheld meanwhile"
            ) from err

    def emergency_stop(self) -> None:
        """Latch a fault, command zero with the enable bit cleared on every channel and
        send the bus-wide emergency stop. Never raises for a frame the bus refuses: that
        frame is owed (:attr:`safe_state_pending`) and sent again by the watchdog, which
        withholds the heartbeat until it is out."""
        self._trip("emergency stop requested", estop=True)

    def set_currents(self, currents_a: Sequence[float] | Mapping[str, float]) -> None:
        """Command motor currents (A), one per tendon in :attr:`tendon_names` order or by name.

        Raises
        ------
        ValueError
            Wrong length, unknown tendon name, non-finite value, beyond the current limit
            (``motor.current_limit_a``, at most ``limits.current_limit_a``) or negative while
            the drivers cannot push.
        DriverFaultError
            If the array has tripped. DriverError if it is not enabled.
        """
        values = self._as_vector(currents_a)
        # the last line: the operating limit, never above the rig's absolute one
        limits = self.config.limits
        limit = min(self.config.motor.current_limit_a, limits.current_limit_a)
        if np.any(np.abs(values) > limit):
            i = int(np.argmax(np.abs(values)))
            raise ValueError(
                f"current {values[i]:.3f} A for '{self.tendon_names[i]}' beyond the limit "
                f"{limit} A (motor.current_limit_a, limits.current_limit_a)"
            )
        if not limits.drivers_can_push and np.any(values < 0):
            i = int(np.argmin(values))
            raise ValueError(
                f"current {values[i]:.3f} A for '{self.tendon_names[i]}' is negative: a tendon "
                "cannot push (limits.drivers_can_push is false)"
            )
        with self._lock:
            self._raise_if_fault()
            if not self._enabled:
                raise DriverError("motor array is not enabled; call enable() first")
            self._send_all(values, enable=True)

    def _as_vector(self, currents_a: Sequence[float] | Mapping[str, float]) -> np.ndarray:
        if isinstance(currents_a, Mapping):
            unknown = set(currents_a) - set(self.tendon_names)
            if unknown:
                raise ValueError(f"unknown tendon(s) {sorted(unknown)}; known {self.tendon_names}")
            values = np.array([float(currents_a.get(n, 0.0)) for n in self.tendon_names])
        else:
            values = np.asarray(currents_a, dtype=float).reshape(-1)
            if values.shape != (len(self.tendon_names),):
                raise ValueError(
                    f"expected {len(self.tendon_names)} currents (one per tendon), got "
                    f"{values.size}"
                )
        if not np.all(np.isfinite(values)):
            raise ValueError(f"currents must be finite, got {values}")
        return values

    def _send_all(self, values: np.ndarray, enable: bool) -> None:
        for ch, value in zip(self.channels, np.asarray(values, dtype=float).tolist()):
            self._counters[ch] += 1
            self._send(self.protocol.encode_command(ch, value, enable, self._counters[ch]))

    def _next_control(self) -> int:
        self._control_counter += 1
        return self._control_counter

    def _send(self, frame: can.Message) -> None:
        """Send ``frame`` of a command; a refusal trips (every channel to zero, see
        :meth:`trip`) and raises DriverIOError chained to the bus's error."""
        if not self._try_send(frame):
            err = self._send_error
            self.trip(f"CAN send failed ({err})")
            raise DriverIOError(f"CAN send of frame 0x{frame.arbitration_id:x} failed") from err

    def _try_send(self, frame: can.Message) -> bool:
        """Send ``frame``; whether the bus took it (its error kept in ``_send_error``)."""
        try:
            self.bus.send(frame, timeout=SEND_TIMEOUT_S)
        except (can.CanError, OSError) as err:
            self._send_error = err
            return False
        return True

    # -- safe state -------------------------------------------------------------------------
    @property
    def safe_state_pending(self) -> bool:
        """Whether a frame of the safe state (a channel's zero command, the bus-wide
        disable or e-stop) was refused by the bus and is still owed: the watchdog sends it
        again every period and withholds the heartbeat until it is out."""
        return bool(self._unsent_zero) or self._unsent_bus is not None

    def _request_safe_state(self, estop: bool) -> bool:
        """Owe every channel its zero command (enable bit cleared) and the bus a BusControl
        disable (the e-stop when ``estop`` or when one is owed already), then send them;
        whether all of them went out."""
        self._unsent_zero = set(self.channels)
        self._unsent_bus = bool(estop or self._unsent_bus)
        return self._send_safe_state()

    def _send_safe_state(self) -> bool:
        """Try each owed frame once, each on its own, the channels' zeros first and the
        BusControl frame last; what the bus refuses stays owed. Whether none is owed now."""
        for ch in self.channels:
            if ch in self._unsent_zero:
                self._counters[ch] += 1
                frame = self.protocol.encode_command(ch, 0.0, False, self._counters[ch])
                if self._try_send(frame):
                    self._unsent_zero.discard(ch)
        if self._unsent_bus is not None:
            frame = self.protocol.encode_bus_control(False, self._unsent_bus, self._next_control())
            if self._try_send(frame):
                self._unsent_bus = None
        pending = self.safe_state_pending
        if not pending and self._unconfirmed_reported:
            self._unconfirmed_reported = False
            self.log.info("safe state confirmed: every zero command sent, heartbeat resumed")
        return not pending

    def _unsent_text(self) -> str:
        """The owed frames of the safe state, as a fault text says them."""
        names = [self._tendon_of[ch] for ch in self.channels if ch in self._unsent_zero]
        parts = [f"zero command of {name_tendons(names, self.tendon_names)}"] if names else []
        if self._unsent_bus is not None:
            parts.append("bus-wide e-stop" if self._unsent_bus else "bus-wide disable")
        return " and ".join(parts)

    def _report_unconfirmed(self) -> None:
        self._unconfirmed_reported = True
        self._throttled.error(
            "safe-state",
            "safe state unconfirmed: %s not sent (%s); heartbeat withheld so the drivers'"
            " watchdog stops the motors, sending again every watchdog period",
            self._unsent_text(),
            self._send_error,
        )

    # -- faults -----------------------------------------------------------------------------
    @property
    def fault(self) -> str | None:
        """The latched fault reason, or None."""
        return self._fault

    @property
    def enabled(self) -> bool:
        """Whether the channels are enabled (and not tripped)."""
        return self._enabled

    def _raise_if_fault(self) -> None:
        if self._closed:
            raise DriverError("motor array is closed")
        if self._fault is not None:
            raise DriverFaultError(
                f"motor array tripped: {self._fault}; motors are at zero. Fix the cause, then "
                "reset_fault() and enable()"
            )

    def _latch(self, reason: str) -> None:
        if self._fault is None:
            self._fault = reason
            self.log.error("motor array tripped: %s", reason)
        self._enabled = False

    def trip(self, reason: str) -> None:
        """Latch ``reason`` (before any frame is sent), command zero with the enable bit
        cleared on every channel and send the bus-wide disable, each frame tried whichever
        the bus refuses (those are owed: :attr:`safe_state_pending`); then, if no fault was
        latched before, call :attr:`on_trip` with the reason (in the thread that found the
        fault: the receive thread, the watchdog, a service). Never raises for a refused
        frame."""
        self._trip(reason, estop=False)

    def _trip(self, reason: str, estop: bool) -> None:
        with self._lock:
            first = self._fault is None
            self._latch(reason)
            if not self._request_safe_state(estop):
                self._report_unconfirmed()
            if first:
                self._notify_trip(reason)

    def _latch_and_notify(self, reason: str) -> None:
        """Latch ``reason`` and, if it is the first fault, call :attr:`on_trip`."""
        first = self._fault is None
        self._latch(reason)
        if first:
            self._notify_trip(reason)

    def _notify_trip(self, reason: str) -> None:
        if self.on_trip is not None:
            try:
                self.on_trip(reason)
            except Exception as err:  # the trip itself is done: never undo it
                self._throttled.error("on-trip", "trip callback failed: %r", err)

    def reset_fault(self) -> None:
        """Clear the latched fault; channels stay disabled until :meth:`enable`.

        While the safe state is unconfirmed (:attr:`safe_state_pending`) its owed frames
        are sent first; if the bus still refuses one the fault stays latched (logged): the
        motors were never confirmed at zero."""
        with self._lock:
            if self.safe_state_pending and not self._send_safe_state():
                self._report_unconfirmed()
                self.log.error(
                    "fault not cleared: the safe state is unconfirmed (%s not sent)",
                    self._unsent_text(),
                )
                return
            if self._fault is not None:
                self.log.info("fault cleared: %s", self._fault)
            self._fault = None

    # -- telemetry --------------------------------------------------------------------------
    def _on_frame(self, frame: can.Message) -> None:
        if frame.is_error_frame:
            self._on_error_frame(frame)
            return
        try:
            decoded = self.protocol.decode(frame)
        except ValueError as err:
            self._on_malformed_frame(frame, err)
            return
        if decoded is None or decoded.kind != "telemetry" or decoded.channel not in self._monitors:
            return
        s = decoded.signals
        sample = TelemetrySample(
            tendon=self._tendon_of[decoded.channel],
            channel=decoded.channel,
            stamp_s=self.clock(),
            tension_n=s["Tension"],
            current_a=s["MotorCurrent"],
            enabled=bool(s["Enabled"]),
            faults=tuple(n for n in self._status_faults if s[n]),
            counter=int(s["Counter"]),
        )
        with self._lock:
            newer, fault = self._monitors[decoded.channel].accept(sample)
            self._updated.notify_all()
            silent = self._check_skew(decoded.channel, frame.timestamp) if newer else None
            # Frames sent before the drivers saw EnableAll still report the bus-wide latches
            # that EnableAll clears; trip on those only once they outlive the enable.
            stale_latch = (
                bool(sample.faults)
                and set(sample.faults) <= set(BUS_LATCH_SIGNALS)
                and sample.stamp_s - self._enabled_since_s < self.config.motor.telemetry_timeout_s
            )
        if fault and self._enabled and not stale_latch:
            self.trip(f"channel {decoded.channel} ({sample.tendon}): {fault}")
        elif silent and self._enabled:
            self.trip(silent)

    def _check_skew(self, channel: int, bus_stamp_s: float) -> str | None:
        """A channel silent while the others report: its latest frame older than the newest
        by more than ``telemetry_skew_s``, on the frames' bus timestamps (the kernel's receive
        time on SocketCAN), which a host that reads its socket late does not shift."""
        stamps = self._bus_stamps
        stamps[channel] = bus_stamp_s
        limit = self.config.motor.telemetry_skew_s
        if not (limit and self._enabled) or len(stamps) < len(self.channels):
            return None  # a channel not heard since the enable: the telemetry timeout's case
        oldest = min(stamps, key=stamps.__getitem__)
        skew = bus_stamp_s - stamps[oldest]
        if skew <= limit:
            return None
        return (
            f"telemetry of '{self._tendon_of[oldest]}' (channel {oldest}) {skew:.3f} s behind "
            f"the bus's newest frame (limit {limit} s): the channel is silent or late"
        )

    def _on_malformed_frame(self, frame: can.Message, err: ValueError) -> None:
        """A frame of the DBC too short for its message: its signals cannot be read (the
        missing ones are not taken as zeros). Telemetry of a channel of the array: its
        driver is broken, a trip while enabled; any other is reported."""
        self.malformed_frames += 1
        kind, channel = self.protocol.identify(frame)
        text = f"malformed frame 0x{frame.arbitration_id:x} ({err})"
        if kind == "telemetry" and channel in self._monitors and self._enabled:
            self.trip(f"channel {channel} ({self._tendon_of[channel]}): {text}")
        else:
            self._throttled.warning("malformed-frame", "%s", text)

    def _on_error_frame(self, frame: can.Message) -> None:
        report = read_error_frame(frame)
        self.error_frames += 1
        if report.fatal and self._enabled:
            self.trip(report.text)
        else:
            self._throttled.warning("error-frame", "%s", report.text)

    def poll(self) -> int:
        """Take every frame waiting on the bus (without a receive thread); returns the count."""
        if self._notifier is not None:
            raise RuntimeError("this motor array receives on its own thread; poll() is unused")
        n = 0
        recv = self.bus.recv
        while True:
            try:
                frame = recv(0.0)
            except can.CanError as exc:
                self._on_bus_error(exc)
                return n
            if frame is None:
                return n
            self._on_frame(frame)
            n += 1

    def _on_bus_error(self, exc: Exception) -> None:
        self.trip(f"CAN receive failed ({exc!r})")

    def samples(self) -> dict[str, TelemetrySample | None]:
        """Latest telemetry sample per tendon (None before the first frame)."""
        with self._lock:
            return {n: self._monitors[c].latest for n, c in zip(self.tendon_names, self.channels)}

    def ages_s(self) -> np.ndarray:
        """Age (s) of each tendon's latest sample on :attr:`clock`; inf before the first."""
        now = self.clock()
        samples = self.samples().values()
        return np.array([np.inf if s is None else now - s.stamp_s for s in samples])

    def tensions_n(self, max_age_s: float | None = None) -> np.ndarray:
        """Latest load-cell tensions (N) in tendon order.

        Raises
        ------
        DriverTimeoutError
            If a sample is missing or older than ``max_age_s`` (default: the telemetry
            timeout).
        """
        max_age_s = self.config.motor.telemetry_timeout_s if max_age_s is None else max_age_s
        samples = list(self.samples().values())
        ages = self.ages_s()
        stale = stale_telemetry(self.tendon_names, ages, max_age_s)
        if stale:
            raise DriverTimeoutError(stale)
        return np.array([s.tension_n for s in samples])

    def stats(self) -> dict[str, ChannelStats]:
        """Frame counters per tendon (copies)."""
        with self._lock:
            return {
                n: ChannelStats(**vars(self._monitors[c].stats))
                for n, c in zip(self.tendon_names, self.channels)
            }

    def wait_for_telemetry(
        self,
        timeout_s: float,
        newer_than_s: float = -np.inf,
        tendons: Sequence[str] | None = None,
    ) -> None:
        """Block (wall time) until each tendon (default: all) has a sample stamped after
        ``newer_than_s`` on :attr:`clock`.

        Raises
        ------
        DriverTimeoutError
            Naming the tendons still without such a sample.
        """
        wanted = self.tendon_names if tendons is None else tuple(tendons)
        unknown = set(wanted) - set(self.tendon_names)
        if unknown:
            raise ValueError(f"unknown tendon(s) {sorted(unknown)}; known {self.tendon_names}")
        deadline = time.monotonic() + timeout_s
        with self._lock:
            while True:
                samples = self.samples()
                missing = [
                    n for n in wanted if samples[n] is None or samples[n].stamp_s <= newer_than_s
                ]
                if not missing:
                    return
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise DriverTimeoutError(
                        f"no telemetry from {name_tendons(missing, self.tendon_names)} within"
                        f" {timeout_s} s"
                    )
                self._updated.wait(min(remaining, WAIT_POLL_S * 10))

    # -- watchdog ---------------------------------------------------------------------------
    @property
    def bus_state(self) -> can.BusState:
        """State of the CAN controller as python-can reports it."""
        return self.bus.state

    def check(self) -> None:
        """The watchdog's step: send again what of the safe state the bus refused (and,
        while some of it is still owed, withhold the heartbeat: the drivers' watchdog then
        stops the motors), send a heartbeat, and trip on bus error or stale telemetry."""
        with self._lock:
            if self._closed:
                return
            if self.safe_state_pending and not self._send_safe_state():
                self._report_unconfirmed()
                return
            self._heartbeat_counter += 1
            if not self._try_send(self.protocol.encode_heartbeat(self._heartbeat_counter)):
                self.trip(f"heartbeat not sent ({self._send_error})")
                return
            if self.bus_state == can.BusState.ERROR:
                self.trip("CAN controller in error state (bus-off)")
                return
            if not self._enabled:
                return
            now = self.clock()
            timeout = self.config.motor.telemetry_timeout_s
            for name, ch in zip(self.tendon_names, self.channels):
                s = self._monitors[ch].latest
                since = (
                    self._enabled_since_s if s is None else max(s.stamp_s, self._enabled_since_s)
                )
                if now - since > timeout:
                    self.trip(
                        f"telemetry of '{name}' (channel {ch}) stale for "
                        f"{now - since:.3f} s (limit {timeout} s)"
                    )
                    return

    def _watch(self) -> None:
        period = self.config.motor.heartbeat_period_s
        while not self._stop.wait(period):
            try:
                self.check()
            except Exception:  # the watchdog must survive to keep tripping
                self._throttled.exception("watchdog", "motor array watchdog step failed")

    # -- lifetime ---------------------------------------------------------------------------
    def close(self) -> None:
        """Command zero, disable (every channel tried), stop the threads and shut the bus
        down. Idempotent. A frame the bus refused is not sent again (no watchdog after
        this), nor is any heartbeat: the drivers' own watchdog stops the motors."""
        with self._lock:
            if self._closed:
                return
            try:
                self.disable()
            except DriverIOError as err:
                self.log.error(
                    "could not disable motors on close (%s): %s; no heartbeat follows, the"
                    " drivers' watchdog stops them",
                    err.__cause__,
                    err,
                )
            self._closed = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self._notifier is not None:
            self._notifier.stop(timeout=1.0)
        self.bus.shutdown()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _Receiver(can.Listener):
    """Notifier listener forwarding frames and receive errors to the array."""

    def __init__(self, array: MotorArray) -> None:
        self.array = array
        self._prioritized = array.receive_priority == 0

    def on_message_received(self, msg: can.Message) -> None:
        if not self._prioritized:  # the Notifier's thread, on its first frame
            self._prioritized = True
            raise_thread_priority(self.array.receive_priority, "CAN receive", self.array.log)
        self.array._on_frame(msg)

    def on_error(self, exc: Exception) -> None:
        self.array._on_bus_error(exc)

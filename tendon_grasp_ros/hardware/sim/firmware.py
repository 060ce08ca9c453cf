"""Simulated motor-driver firmware: a python-can listener that obeys the DBC frames.

Semantics (the contract a real driver must meet too):

* a channel drives its motor only while the bus is enabled (``BusControl.EnableAll`` seen
  with ``EStop`` clear), its last ``MotorCommand.Enable`` bit is set, and no fault is
  latched; otherwise its current set-point is zero;
* ``EStop`` latches every channel off until the next ``EnableAll``;
* the heartbeat watchdog latches every channel off when no ``Heartbeat`` arrived for
  ``heartbeat_timeout_s`` (simulated time) while enabled;
* a channel whose shaft exceeds ``overspeed_rad_per_s`` latches an ``Overspeed`` fault;
* a channel whose load cell is frozen (its amplifier no longer converts, so its reading
  repeats) sets ``LoadCellStale`` in every telemetry frame while it lasts, when
  ``flag_stale_load_cell`` (else it repeats the reading unflagged, as a driver without
  the bit would);
* telemetry of every channel is sent at ``telemetry_rate_hz`` with a rolling counter,
  stamped with the simulated time it is sent at (the bus timestamp a SocketCAN host gets);
* drivers gone bus-off stop driving their motors at once (their abort-connection reaction)
  and no longer acknowledge: every frame the host sends meanwhile is counted in
  :attr:`SimFirmware.unacknowledged`, which the rig reports to the host as an error frame;
* a frame shorter than its DBC message is ignored (counted in :attr:`SimFirmware.malformed`):
  a driver acts on no command it cannot read in full.
"""

from __future__ import annotations

import heapq
import logging
import threading
from collections.abc import Sequence

import can
import numpy as np

from tendon_grasp_ros.hardware.protocol import RigProtocol
from tendon_grasp_ros.hardware.sim.faults import FaultInjector
from tendon_grasp_ros.hardware.sim.sim_config import FirmwareParams

#: Slack (s) when comparing simulated times against a schedule.
TIME_EPS_S = 1e-9


class SimFirmware(can.Listener):
    """The motor drivers of ``channels`` (one per tendon, in the rig's tendon order)."""

    def __init__(
        self,
        protocol: RigProtocol,
        channels: Sequence[int],
        params: FirmwareParams,
        faults: FaultInjector,
        overspeed_rad_per_s: float,
        rng: np.random.Generator,
        logger: logging.Logger,
    ) -> None:
        self.protocol = protocol
        self.channels = tuple(channels)
        self._index = {ch: i for i, ch in enumerate(self.channels)}
        n = len(self.channels)
        self.params = params
        self.faults = faults
        self.overspeed_rad_per_s = overspeed_rad_per_s
        self.rng = rng
        self.log = logger
        self.lock = threading.Lock()
        self.setpoint_a = np.zeros(n)
        self.channel_enable = np.zeros(n, dtype=bool)
        self.overspeed = np.zeros(n, dtype=bool)
        self.commands_received = np.zeros(n, dtype=int)
        self.bus_enabled = False
        self.estop = False
        self.watchdog_tripped = False
        self.heartbeats_received = 0
        self._last_heartbeat_s = 0.0
        self._now_s = 0.0
        self._period_s = 1.0 / params.telemetry_rate_hz
        self._next_telemetry_s = 0.0
        self._counters = np.zeros(n, dtype=int)
        self._delayed: list[tuple[float, int, can.Message]] = []
        self._seq = 0
        self._drive_a = np.zeros(n)
        self.unacknowledged = 0
        self.malformed = 0

    # -- bus side ---------------------------------------------------------------------------
    def on_message_received(self, msg: can.Message) -> None:
        if self.faults.state.bus_off:
            if not msg.is_error_frame:
                self.unacknowledged += 1
            return
        try:
            decoded = self.protocol.decode(msg)
        except ValueError:
            self.malformed += 1
            return
        if decoded is None:
            return
        s = decoded.signals
        with self.lock:
            if decoded.kind == "command" and decoded.channel in self._index:
                i = self._index[decoded.channel]
                self.setpoint_a[i] = s["CurrentSetpoint"]
                self.channel_enable[i] = bool(s["Enable"])
                self.commands_received[i] += 1
            elif decoded.kind == "bus_control":
                if s["EStop"]:
                    self.estop = True
                    self.bus_enabled = False
                elif s["EnableAll"]:
                    self.bus_enabled, self.estop, self.watchdog_tripped = True, False, False
                    self.overspeed[:] = False
                    self._last_heartbeat_s = self._now_s
                else:
                    self.bus_enabled = False
            elif decoded.kind == "heartbeat":
                self.heartbeats_received += 1
                self._last_heartbeat_s = self._now_s
            self._refresh()

    def on_error(self, exc: Exception) -> None:
        self.log.error("simulated firmware receive error: %s", exc)

    def _driven_locked(self) -> np.ndarray:
        ok = self.bus_enabled and not self.estop and not self.watchdog_tripped
        return self.channel_enable & ~self.overspeed & ok

    def _refresh(self) -> None:
        self._drive_a = np.where(self._driven_locked(), self.setpoint_a, 0.0)

    def driven(self) -> np.ndarray:
        """Which channels drive their motor now (bool per tendon)."""
        with self.lock:
            return self._driven_locked()

    def drive_currents_a(self) -> np.ndarray:
        """The current set-points the drivers apply (A); zero where not driven. Read-only."""
        return self._drive_a

    # -- time side --------------------------------------------------------------------------
    def telemetry_due(self, now_s: float) -> bool:
        """True when :meth:`tick` at ``now_s`` will send telemetry (it needs fresh readings)."""
        return now_s + TIME_EPS_S >= self._next_telemetry_s

    def tick(
        self, now_s: float, tension_n: np.ndarray, current_a: np.ndarray, omega_rad_s: np.ndarray
    ) -> list[can.Message]:
        """Advance the firmware to ``now_s``; returns the telemetry frames due for sending."""
        fs = self.faults.state
        with self.lock:
            self._now_s = now_s
            timeout = self.params.heartbeat_timeout_s
            if (
                timeout > 0
                and self.bus_enabled
                and not self.watchdog_tripped
                and now_s - self._last_heartbeat_s > timeout
            ):
                self.watchdog_tripped = True
                self.log.warning("simulated drivers: heartbeat lost, motors disabled")
            if fs.bus_off and self.bus_enabled:
                self.bus_enabled = False  # a driver gone bus-off stops its motor
                self._refresh()
                self.log.warning("simulated drivers: bus-off, motors disabled")
            speeding = np.abs(omega_rad_s).max() > self.overspeed_rad_per_s
            if speeding or self.watchdog_tripped:
                self.overspeed |= np.abs(omega_rad_s) > self.overspeed_rad_per_s
                self._refresh()
        out: list[can.Message] = []
        if now_s + TIME_EPS_S >= self._next_telemetry_s:
            self._next_telemetry_s += self._period_s
            if self._next_telemetry_s < now_s:
                self._next_telemetry_s = now_s + self._period_s
            if not fs.bus_off:
                out = self._telemetry(now_s, tension_n, current_a, fs)
        while self._delayed and self._delayed[0][0] <= now_s + TIME_EPS_S:
            out.append(heapq.heappop(self._delayed)[2])
        return out

    def _telemetry(
        self, now_s: float, tension_n: np.ndarray, current_a: np.ndarray, fs: object
    ) -> list[can.Message]:
        self._counters += 1  # every channel's counter runs, sent or not
        with self.lock:
            status = {
                "Enabled": self._driven_locked(),
                "WatchdogTripped": self.watchdog_tripped,
                "EStopActive": self.estop,
                "Overspeed": self.overspeed.copy(),
            }
        out = []
        with self.faults.lock:
            if self.params.flag_stale_load_cell and fs.frozen:
                status["LoadCellStale"] = np.isin(np.arange(len(self.channels)), list(fs.frozen))
            frames = self.protocol.encode_telemetry_frames(
                self.channels, tension_n, current_a, status, self._counters
            )
            for i, frame in enumerate(frames):
                if i in fs.silent:
                    continue
                if fs.drop_next.get(i, 0) > 0:
                    fs.drop_next[i] -= 1
                    continue
                if fs.drop_probability and self.rng.random() < fs.drop_probability:
                    continue
                frame.timestamp = now_s
                delay = fs.delay_s.get(i, 0.0)
                if delay > 0:
                    self._seq += 1
                    heapq.heappush(self._delayed, (now_s + delay, self._seq, frame))
                else:
                    out.append(frame)
        return out

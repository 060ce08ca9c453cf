"""The rig's CAN protocol, read from a DBC file with cantools.

The DBC (``config/tendon_rig.dbc``) holds, per motor channel ``NN`` (00..11), a command frame
``MotorCommand_NN`` (signals ``CurrentSetpoint`` in A, ``Enable``, ``Counter``) and a telemetry
frame ``MotorTelemetry_NN`` (``Tension`` in N, ``MotorCurrent`` in A, the status bits
``Enabled``, ``WatchdogTripped``, ``EStopActive``, ``Overspeed``, and ``Counter``), plus the
bus-wide ``BusControl`` (``EnableAll``, ``EStop``, ``Counter``) and ``Heartbeat`` (``Counter``).
A telemetry frame may also carry ``LoadCellStale``: the driver's load-cell amplifier gave no
new conversion since the previous frame, so ``Tension`` repeats an old reading. It is the
only way to tell a frozen cell at once (a frozen reading is true when it freezes); drivers
without it are left to the host's slower check of a reading unchanged under a moving current.
A DBC has it in every telemetry message or in none.
Frame IDs, bit layout, scale factors and ranges are data: a lab with other drivers edits the
DBC, and this module finds the frames by name. Values are SI after decoding.

Every encoder puts on the wire the value it was given (to the signal's scale) or refuses it
with a ValueError naming the signal: a current set-point outside its DBC range, and any value
its bit field cannot hold (a NaN, an infinity, one beyond the field), never wrapped into the
field; telemetry given to :meth:`RigProtocol.encode_telemetry_frames` is clamped to its
signals' ranges instead (documented there: a reading beyond them reads as the range's end).
The decoder returns cantools' values for the same bytes or refuses the frame with a
ValueError (data shorter than the message).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import can
import cantools
import numpy as np

from tendon_grasp_ros.common.errors import ConfigError
from tendon_grasp_ros.hardware.bitcodec import IntelBatchCodec, IntelCodec

COMMAND_PATTERN = "MotorCommand_{channel:02d}"
TELEMETRY_PATTERN = "MotorTelemetry_{channel:02d}"
BUS_CONTROL = "BusControl"
HEARTBEAT = "Heartbeat"

COMMAND_SIGNALS = ("CurrentSetpoint", "Enable", "Counter")
TELEMETRY_SIGNALS = (
    "Tension",
    "MotorCurrent",
    "Enabled",
    "WatchdogTripped",
    "EStopActive",
    "Overspeed",
    "Counter",
)
STATUS_FAULT_SIGNALS = ("WatchdogTripped", "EStopActive", "Overspeed")
#: Fault status bits a telemetry message may carry (in every telemetry message or in none).
OPTIONAL_STATUS_SIGNALS = ("LoadCellStale",)
#: What each fault status bit means, for the operator's fault message.
STATUS_MEANING = {
    "WatchdogTripped": "the heartbeat watchdog tripped",
    "EStopActive": "the emergency stop is latched",
    "Overspeed": "the motor overspeeded",
    "LoadCellStale": "no new load-cell readings: the amplifier stopped converting",
}
BUS_CONTROL_SIGNALS = ("EnableAll", "EStop", "Counter")
HEARTBEAT_SIGNALS = ("Counter",)


@dataclass(frozen=True)
class Decoded:
    """One decoded frame: its ``kind`` (command, telemetry, bus_control, heartbeat), the
    motor ``channel`` (None for bus-wide frames) and the SI signal values."""

    kind: str
    channel: int | None
    signals: dict[str, float]


#: Range of a signal the DBC gives none for.
UNBOUNDED = (-math.inf, math.inf)


class RigProtocol:
    """Encoder/decoder of the rig frames defined in a DBC file.

    Parameters
    ----------
    dbc_path : Path or str
        The DBC file. Channels are numbered by the ``MotorCommand_NN`` messages it defines;
        every command channel needs its telemetry message.
    """

    def __init__(self, dbc_path: Path | str) -> None:
        self.path = Path(dbc_path)
        try:
            self.db = cantools.database.load_file(str(self.path), strict=True)
        except (OSError, cantools.database.UnsupportedDatabaseFormatError) as err:
            problem = f"cannot be loaded as DBC ({err})"
            raise ConfigError(str(self.path), "<file>", problem) from err
        names = {m.name: m for m in self.db.messages}
        self.command = {}
        self.telemetry = {}
        channel = 0
        while COMMAND_PATTERN.format(channel=channel) in names:
            self.command[channel] = names[COMMAND_PATTERN.format(channel=channel)]
            tname = TELEMETRY_PATTERN.format(channel=channel)
            if tname not in names:
                raise ConfigError(str(self.path), tname, "telemetry message missing; add it")
            self.telemetry[channel] = names[tname]
            channel += 1
        if not self.command:
            raise ConfigError(str(self.path), COMMAND_PATTERN.format(channel=0), "no such message")
        for name in (BUS_CONTROL, HEARTBEAT):
            if name not in names:
                raise ConfigError(str(self.path), name, "message missing; add it to the DBC")
        self.bus_control = names[BUS_CONTROL]
        self.heartbeat = names[HEARTBEAT]
        self._check_signals()
        self._by_id: dict[int, tuple[str, int | None, cantools.database.Message]] = {}
        for ch, msg in self.command.items():
            self._by_id[msg.frame_id] = ("command", ch, msg)
        for ch, msg in self.telemetry.items():
            self._by_id[msg.frame_id] = ("telemetry", ch, msg)
        self._by_id[self.bus_control.frame_id] = ("bus_control", None, self.bus_control)
        self._by_id[self.heartbeat.frame_id] = ("heartbeat", None, self.heartbeat)
        # Bit-field codecs where the layout allows (all little-endian integers), else cantools.
        self._fast = {
            m.frame_id: IntelCodec(m) for m in self.db.messages if IntelCodec.supports(m)
        }
        # Signal ranges and counter moduli looked up once (cantools searches by name); every
        # message has its Counter (checked above).
        self._range = {
            (msg.frame_id, sig.name): (float(sig.minimum), float(sig.maximum))
            for msg in (*self.command.values(), *self.telemetry.values())
            for sig in msg.signals
            if sig.minimum is not None and sig.maximum is not None
        }
        #: per tuple of channels, what encode_telemetry_frames needs (built at its first call)
        self._batches: dict[tuple[int, ...], tuple] = {}
        self._modulus = {
            m.frame_id: 1 << m.get_signal_by_name("Counter").length
            for m in self.db.messages
            if any(sig.name == "Counter" for sig in m.signals)
        }

    def _check_signals(self) -> None:
        groups = [(m, COMMAND_SIGNALS) for m in self.command.values()]
        groups += [(m, TELEMETRY_SIGNALS) for m in self.telemetry.values()]
        groups += [(self.bus_control, BUS_CONTROL_SIGNALS), (self.heartbeat, HEARTBEAT_SIGNALS)]
        for msg, required in groups:
            have = {s.name for s in msg.signals}
            missing = [s for s in required if s not in have]
            if missing:
                raise ConfigError(str(self.path), msg.name, f"signals {missing} missing")
        optional = []
        for name in OPTIONAL_STATUS_SIGNALS:
            lacking = [
                m.name for m in self.telemetry.values() if name not in {s.name for s in m.signals}
            ]
            if len(lacking) == len(self.telemetry):
                continue
            if lacking:
                raise ConfigError(
                    str(self.path), lacking[0], f"signal {name} missing; the other telemetry "
                    "messages have it: add it to every telemetry message or to none",
                )  # fmt: skip
            optional.append(name)
        #: The fault status bits of this DBC's telemetry frames.
        self.status_faults = (*STATUS_FAULT_SIGNALS, *optional)

    @property
    def channel_count(self) -> int:
        """Number of motor channels the DBC defines."""
        return len(self.command)

    def counter_modulus(self, message: cantools.database.Message) -> int:
        """Modulus of the rolling ``Counter`` of ``message`` (2**length)."""
        return self._modulus[message.frame_id]

    def _frame(
        self, message: cantools.database.Message, values: dict, strict: bool = True
    ) -> can.Message:
        fast = self._fast.get(message.frame_id)
        if fast is not None:
            data = fast.encode(values, strict)
        else:
            try:
                data = message.encode(values, strict=strict)
            except (cantools.database.EncodeError, ValueError, OverflowError) as err:
                # (cantools' own words for a value out of range, not a number or beyond
                # its field, named by the message)
                raise ValueError(f"{message.name}: cannot encode {values}: {err}") from err
        return can.Message(
            arbitration_id=message.frame_id, data=data, is_extended_id=message.is_extended_frame
        )

    def _check_channel(self, channel: int) -> None:
        if channel not in self.command:
            raise ValueError(
                f"motor channel {channel} not in the DBC {self.path.name} "
                f"(channels 0..{self.channel_count - 1})"
            )

    def encode_command(
        self, channel: int, current_a: float, enable: bool, counter: int
    ) -> can.Message:
        """Command frame of ``channel``: current set-point (A), enable bit, rolling counter."""
        self._check_channel(channel)
        msg = self.command[channel]
        lo, hi = self._range.get((msg.frame_id, "CurrentSetpoint"), UNBOUNDED)
        if not lo <= current_a <= hi:
            raise ValueError(
                f"current set-point {current_a} A outside the DBC range [{lo}, {hi}] A of"
                f" {msg.name}"
            )
        return self._frame(
            msg,
            {
                "CurrentSetpoint": current_a,
                "Enable": int(enable),
                "Counter": counter % self.counter_modulus(msg),
            },
        )

    def encode_telemetry(
        self,
        channel: int,
        tension_n: float,
        current_a: float,
        status: dict[str, bool],
        counter: int,
    ) -> can.Message:
        """Telemetry frame of ``channel``; ``status`` maps status-bit names to booleans.

        Values must lie in the signal ranges (see :meth:`clip_tension_n`); they are not
        checked against them here, for speed, but a value its bit field cannot hold (beyond
        the field, NaN, infinite) is refused with a ValueError, never wrapped.
        """
        self._check_channel(channel)
        msg = self.telemetry[channel]
        values = {
            "Tension": tension_n,
            "MotorCurrent": current_a,
            "Counter": counter % self.counter_modulus(msg),
        }
        for name in ("Enabled", *self.status_faults):
            values[name] = int(bool(status.get(name, False)))
        # Range checks cost most of the encoding time; callers clip with clip_tension_n /
        # clip_current_a, which keeps the frame valid.
        return self._frame(msg, values, strict=False)

    def encode_telemetry_frames(
        self,
        channels: Sequence[int],
        tension_n: np.ndarray,
        current_a: np.ndarray,
        status: Mapping[str, object],
        counters: np.ndarray,
    ) -> list[can.Message]:
        """The telemetry frames of ``channels`` at once (a driver array's telemetry period),
        each equal to :meth:`encode_telemetry`'s of the same channel and values.

        ``tension_n``, ``current_a`` and ``counters`` hold one value per channel; ``status``
        maps status-bit names to one boolean per channel or one for all. Tension and current
        are limited to the ranges their signals encode (:meth:`clip_tension_n`)."""
        channels = tuple(channels)
        batch = self._batches.get(channels)
        if batch is None:
            for ch in channels:
                self._check_channel(ch)
            batch = self._batches[channels] = self._telemetry_batch(channels)
        codec, lo_t, hi_t, lo_i, hi_i, modulus, ids = batch
        tension = np.minimum(np.maximum(tension_n, lo_t), hi_t)
        current = np.minimum(np.maximum(current_a, lo_i), hi_i)
        counter = np.asarray(counters) % modulus
        if codec is None:  # a DBC layout for the general codec: frame by frame
            flags = {k: np.broadcast_to(status.get(k, False), len(channels)) for k in status}
            return [
                self.encode_telemetry(
                    ch,
                    float(tension[i]),
                    float(current[i]),
                    {k: bool(v[i]) for k, v in flags.items()},
                    int(counter[i]),
                )
                for i, ch in enumerate(channels)
            ]
        values = {"Tension": tension, "MotorCurrent": current, "Counter": counter}
        for name in ("Enabled", *self.status_faults):
            values[name] = status.get(name, False)
        return [
            can.Message(arbitration_id=frame_id, data=data, is_extended_id=extended)
            for (frame_id, extended), data in zip(ids, codec.encode(values), strict=True)
        ]

    def _telemetry_batch(self, channels: tuple[int, ...]) -> tuple:
        msgs = [self.telemetry[ch] for ch in channels]

        def bounds(signal: str) -> tuple[np.ndarray, np.ndarray]:
            lo, hi = zip(*(self._range.get((m.frame_id, signal), UNBOUNDED) for m in msgs))
            return np.array(lo), np.array(hi)

        codec = IntelBatchCodec(msgs) if IntelBatchCodec.supports(msgs) else None
        ids = [(m.frame_id, m.is_extended_frame) for m in msgs]
        modulus = np.array([self.counter_modulus(m) for m in msgs])
        return (codec, *bounds("Tension"), *bounds("MotorCurrent"), modulus, ids)

    def encode_bus_control(self, enable_all: bool, estop: bool, counter: int) -> can.Message:
        """Bus-wide enable / emergency-stop frame."""
        return self._frame(
            self.bus_control,
            {
                "EnableAll": int(enable_all),
                "EStop": int(estop),
                "Counter": counter % self.counter_modulus(self.bus_control),
            },
        )

    def encode_heartbeat(self, counter: int) -> can.Message:
        """Host heartbeat frame."""
        return self._frame(
            self.heartbeat, {"Counter": counter % self.counter_modulus(self.heartbeat)}
        )

    def identify(self, frame: can.Message) -> tuple[str, int | None] | None:
        """What the DBC calls ``frame`` by its ID alone (its kind and motor channel, as in
        :class:`Decoded`), its data unread; ``None`` for frames the DBC does not define."""
        entry = self._by_id.get(frame.arbitration_id)
        return None if entry is None else entry[:2]

    def decode(self, frame: can.Message) -> Decoded | None:
        """Decode a frame of this protocol; ``None`` for frames the DBC does not define.

        Raises
        ------
        ValueError
            If the frame's data is shorter than its message (its missing signals are not
            read as zeros); bytes beyond the message are ignored, as cantools ignores them.
        """
        entry = self._by_id.get(frame.arbitration_id)
        if entry is None:
            return None
        kind, channel, msg = entry
        fast = self._fast.get(frame.arbitration_id)
        if fast is not None:
            return Decoded(kind, channel, fast.decode(frame.data))
        try:
            values = msg.decode(bytes(frame.data), decode_choices=False, scaling=True)
        except (cantools.database.DecodeError, ValueError) as err:
            raise ValueError(
                f"{msg.name}: cannot decode {len(frame.data)} data bytes (the DBC defines"
                f" {msg.length}): {err}"
            ) from err
        return Decoded(kind, channel, {k: float(v) for k, v in values.items()})

    def clip_tension_n(self, channel: int, tension_n: float) -> float:
        """``tension_n`` limited to the range the telemetry ``Tension`` signal can encode."""
        lo, hi = self._range.get((self.telemetry[channel].frame_id, "Tension"), UNBOUNDED)
        return min(max(tension_n, lo), hi)

    def clip_current_a(self, channel: int, current_a: float) -> float:
        """``current_a`` limited to the range of the telemetry ``MotorCurrent`` signal."""
        lo, hi = self._range.get((self.telemetry[channel].frame_id, "MotorCurrent"), UNBOUNDED)
        return min(max(current_a, lo), hi)

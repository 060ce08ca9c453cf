"""Fast encoding and decoding of DBC messages whose signals are little-endian integers.

cantools interprets every signal on every call, several times the work of the bit fields
below for the rig's 3-signal command frame (``bench/bench_bitcodec.py`` measures both side
by side; the figures are in ``docs/benchmarks.md``). At the rig's 2,400 frames/s either is
a small share of a core, but frames are the hot path of the lockstep engine, which runs
many times faster than real time. A message whose
signals are all little-endian (Intel) integers is one little-endian integer of the frame
length, and each signal a bit field of it: :class:`IntelCodec` packs and unpacks those
fields with Python integers, using the DBC's start bits, lengths, signedness, scales and
offsets. Messages with big-endian, float or multiplexed signals stay with cantools.

:class:`IntelBatchCodec` encodes several such messages of the same signal names at once
(the simulated drivers' telemetry: one frame per channel, every telemetry period) with numpy,
each frame's bytes equal to :meth:`IntelCodec.encode`'s.

Neither codec ever puts on the wire a value other than the one it was given (to the signal's
scale): a value its bit field cannot hold (a current beyond what 16 bits of mA carry, a NaN,
an infinity) is refused with a ValueError naming the signal, as cantools refuses it, never
wrapped into the field (a set-point of 35 A would go out as -30.5 A). Data shorter than the
message is refused too (cantools' "wrong data size"): its missing bits would decode as zeros.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class _Field:
    name: str
    start: int
    length: int
    signed: bool
    scale: float
    offset: float
    minimum: float | None
    maximum: float | None
    mask: int  # (1 << length) - 1
    sign_bit: int  # 1 << (length - 1) for a signed field, else 0

    @property
    def raw_bounds(self) -> tuple[int, int]:
        """The lowest and highest raw integers the field holds."""
        return -self.sign_bit, self.mask - self.sign_bit

    @property
    def layout(self) -> tuple[int, int, int, float, float]:
        """Where and how the field is packed: start, mask, sign bit, scale, offset."""
        return (self.start, self.mask, self.sign_bit, self.scale, self.offset)


class IntelCodec:
    """Bit-field codec of one DBC message (see :meth:`supports`)."""

    def __init__(self, message) -> None:
        if not self.supports(message):
            raise ValueError(f"message {message.name} needs the general DBC codec")
        self.name = message.name
        self.length = message.length
        self.fields = [
            _Field(
                s.name,
                s.start,
                s.length,
                bool(s.is_signed),
                float(s.scale),
                float(s.offset),
                s.minimum,
                s.maximum,
                (1 << s.length) - 1,
                (1 << (s.length - 1)) if s.is_signed else 0,
            )
            for s in message.signals
        ]
        # the encoder's and decoder's layouts as plain tuples (a frame's fields in one loop)
        self._pack = tuple(
            (f.name, f.minimum, f.maximum, f.start, f.mask, *f.raw_bounds, f.scale, f.offset, f)
            for f in self.fields
        )
        self._unpack = tuple(
            (f.name, f.start, f.mask, f.sign_bit, f.scale, f.offset) for f in self.fields
        )

    @staticmethod
    def supports(message) -> bool:
        """True for a plain message: no multiplexing, only little-endian integer signals."""
        return not message.is_multiplexed() and all(
            s.byte_order == "little_endian" and not s.is_float and s.multiplexer_ids is None
            for s in message.signals
        )

    def encode(self, values: dict[str, float], strict: bool = True) -> bytes:
        """The frame data; ``strict`` checks every value against its DBC range.

        Raises
        ------
        ValueError
            Naming the signal: a value outside its DBC range (``strict``), or one its bit
            field cannot hold (always: beyond the field, NaN, infinite).
        """
        frame = 0
        for name, lo, hi, start, mask, lowest, highest, scale, offset, f in self._pack:
            value = values[name]
            if strict and not (
                (lo is None or value >= lo) and (hi is None or value <= hi)
            ):  # (a NaN is outside every range)
                raise ValueError(
                    f"{self.name}.{name} = {value} outside its DBC range [{lo}, {hi}]"
                )
            try:
                raw = round((value - offset) / scale)
            except (ValueError, OverflowError, TypeError):  # a NaN, an infinity
                raise _refusal(f"{self.name}.{name}", value, f.layout) from None
            if not lowest <= raw <= highest:
                raise _refusal(f"{self.name}.{name}", value, f.layout)
            frame |= (raw & mask) << start
        return frame.to_bytes(self.length, "little")

    def decode(self, data: bytes) -> dict[str, float]:
        """Signal values (scaled, SI) of the frame data.

        Raises
        ------
        ValueError
            If ``data`` is shorter than the message (as cantools refuses it).
        """
        if len(data) < self.length:
            raise ValueError(f"{self.name}: {len(data)} data bytes, the DBC defines {self.length}")
        # (bytes past the message's length, if any, land above every field: ignored, as
        # cantools ignores them)
        frame = int.from_bytes(data, "little")
        out = {}
        for name, start, mask, sign_bit, scale, offset in self._unpack:
            raw = (frame >> start) & mask
            if raw & sign_bit:
                raw -= mask + 1
            out[name] = raw * scale + offset
        return out


class IntelBatchCodec:
    """Encoder of several plain messages with the same signal names at once (one frame each).

    Each signal's start bit, length, scale and offset may differ from message to message.
    Frames of up to 8 bytes whose fields stay below bit 63 (a classic CAN frame) are
    supported (:meth:`supports`)."""

    def __init__(self, messages: Sequence) -> None:
        if not self.supports(messages):
            raise ValueError(
                "messages need the one-by-one codec (IntelCodec): not all plain, of one"
                " set of signal names and of up to 8 bytes"
            )
        codecs = [IntelCodec(m) for m in messages]
        self.names = tuple(f.name for f in codecs[0].fields)
        self.lengths = [c.length for c in codecs]
        self._fields = []
        for name in self.names:
            fields = [next(f for f in c.fields if f.name == name) for c in codecs]
            first = fields[0]
            # one layout in every message: a value the same in every frame is packed once
            same = all(f.layout == first.layout for f in fields)
            layout = [f.layout for f in fields]
            self._fields.append((name, first if same else None, layout))

    @staticmethod
    def supports(messages: Sequence) -> bool:
        """True for plain messages (:meth:`IntelCodec.supports`) of one set of signal names,
        each at most 8 bytes long with every field below bit 63."""
        if not messages or not all(IntelCodec.supports(m) for m in messages):
            return False
        names = {s.name for s in messages[0].signals}
        return all(
            {s.name for s in m.signals} == names
            and m.length <= 8
            and all(s.start + s.length <= 63 for s in m.signals)
            for m in messages
        )

    def encode(self, values: Mapping[str, object]) -> list[bytes]:
        """The frames' data, one per message, each equal to ``IntelCodec.encode(values,
        strict=False)`` of its message; ``values`` maps each signal name to one value per
        message (a sequence or array) or to one value for all. Values are not checked
        against their DBC ranges (the caller keeps them in range); a value its bit field
        cannot hold is refused (ValueError), never wrapped."""
        n = len(self.lengths)
        common = 0  # the fields given one value, packed once
        columns = []
        for name, same, layout in self._fields:
            value = values[name]
            if np.ndim(value) == 0:
                column = [float(value)] * n
            else:
                column = value.tolist() if isinstance(value, np.ndarray) else list(value)
                if len(column) != n:
                    raise ValueError(f"{name}: {len(column)} values for {n} messages")
            if same is not None and column.count(column[0]) == n:
                # one layout and one value (a status bit, the counter): packed once
                raw = _raw(name, float(column[0]), same.layout)
                common |= (raw & same.mask) << same.start
            else:
                columns.append((name, column, layout))
        out = []
        for i, length in enumerate(self.lengths):
            frame = common
            for name, column, layout in columns:
                start, mask, sign_bit, scale, offset = layout[i]
                try:
                    raw = round((column[i] - offset) / scale)
                except (ValueError, OverflowError, TypeError):  # a NaN, an infinity
                    raise _refusal(name, column[i], layout[i]) from None
                if not -sign_bit <= raw <= mask - sign_bit:
                    raise _refusal(name, column[i], layout[i])
                frame |= (raw & mask) << start
            out.append(frame.to_bytes(length, "little"))
        return out


def _raw(name: str, value: float, layout: tuple[int, int, int, float, float]) -> int:
    """The raw integer of a signal value in the field of ``layout`` (:attr:`_Field.layout`);
    ValueError (:func:`_refusal`) for a value the field cannot hold."""
    _, mask, sign_bit, scale, offset = layout
    try:
        raw = round((value - offset) / scale)
    except (ValueError, OverflowError, TypeError):
        raise _refusal(name, value, layout) from None
    if not -sign_bit <= raw <= mask - sign_bit:
        raise _refusal(name, value, layout)
    return raw


def _refusal(name: str, value: object, layout: tuple[int, int, int, float, float]) -> ValueError:
    """The error for a value of signal ``name`` its field cannot hold: a NaN, an infinity or
    one beyond the field's raw range, which masking would wrap to another value."""
    _, mask, sign_bit, scale, offset = layout
    if not isinstance(value, int | float) or not math.isfinite(value):
        return ValueError(f"{name} = {value}: not a finite number")
    lo, hi = -sign_bit * scale + offset, (mask - sign_bit) * scale + offset
    return ValueError(
        f"{name} = {value}: beyond what its {mask.bit_length()}-bit field holds"
        f" [{lo:.12g}, {hi:.12g}]"
    )

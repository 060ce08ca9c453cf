"""Fast encoding and decoding of DBC messages whose signals are little-endian integers.

cantools interprets every signal on every call: about 5 us to encode the rig's 3-signal
command frame and 1.7 us to decode it on the development VM, against 0.8 and 0.7 us here
(``bench/bench_bitcodec.py`` measures both side by side). At the rig's 2,400 frames/s that is
2-3 % of a core for cantools, under 0.6 % for this codec: little on the rig, but frames are
the hot path of the lockstep engine, which runs many times faster than real time. A message whose
signals are all little-endian (Intel) integers is one little-endian integer of the frame
length, and each signal a bit field of it: :class:`IntelCodec` packs and unpacks those
fields with Python integers, using the DBC's start bits, lengths, signedness, scales and
offsets. Messages with big-endian, float or multiplexed signals stay with cantools.
"""

from __future__ import annotations

from dataclasses import dataclass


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

    @staticmethod
    def supports(message) -> bool:
        """True for a plain message: no multiplexing, only little-endian integer signals."""
        return not message.is_multiplexed() and all(
            s.byte_order == "little_endian" and not s.is_float and s.multiplexer_ids is None
            for s in message.signals
        )

    def encode(self, values: dict[str, float], strict: bool = True) -> bytes:
        """The frame data; ``strict`` checks every value against its DBC range."""
        frame = 0
        for f in self.fields:
            value = values[f.name]
            if strict and (
                (f.minimum is not None and value < f.minimum)
                or (f.maximum is not None and value > f.maximum)
            ):
                raise ValueError(
                    f"{self.name}.{f.name} = {value} outside its DBC range"
                    f" [{f.minimum}, {f.maximum}]"
                )
            raw = round((value - f.offset) / f.scale)
            frame |= (raw & f.mask) << f.start
        return frame.to_bytes(self.length, "little")

    def decode(self, data: bytes) -> dict[str, float]:
        """Signal values (scaled, SI) of the frame data."""
        frame = int.from_bytes(bytes(data[: self.length]), "little")
        out = {}
        for f in self.fields:
            raw = (frame >> f.start) & f.mask
            if raw & f.sign_bit:
                raw -= f.mask + 1
            out[f.name] = raw * f.scale + f.offset
        return out

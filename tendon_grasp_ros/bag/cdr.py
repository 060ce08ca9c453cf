"""CDR (XCDR1, little endian) encoding of the rig's stream messages, as DDS sends them:
``sensor_msgs/msg/JointState``, ``geometry_msgs/msg/WrenchStamped`` and
``std_msgs/msg/Float64MultiArray`` and ``rosgraph_msgs/msg/Clock``.

The rig's nodes publish these bytes (rclpy's ``Publisher.publish`` of ``bytes``), and a
lockstep simulation records them without a DDS hop: one encoder for both engines.
``rclpy.serialization.serialize_message`` of this Jazzy build appends stray bytes when a
message holds an empty float64 sequence (a JointState carrying only ``effort``), which
readers such as rosbags reject; these encoders write exactly the bytes of the wire format
(and cost a few microseconds, a fraction of the generic path). The analysis reads the JR3
wrenches back with :func:`wrench_stamped_values`.
Alignment is counted from the end of the 4-byte encapsulation header; an empty sequence has
its count and no element padding.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

#: Encapsulation header: CDR little endian, no options.
CDR_LE_HEADER = b"\x00\x01\x00\x00"

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_DIM = struct.Struct("<II")
_SIX = struct.Struct("<6d")


def _pad(buf: bytearray, align: int) -> None:
    rem = (len(buf) - 4) % align
    if rem:
        buf += b"\x00" * (align - rem)


def _string(buf: bytearray, text: str) -> None:
    data = text.encode()
    _pad(buf, 4)
    buf += _U32.pack(len(data) + 1)
    buf += data
    buf += b"\x00"


def _float64_seq(buf: bytearray, values: Sequence[float] | bytes) -> None:
    _pad(buf, 4)
    data = values if isinstance(values, bytes) else struct.pack(f"<{len(values)}d", *values)
    buf += _U32.pack(len(data) // 8)
    if data:
        _pad(buf, 8)
        buf += data


_NAMES: dict[tuple[str, ...], bytes] = {}


def _names_block(names: tuple[str, ...]) -> bytes:
    """The encoded string sequence (count and strings) from a 4-aligned offset. A stream
    repeats its names in every message, so the block is made once per name list."""
    block = _NAMES.get(names)
    if block is None:
        buf = bytearray(CDR_LE_HEADER)
        buf += _U32.pack(len(names))
        for name in names:
            _string(buf, name)
        block = bytes(buf[len(CDR_LE_HEADER) :])
        if len(_NAMES) < 64:
            _NAMES[names] = block
    return block


def encode_joint_state(
    sec: int,
    nanosec: int,
    frame_id: str,
    names: Sequence[str],
    position: Sequence[float] | bytes = (),
    velocity: Sequence[float] | bytes = (),
    effort: Sequence[float] | bytes = (),
) -> bytes:
    """The CDR bytes of a JointState (float sequences as values or as packed ``<d`` bytes)."""
    buf = _header(sec, nanosec, frame_id)
    _pad(buf, 4)
    buf += _names_block(tuple(names))
    _float64_seq(buf, position)
    _float64_seq(buf, velocity)
    _float64_seq(buf, effort)
    return bytes(buf)


def _header(sec: int, nanosec: int, frame_id: str) -> bytearray:
    buf = bytearray(CDR_LE_HEADER)
    buf += _STAMP.pack(sec, nanosec)
    _string(buf, frame_id)
    return buf


def encode_wrench_stamped(
    sec: int, nanosec: int, frame_id: str, force: Sequence[float], torque: Sequence[float]
) -> bytes:
    """The CDR bytes of a WrenchStamped (force and torque: three values each)."""
    buf = _header(sec, nanosec, frame_id)
    _pad(buf, 8)
    buf += _SIX.pack(*force, *torque)
    return bytes(buf)


def encode_float64_multi_array(
    dims: Sequence[tuple[str, int, int]], data_offset: int, data: Sequence[float] | bytes
) -> bytes:
    """The CDR bytes of a Float64MultiArray: ``dims`` as (label, size, stride) rows."""
    buf = bytearray(CDR_LE_HEADER)
    buf += _U32.pack(len(dims))
    for label, size, stride in dims:
        _string(buf, label)
        _pad(buf, 4)
        buf += _DIM.pack(size, stride)
    _pad(buf, 4)
    buf += _U32.pack(data_offset)
    _float64_seq(buf, data)
    return bytes(buf)


def encode_clock(sec: int, nanosec: int) -> bytes:
    """The CDR bytes of a ``rosgraph_msgs/Clock``."""
    return CDR_LE_HEADER + _STAMP.pack(sec, nanosec)


def wrench_stamped_values(data: bytes) -> tuple[float, ...]:
    """(fx, fy, fz, tx, ty, tz) of a CDR ``geometry_msgs/WrenchStamped`` (little endian).

    The layout after the 4-byte encapsulation header: stamp (int32 sec, uint32 nanosec),
    frame_id (uint32 length with its NUL, the bytes), padding to 8 bytes, six float64.
    """
    if data[1] != 1:  # CDR_LE is 0x0001; anything else goes through the generic decoder
        raise ValueError("not little-endian CDR")
    (n,) = struct.unpack_from("<I", data, 12)
    offset = 16 + n
    offset += -(offset - 4) % 8
    return struct.unpack_from("<6d", data, offset)


def header_stamp_s(data: bytes) -> float:
    """The header stamp (s) of a CDR message that begins with a ``std_msgs/Header``."""
    sec, nanosec = _STAMP.unpack_from(data, 4)
    return sec + nanosec * 1e-9


def header_stamp_ns(data: bytes) -> int:
    """The header stamp (whole ns) of a CDR message that begins with a ``std_msgs/Header``."""
    sec, nanosec = _STAMP.unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec


def string_value(data: bytes) -> str:
    """The text of a CDR ``std_msgs/String``."""
    (n,) = _U32.unpack_from(data, 4)
    return data[8 : 8 + n].rstrip(b"\0").decode()


def _skip_string(data: bytes, pos: int) -> int:
    pos += -(pos - 4) % 4
    (n,) = _U32.unpack_from(data, pos)
    return pos + 4 + n


def _float64_values(data: bytes, pos: int) -> tuple[tuple[float, ...], int]:
    pos += -(pos - 4) % 4
    (count,) = _U32.unpack_from(data, pos)
    pos += 4
    if not count:
        return (), pos
    pos += -(pos - 4) % 8
    return struct.unpack_from(f"<{count}d", data, pos), pos + 8 * count


def joint_state_values(data: bytes) -> tuple[float, tuple[str, ...], tuple[float, ...]]:
    """(stamp_s, names, efforts) of a CDR ``sensor_msgs/JointState`` (little endian)."""
    if data[1] != 1:
        raise ValueError("not little-endian CDR")
    stamp = header_stamp_s(data)
    pos = _skip_string(data, 12)
    pos += -(pos - 4) % 4
    (count,) = _U32.unpack_from(data, pos)
    pos += 4
    names = []
    for _ in range(count):
        pos += -(pos - 4) % 4
        (n,) = _U32.unpack_from(data, pos)
        names.append(data[pos + 4 : pos + 3 + n].decode())
        pos += 4 + n
    _, pos = _float64_values(data, pos)  # position
    _, pos = _float64_values(data, pos)  # velocity
    effort, _ = _float64_values(data, pos)
    return stamp, tuple(names), effort

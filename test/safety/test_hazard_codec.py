"""Property-based hazard tests of the CAN codec: every encoder and decoder of
:class:`RigProtocol` and of the bit-field codecs against cantools' own encoding and decoding
of the same DBC, over each signal's whole range.

In range, the bytes and the values are cantools' (to the signal's scale). A value the bit
field cannot hold (beyond the DBC range of a current set-point, beyond the field, NaN,
infinite) is refused with a ValueError naming the signal, never wrapped to another value on
the wire; telemetry of ``encode_telemetry_frames`` is clamped to its range instead, as that
method documents. Any payload of 0-8 bytes decodes to cantools' values or is refused with a
ValueError naming the message (cantools refuses the same ones).

Besides the rig's DBC (every message on the bit-field codec), a variant puts channel 0's
current set-point and tension, the bus control counter and the heartbeat big-endian, so
those messages take the general (cantools) path of :class:`RigProtocol`; and a variant with
a 12-bit current set-point (2.047 A at 1 mA) under the DBC range of 10 A checks that a
command the field cannot hold is refused, not wrapped (3 A would go out as -1.096 A).
"""

from __future__ import annotations

import math
from pathlib import Path

import can
import cantools
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tendon_grasp_ros.common.paths import config_dir
from tendon_grasp_ros.hardware.bitcodec import IntelBatchCodec, IntelCodec
from tendon_grasp_ros.hardware.protocol import RigProtocol

DBC = config_dir() / "tendon_rig.dbc"
SETTINGS = settings(max_examples=50, deadline=None, derandomize=True)
CHANNELS = st.integers(0, 11)
COUNTERS = st.integers(-(10**20), 10**20)  # any int: the counters roll over
SETPOINT = ' SG_ CurrentSetpoint : 0|16@1- (0.001,0) [-10|10] "A" MOTOR_ARRAY'
TENSION = ' SG_ Tension : 0|16@1- (0.002,0) [-65.536|65.534] "N" HOST'
HEARTBEAT_COUNTER = ' SG_ Counter : 0|8@1+ (1,0) [0|255] "" MOTOR_ARRAY'
BUS_COUNTER = ' SG_ Counter : 4|4@1+ (1,0) [0|15] "" MOTOR_ARRAY'
#: the DBC's text edits of each variant: (text, its replacement, how many: -1 all)
VARIANTS = {
    "bitcodec": [],
    "general": [
        (SETPOINT, SETPOINT.replace("0|16@1-", "7|16@0-"), 1),
        (TENSION, TENSION.replace("0|16@1-", "7|16@0-"), 1),
        (HEARTBEAT_COUNTER, HEARTBEAT_COUNTER.replace("0|8@1+", "7|8@0+"), 1),
        (BUS_COUNTER, BUS_COUNTER.replace("4|4@1+", "7|4@0+"), 1),
    ],
}
#: a 12-bit set-point on every channel, channel 0's big-endian (the general path)
NARROW = [
    (SETPOINT, SETPOINT.replace("0|16@1-", "7|12@0-"), 1),
    (SETPOINT, SETPOINT.replace("0|16@1-", "0|12@1-"), -1),
]
DECODE_ERRORS = (cantools.database.DecodeError,)
#: what cantools raises for a value it will not encode
ENCODE_ERRORS = (cantools.database.EncodeError, ValueError, OverflowError)


def variant(tmp: Path, name: str, edits: list[tuple[str, str, int]]) -> RigProtocol:
    text = DBC.read_text()
    for old, new, count in edits:
        assert old in text, old
        text = text.replace(old, new, count)
    path = tmp / f"{name}.dbc"
    path.write_text(text)
    return RigProtocol(path)


@pytest.fixture(scope="module", params=list(VARIANTS))
def proto(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> RigProtocol:
    p = variant(tmp_path_factory.mktemp("dbc"), request.param, VARIANTS[request.param])
    general = {m.name for m in p.db.messages if m.frame_id not in p._fast}
    if request.param == "general":
        assert general == {"MotorCommand_00", "MotorTelemetry_00", "Heartbeat", "BusControl"}
    else:
        assert not general
    return p


@pytest.fixture(scope="module")
def narrow(tmp_path_factory: pytest.TempPathFactory) -> RigProtocol:
    return variant(tmp_path_factory.mktemp("dbc"), "narrow", NARROW)


def signal(message: cantools.database.Message, name: str) -> cantools.database.Signal:
    return message.get_signal_by_name(name)


def in_range(sig: cantools.database.Signal) -> st.SearchStrategy[float]:
    """Any value of the signal's DBC range."""
    return st.floats(min_value=sig.minimum, max_value=sig.maximum, allow_nan=False)


def beyond(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Any value outside ``[lo, hi]``: beyond either end, huge, infinite, NaN."""
    return st.one_of(
        st.floats(min_value=hi, exclude_min=True),
        st.floats(max_value=lo, exclude_max=True),
        st.just(math.nan),
    )


def field_bounds(sig: cantools.database.Signal) -> tuple[float, float]:
    """The lowest and highest values the signal's bit field holds."""
    span = 1 << sig.length
    lo_raw, hi_raw = (-span // 2, span // 2 - 1) if sig.is_signed else (0, span - 1)
    return lo_raw * sig.scale + sig.offset, hi_raw * sig.scale + sig.offset


def beyond_field(sig: cantools.database.Signal) -> st.SearchStrategy[float]:
    """A value the signal's bit field cannot hold: more than a step beyond it, or not a
    number (one within half a step rounds into the field)."""
    lo, hi = field_bounds(sig)
    return beyond(lo - sig.scale, hi + sig.scale)


def as_floats(values: dict) -> dict[str, float]:
    return {k: float(v) for k, v in values.items()}


def assert_decodes_as_cantools(proto: RigProtocol, frame: can.Message) -> None:
    message = proto.db.get_message_by_frame_id(frame.arbitration_id)
    ours = proto.decode(frame).signals
    assert ours == as_floats(message.decode(bytes(frame.data), decode_choices=False))


# -- commands -------------------------------------------------------------------------------
@SETTINGS
@given(channel=CHANNELS, data=st.data(), enable=st.booleans(), counter=COUNTERS)
def test_a_command_in_range_is_encoded_and_decoded_as_cantools_does(
    proto: RigProtocol, channel: int, data: st.DataObject, enable: bool, counter: int
) -> None:
    message = proto.command[channel]
    sig = signal(message, "CurrentSetpoint")
    current = data.draw(in_range(sig), label="current_a")
    frame = proto.encode_command(channel, current, enable, counter)
    expected = message.encode(
        {"CurrentSetpoint": current, "Enable": int(enable), "Counter": counter % 256}
    )
    assert (frame.arbitration_id, frame.is_extended_id) == (message.frame_id, False)
    assert bytes(frame.data) == expected
    assert_decodes_as_cantools(proto, frame)
    back = proto.decode(frame).signals
    assert abs(back["CurrentSetpoint"] - current) <= sig.scale / 2 + 1e-12
    assert back["Enable"] == enable and back["Counter"] == counter % 256


@SETTINGS
@given(channel=CHANNELS, data=st.data())
def test_a_command_beyond_its_range_never_reaches_the_wire(
    proto: RigProtocol, channel: int, data: st.DataObject
) -> None:
    sig = signal(proto.command[channel], "CurrentSetpoint")
    current = data.draw(beyond(sig.minimum, sig.maximum), label="current_a")
    with pytest.raises(ValueError, match=r"current set-point .* outside the DBC range"):
        proto.encode_command(channel, current, True, 0)
    if not sig.minimum - sig.scale <= current <= sig.maximum + sig.scale:
        with pytest.raises(ENCODE_ERRORS):  # cantools refuses it too (it lets 1e-6 step by)
            proto.command[channel].encode({"CurrentSetpoint": current, "Enable": 1, "Counter": 0})


@SETTINGS
@given(channel=CHANNELS, data=st.data())
def test_a_command_its_field_cannot_hold_is_refused_not_wrapped(
    narrow: RigProtocol, channel: int, data: st.DataObject
) -> None:
    """The DBC allows 10 A, 12 bits hold 2.047 A: in the DBC range but beyond the field, a
    set-point is refused (on the bit-field codec as on cantools' path of channel 0)."""
    message = narrow.command[channel]
    sig = signal(message, "CurrentSetpoint")
    lo, hi = field_bounds(sig)
    assert (lo, hi) == (pytest.approx(-2.048), pytest.approx(2.047))
    current = data.draw(
        st.one_of(
            st.floats(min_value=hi + sig.scale, max_value=sig.maximum),
            st.floats(min_value=sig.minimum, max_value=lo - sig.scale),
        ),
        label="current_a",
    )
    with pytest.raises(ValueError, match="CurrentSetpoint"):
        narrow.encode_command(channel, current, True, 0)
    with pytest.raises(ENCODE_ERRORS):
        message.encode({"CurrentSetpoint": current, "Enable": 1, "Counter": 0})
    inside = data.draw(st.floats(min_value=lo, max_value=hi), label="inside_a")
    frame = narrow.encode_command(channel, inside, False, 3)
    assert bytes(frame.data) == message.encode(
        {"CurrentSetpoint": inside, "Enable": 0, "Counter": 3}
    )
    assert_decodes_as_cantools(narrow, frame)


def test_three_amperes_on_a_twelve_bit_field_is_refused(narrow: RigProtocol) -> None:
    """The case the bit-field codec used to wrap: raw 3000 masked to 12 bits reads -1096."""
    for channel in (0, 5):  # the general path, the bit-field codec
        with pytest.raises(ValueError, match=r"CurrentSetpoint.*3\.0"):
            narrow.encode_command(channel, 3.0, True, 0)


# -- bus control and heartbeat --------------------------------------------------------------
@SETTINGS
@given(enable_all=st.booleans(), estop=st.booleans(), counter=COUNTERS)
def test_bus_control_and_heartbeat_are_encoded_as_cantools_does(
    proto: RigProtocol, enable_all: bool, estop: bool, counter: int
) -> None:
    frame = proto.encode_bus_control(enable_all, estop, counter)
    expected = proto.bus_control.encode(
        {"EnableAll": int(enable_all), "EStop": int(estop), "Counter": counter % 16}
    )
    assert frame.arbitration_id == proto.bus_control.frame_id and bytes(frame.data) == expected
    assert_decodes_as_cantools(proto, frame)
    assert proto.decode(frame).signals["EStop"] == estop
    frame = proto.encode_heartbeat(counter)
    assert bytes(frame.data) == proto.heartbeat.encode({"Counter": counter % 256})
    assert_decodes_as_cantools(proto, frame)


# -- telemetry ------------------------------------------------------------------------------
STATUS = ("Enabled", "WatchdogTripped", "EStopActive", "Overspeed", "LoadCellStale")


@SETTINGS
@given(
    channel=CHANNELS,
    data=st.data(),
    status=st.fixed_dictionaries({n: st.booleans() for n in STATUS}),
    counter=COUNTERS,
)
def test_telemetry_in_range_is_encoded_and_decoded_as_cantools_does(
    proto: RigProtocol, channel: int, data: st.DataObject, status: dict, counter: int
) -> None:
    message = proto.telemetry[channel]
    tension = data.draw(in_range(signal(message, "Tension")), label="tension_n")
    current = data.draw(in_range(signal(message, "MotorCurrent")), label="current_a")
    frame = proto.encode_telemetry(channel, tension, current, status, counter)
    values = {"Tension": tension, "MotorCurrent": current, "Counter": counter % 256}
    values.update({n: int(v) for n, v in status.items()})
    assert bytes(frame.data) == message.encode(values)
    assert_decodes_as_cantools(proto, frame)


@SETTINGS
@given(channel=CHANNELS, data=st.data(), which=st.sampled_from(["Tension", "MotorCurrent"]))
def test_telemetry_its_field_cannot_hold_is_refused(
    proto: RigProtocol, channel: int, data: st.DataObject, which: str
) -> None:
    values = {"Tension": 1.0, "MotorCurrent": 0.5}
    values[which] = data.draw(beyond_field(signal(proto.telemetry[channel], which)))
    with pytest.raises(ValueError, match=which):
        proto.encode_telemetry(channel, values["Tension"], values["MotorCurrent"], {}, 0)


ANY_FLOAT = st.floats(allow_nan=False)  # huge and infinite included


@SETTINGS
@given(
    tension=st.lists(ANY_FLOAT, min_size=12, max_size=12),
    current=st.lists(ANY_FLOAT, min_size=12, max_size=12),
    enabled=st.lists(st.booleans(), min_size=12, max_size=12),
    estop=st.booleans(),
    counters=st.lists(COUNTERS, min_size=12, max_size=12),
)
def test_telemetry_frames_are_clamped_to_their_ranges_as_documented(
    proto: RigProtocol,
    tension: list[float],
    current: list[float],
    enabled: list[bool],
    estop: bool,
    counters: list[int],
) -> None:
    """encode_telemetry_frames limits tension and current to their signals' ranges (a
    reading beyond reads as the range's end): each frame is cantools' of the clamped
    values, never a wrapped one."""
    channels = list(range(12))
    status = {"Enabled": np.array(enabled), "EStopActive": estop}
    frames = proto.encode_telemetry_frames(
        channels, np.array(tension), np.array(current), status, np.array(counters, dtype=object)
    )
    for ch, frame in zip(channels, frames, strict=True):
        message = proto.telemetry[ch]
        t, i = signal(message, "Tension"), signal(message, "MotorCurrent")
        values = {
            "Tension": min(max(tension[ch], t.minimum), t.maximum),
            "MotorCurrent": min(max(current[ch], i.minimum), i.maximum),
            "Counter": counters[ch] % 256,
            "Enabled": int(enabled[ch]),
            "WatchdogTripped": 0,
            "EStopActive": int(estop),
            "Overspeed": 0,
            "LoadCellStale": 0,
        }
        assert frame.arbitration_id == message.frame_id
        assert bytes(frame.data) == message.encode(values), ch
        assert_decodes_as_cantools(proto, frame)


@SETTINGS
@given(channel=CHANNELS, which=st.sampled_from(["tension", "current"]))
def test_telemetry_frames_refuse_a_nan(proto: RigProtocol, channel: int, which: str) -> None:
    tension, current = np.ones(12), np.ones(12)
    (tension if which == "tension" else current)[channel] = math.nan
    with pytest.raises(ValueError, match="nan"):
        proto.encode_telemetry_frames(range(12), tension, current, {}, np.zeros(12, dtype=int))


# -- decoding -------------------------------------------------------------------------------
@SETTINGS
@given(data=st.data(), payload=st.binary(max_size=8))
def test_any_payload_decodes_as_cantools_or_is_refused(
    proto: RigProtocol, data: st.DataObject, payload: bytes
) -> None:
    """Any 0-8 bytes under any of the DBC's IDs: cantools' values, or (where cantools
    refuses the data size) a ValueError naming the message; never zeros for missing bits."""
    message = data.draw(st.sampled_from(proto.db.messages), label="message")
    frame = can.Message(arbitration_id=message.frame_id, data=payload, is_extended_id=False)
    try:
        expected = as_floats(message.decode(payload, decode_choices=False))
    except DECODE_ERRORS:
        expected = None
    if expected is None:
        with pytest.raises(ValueError, match=f"{message.name}: .*{len(payload)} data bytes"):
            proto.decode(frame)
    else:
        decoded = proto.decode(frame)
        assert decoded.signals == expected
        assert decoded.kind in {"command", "telemetry", "bus_control", "heartbeat"}
    assert (len(payload) < message.length) == (expected is None)


@SETTINGS
@given(frame_id=st.integers(0, 0x7FF), payload=st.binary(max_size=8))
def test_a_frame_of_no_message_of_the_dbc_is_not_decoded(
    proto: RigProtocol, frame_id: int, payload: bytes
) -> None:
    frame = can.Message(arbitration_id=frame_id, data=payload, is_extended_id=False)
    if frame_id in {m.frame_id for m in proto.db.messages}:
        return
    assert proto.decode(frame) is None


# -- the bit-field codecs themselves --------------------------------------------------------
DB = cantools.database.load_file(str(DBC))
TELEMETRY = [m for m in DB.messages if m.name.startswith("MotorTelemetry_")]


def values_in_range(data: st.DataObject, message: cantools.database.Message) -> dict:
    return {s.name: data.draw(in_range(s), label=s.name) for s in message.signals}


@SETTINGS
@given(data=st.data(), message=st.sampled_from(DB.messages), strict=st.booleans())
def test_the_bit_codec_encodes_every_message_as_cantools_does(
    data: st.DataObject, message: cantools.database.Message, strict: bool
) -> None:
    values = values_in_range(data, message)
    codec = IntelCodec(message)
    assert codec.encode(values, strict) == message.encode(values, strict=strict)
    payload = data.draw(st.binary(max_size=8), label="payload")
    if len(payload) < message.length:
        with pytest.raises(DECODE_ERRORS):
            message.decode(payload)
        with pytest.raises(ValueError, match=f"{message.name}: {len(payload)} data bytes"):
            codec.decode(payload)
    else:
        assert codec.decode(payload) == as_floats(message.decode(payload, decode_choices=False))


@SETTINGS
@given(data=st.data(), message=st.sampled_from(DB.messages), strict=st.booleans())
def test_the_bit_codec_refuses_what_a_field_cannot_hold(
    data: st.DataObject, message: cantools.database.Message, strict: bool
) -> None:
    """Strict or not (the telemetry encoder skips the range check), a value beyond the
    field or not a number is refused, as cantools refuses it; never masked into the field."""
    values = values_in_range(data, message)
    sig = data.draw(st.sampled_from(message.signals), label="signal")
    values[sig.name] = data.draw(beyond_field(sig), label="beyond")
    with pytest.raises(ValueError, match=f"{message.name}.{sig.name} = "):
        IntelCodec(message).encode(values, strict)
    with pytest.raises(ENCODE_ERRORS):
        message.encode(values, strict=strict)


@SETTINGS
@given(data=st.data())
def test_the_batch_codec_encodes_as_cantools_and_refuses_what_a_field_cannot_hold(
    data: st.DataObject,
) -> None:
    batch = IntelBatchCodec(TELEMETRY)
    rows = [values_in_range(data, m) for m in TELEMETRY]
    columns = {name: np.array([r[name] for r in rows]) for name in batch.names}
    assert batch.encode(columns) == [m.encode(r) for m, r in zip(TELEMETRY, rows, strict=True)]
    name = data.draw(st.sampled_from(batch.names), label="signal")
    sig = signal(TELEMETRY[0], name)
    bad = data.draw(beyond_field(sig), label="beyond")
    one = data.draw(st.booleans(), label="given once")
    if one:  # one value for every frame: packed once
        columns[name] = bad
    else:
        columns[name] = columns[name].astype(float)
        columns[name][data.draw(st.integers(0, 11), label="channel")] = bad
    with pytest.raises(ValueError, match=f"{name} = "):
        batch.encode(columns)

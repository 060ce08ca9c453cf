"""The bit-field codec agrees with cantools on every frame of the rig's DBC."""

import cantools
import numpy as np
import pytest

from tendon_grasp_ros.common.paths import config_file
from tendon_grasp_ros.hardware.bitcodec import IntelBatchCodec, IntelCodec

DB = cantools.database.load_file(str(config_file("tendon_rig.dbc")))


@pytest.mark.parametrize("message", DB.messages, ids=lambda m: m.name)
def test_encode_and_decode_match_cantools(message):
    codec = IntelCodec(message)
    rng = np.random.default_rng(message.frame_id)
    for _ in range(200):
        values = {}
        for s in message.signals:
            lo, hi = s.minimum, s.maximum
            raw = int(
                rng.integers(
                    round((lo - s.offset) / s.scale), round((hi - s.offset) / s.scale) + 1
                )
            )
            values[s.name] = raw * s.scale + s.offset
        assert codec.encode(values) == message.encode(values)
        data = bytes(rng.integers(0, 256, message.length, dtype=np.uint8))
        ours, theirs = codec.decode(data), message.decode(data, decode_choices=False)
        assert ours.keys() == theirs.keys()
        assert all(ours[k] == pytest.approx(theirs[k], abs=1e-12) for k in ours)


def test_out_of_range_value_is_refused():
    message = DB.get_message_by_name("MotorCommand_00")
    values = {"CurrentSetpoint": 99.0, "Enable": 1, "Counter": 0}
    with pytest.raises(ValueError, match="CurrentSetpoint"):
        IntelCodec(message).encode(values)


def test_big_endian_messages_stay_with_cantools():
    db = cantools.database.load_string(
        'VERSION ""\nBO_ 1 M: 2 X\n SG_ S : 7|16@0+ (1,0) [0|65535] "" Y\n', "dbc"
    )
    assert not IntelCodec.supports(db.messages[0])
    with pytest.raises(ValueError, match="general DBC codec"):
        IntelCodec(db.messages[0])


TELEMETRY = [m for m in DB.messages if m.name.startswith("MotorTelemetry_")]


def random_values(message, rng):
    """One in-range value per signal of ``message``, on its raw grid."""
    values = {}
    for s in message.signals:
        lo = round((s.minimum - s.offset) / s.scale)
        hi = round((s.maximum - s.offset) / s.scale)
        values[s.name] = int(rng.integers(lo, hi + 1)) * s.scale + s.offset
    return values


def test_batch_encoding_equals_one_by_one():
    """Every frame of a batch is the bytes cantools encodes for its message, with per-message
    values, with values shared by all (packed once) and with columns that happen to agree."""
    batch = IntelBatchCodec(TELEMETRY)
    rng = np.random.default_rng(7)
    for trial in range(100):
        rows = [random_values(m, rng) for m in TELEMETRY]
        columns = {name: np.array([r[name] for r in rows]) for name in batch.names}
        if trial % 3 == 1:  # a status bit and the counter given once, for every frame
            columns["Enabled"], columns["Counter"] = True, 9
            for r in rows:
                r["Enabled"], r["Counter"] = 1, 9
        if trial % 3 == 2:  # a column whose values agree is packed once too
            columns["Tension"] = np.full(len(rows), rows[0]["Tension"])
            for r in rows:
                r["Tension"] = rows[0]["Tension"]
        data = batch.encode(columns)
        assert data == [m.encode(r) for m, r in zip(TELEMETRY, rows, strict=True)]


def test_batch_encoding_rounds_off_grid_values_as_the_one_by_one_codec():
    """Values between raw steps (a tension of 5.0011 N on a 2 mN grid, halves included) round
    to the same raw integers as IntelCodec (round half to even)."""
    batch = IntelBatchCodec(TELEMETRY)
    one = [IntelCodec(m) for m in TELEMETRY]
    rng = np.random.default_rng(3)
    n = len(TELEMETRY)
    for _ in range(50):
        values = {
            "Tension": rng.uniform(0.0, 60.0, n).round(4),
            "MotorCurrent": rng.uniform(-2.0, 2.0, n).round(4),
            "Counter": rng.integers(0, 256, n),
        }
        values["Tension"][:3] = [0.001, 0.003, 5.005]  # halves of the 2 mN step
        for name in batch.names:
            values.setdefault(name, rng.integers(0, 2, n).astype(bool))
        rows = [{k: v[i].item() for k, v in values.items()} for i in range(n)]
        assert batch.encode(values) == [c.encode(r, strict=False) for c, r in zip(one, rows)]


def test_batch_encoding_refuses_a_nan_naming_the_signal():
    batch = IntelBatchCodec(TELEMETRY)
    values = {name: np.zeros(len(TELEMETRY)) for name in batch.names}
    values["Tension"][4] = np.nan
    with pytest.raises(ValueError, match="Tension = nan: not a finite number"):
        batch.encode(values)
    values["Tension"] = np.nan  # given once
    with pytest.raises(ValueError, match="Tension = nan"):
        batch.encode(values)
    values["Tension"] = np.zeros(3)
    with pytest.raises(ValueError, match="Tension: 3 values for 12 messages"):
        batch.encode(values)


def test_batch_codec_needs_one_set_of_signal_names():
    command = DB.get_message_by_name("MotorCommand_00")
    assert not IntelBatchCodec.supports([TELEMETRY[0], command])
    with pytest.raises(ValueError, match="one-by-one codec"):
        IntelBatchCodec([TELEMETRY[0], command])
    assert IntelBatchCodec.supports(TELEMETRY)

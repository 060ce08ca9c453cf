"""The DBC protocol: round trips of every frame, frame layout, and config validation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tendon_grasp_ros.common.errors import ConfigError
from tendon_grasp_ros.common.paths import config_dir
from tendon_grasp_ros.hardware.protocol import RigProtocol
from tendon_grasp_ros.hardware.rig_config import load_rig_config

DBC = config_dir() / "tendon_rig.dbc"
#: Half the least significant bit of the scaled signals (A and N).
CURRENT_LSB_A = 0.001
TENSION_LSB_N = 0.002


@pytest.fixture(scope="module")
def proto() -> RigProtocol:
    return RigProtocol(DBC)


def test_dbc_defines_twelve_channels_with_documented_ids(proto: RigProtocol) -> None:
    assert proto.channel_count == 12
    for ch in range(12):
        assert proto.command[ch].frame_id == 0x100 + ch
        assert proto.telemetry[ch].frame_id == 0x180 + ch
    ids = [m.frame_id for m in proto.db.messages]
    assert len(ids) == len(set(ids)) == 26


@pytest.mark.parametrize("channel", range(12))
def test_command_round_trip(proto: RigProtocol, channel: int) -> None:
    current = -2.5 + 0.437 * channel
    frame = proto.encode_command(channel, current, True, 300 + channel)
    d = proto.decode(frame)
    assert (d.kind, d.channel) == ("command", channel)
    assert d.signals["CurrentSetpoint"] == pytest.approx(current, abs=CURRENT_LSB_A / 2)
    assert d.signals["Enable"] == 1
    assert d.signals["Counter"] == (300 + channel) % 256


@pytest.mark.parametrize("channel", range(12))
def test_telemetry_round_trip(proto: RigProtocol, channel: int) -> None:
    status = {
        "Enabled": channel % 2 == 0,
        "WatchdogTripped": channel % 3 == 0,
        "EStopActive": channel % 4 == 0,
        "Overspeed": channel % 5 == 0,
        "LoadCellStale": channel % 2 == 1,
    }
    tension = 0.3 + 3.7 * channel
    frame = proto.encode_telemetry(channel, tension, 1.234 - channel / 10, status, channel)
    d = proto.decode(frame)
    assert (d.kind, d.channel) == ("telemetry", channel)
    assert d.signals["Tension"] == pytest.approx(tension, abs=TENSION_LSB_N / 2)
    assert d.signals["MotorCurrent"] == pytest.approx(1.234 - channel / 10, abs=CURRENT_LSB_A / 2)
    for name, value in status.items():
        assert d.signals[name] == float(value)
    assert d.signals["Counter"] == channel


def test_bus_control_and_heartbeat_round_trip(proto: RigProtocol) -> None:
    d = proto.decode(proto.encode_bus_control(True, False, 17))
    assert d.kind == "bus_control" and d.channel is None
    assert (d.signals["EnableAll"], d.signals["EStop"], d.signals["Counter"]) == (1, 0, 1)
    d = proto.decode(proto.encode_bus_control(False, True, 3))
    assert (d.signals["EnableAll"], d.signals["EStop"]) == (0, 1)
    d = proto.decode(proto.encode_heartbeat(513))
    assert d.kind == "heartbeat" and d.signals["Counter"] == 513 % 256


def test_unknown_frame_decodes_to_none(proto: RigProtocol) -> None:
    import can

    assert proto.decode(can.Message(arbitration_id=0x7FF, data=b"\0")) is None


def test_out_of_range_inputs_are_refused(proto: RigProtocol) -> None:
    with pytest.raises(ValueError, match="outside the DBC range"):
        proto.encode_command(0, 12.0, True, 0)
    with pytest.raises(ValueError, match="channel 12 not in the DBC"):
        proto.encode_command(12, 0.0, True, 0)
    assert proto.clip_tension_n(0, 1e6) == pytest.approx(65.534)


def test_missing_telemetry_message_names_it(tmp_path: Path) -> None:
    text = DBC.read_text().replace("MotorTelemetry_05", "SomethingElse_05")
    bad = tmp_path / "bad.dbc"
    bad.write_text(text)
    with pytest.raises(ConfigError, match="MotorTelemetry_05"):
        RigProtocol(bad)


STALE_LINE = ' SG_ LoadCellStale : 36|1@1+ (1,0) [0|1] "" HOST\n'


def _without_stale_bit(text: str, count: int = -1) -> str:
    """The DBC with its first ``count`` LoadCellStale signals (-1: all) and their comments
    taken out."""
    out = text.replace(STALE_LINE, "", count)
    if count == -1:
        out = "".join(line for line in out.splitlines(True) if "LoadCellStale" not in line)
    return out


def test_the_load_cell_stale_bit_is_a_fault_status_of_every_telemetry_frame(
    proto: RigProtocol,
) -> None:
    assert DBC.read_text().count(STALE_LINE) == 12
    assert "LoadCellStale" in proto.status_faults
    frame = proto.encode_telemetry(3, 1.0, 0.2, {"LoadCellStale": True}, 7)
    assert frame.data[4] == 1 << 4  # bit 36: byte 4, bit 4
    assert proto.decode(frame).signals["LoadCellStale"] == 1.0


def test_a_dbc_without_the_load_cell_stale_bit_is_read_without_it(tmp_path: Path) -> None:
    plain = tmp_path / "plain.dbc"
    plain.write_text(_without_stale_bit(DBC.read_text()))
    proto = RigProtocol(plain)
    assert proto.status_faults == ("WatchdogTripped", "EStopActive", "Overspeed")
    frame = proto.encode_telemetry(0, 1.0, 0.2, {"Overspeed": True, "LoadCellStale": True}, 1)
    assert frame.data[4] == 1 << 3  # the Overspeed bit only
    assert "LoadCellStale" not in proto.decode(frame).signals


def test_a_dbc_with_the_load_cell_stale_bit_on_some_channels_only_is_refused(
    tmp_path: Path,
) -> None:
    bad = tmp_path / "bad.dbc"
    bad.write_text(_without_stale_bit(DBC.read_text(), count=1))
    with pytest.raises(ConfigError, match=r"MotorTelemetry_00.*LoadCellStale missing.*every"):
        RigProtocol(bad)


def test_rig_config_loads_channel_map() -> None:
    cfg = load_rig_config()
    assert cfg.channels["f1_t1"] == 0 and cfg.channels["f2_t6"] == 11
    assert cfg.dbc_path.resolve() == DBC.resolve()


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("telemetry_timeout_s: 0.1 ", "telemetry_timeout_s: -1 ", "motor.telemetry_timeout_s"),
        ("f1_t2: 1", "f1_t2: 0", "channels"),
        ("interface: socketcan", "interface: carrier_pigeon", "bus.interface"),
        ("filter_stage: 2", "filter_stage: 9", "jr3.filter_stage"),
    ],
)
def test_rig_config_errors_name_file_and_key(tmp_path: Path, old: str, new: str, key: str) -> None:
    text = (config_dir() / "rig.yaml").read_text()
    assert old in text
    bad = tmp_path / "rig.yaml"
    bad.write_text(text.replace(old, new).replace("dbc_file: tendon_rig.dbc", f"dbc_file: {DBC}"))
    with pytest.raises(ConfigError) as info:
        load_rig_config(bad)
    assert str(bad) in str(info.value) and f"'{key}'" in str(info.value)


# -- CAN error frames (linux/can/error.h) ----------------------------------------------------
def test_error_frames_read_as_socketcan_defines_them() -> None:
    from tendon_grasp_ros.hardware.can_errors import error_frame, read_error_frame

    # values of linux/can/error.h: CAN_ERR_ACK 0x20, CAN_ERR_CRTL 0x04,
    # CAN_ERR_CRTL_TX_PASSIVE 0x20, CAN_ERR_BUSOFF 0x40, CAN_ERR_LOSTARB 0x02,
    # CAN_ERR_CRTL_RX_WARNING 0x04, CAN_ERR_CRTL_RX_OVERFLOW 0x01
    no_ack = read_error_frame(error_frame(0x20 | 0x04, 0x20))
    assert no_ack.fatal and "no acknowledgement" in no_ack.text and "passive" in no_ack.text
    assert read_error_frame(error_frame(0x40)).fatal
    assert read_error_frame(error_frame(0x04, 0x01)).fatal  # a received frame was lost
    lost_arb = read_error_frame(error_frame(0x02))
    assert not lost_arb.fatal and "arbitration" in lost_arb.text
    assert not read_error_frame(error_frame(0x04, 0x04)).fatal  # a warning level only
    assert not read_error_frame(error_frame(0x200)).fatal  # a class this driver does not know
    frame = error_frame(0x40)
    assert frame.is_error_frame and frame.dlc == 8


def _telemetry_of_all(proto: RigProtocol, tensions, currents, enabled, overspeed, counters):
    """One frame per channel, frame by frame (the reference)."""
    return [
        proto.encode_telemetry(
            ch,
            proto.clip_tension_n(ch, float(tensions[ch])),
            proto.clip_current_a(ch, float(currents[ch])),
            {"Enabled": enabled[ch], "Overspeed": overspeed[ch], "EStopActive": False},
            int(counters[ch]),
        )
        for ch in range(proto.channel_count)
    ]


@pytest.mark.parametrize("layout", ["intel", "one big-endian signal"])
def test_telemetry_of_every_channel_at_once_equals_frame_by_frame(
    proto: RigProtocol, layout: str, tmp_path: Path
) -> None:
    """Same frames (ids and bytes) as encode_telemetry with the values clipped to the
    signals' ranges and the counters wrapped; also for a DBC the batch codec cannot take (a
    big-endian tension on channel 0: encoded by cantools, frame by frame)."""
    if layout != "intel":
        text = DBC.read_text().replace(
            ' SG_ Tension : 0|16@1- (0.002,0) [-65.536|65.534] "N" HOST',
            ' SG_ Tension : 7|16@0- (0.002,0) [-65.536|65.534] "N" HOST',
            1,
        )
        (tmp_path / "mixed.dbc").write_text(text)
        proto = RigProtocol(tmp_path / "mixed.dbc")
    rng = np.random.default_rng(11)
    n = proto.channel_count
    for _ in range(30):
        tensions = rng.uniform(-80.0, 80.0, n)  # beyond the 65.5 N range on some channels
        currents = rng.uniform(-40.0, 40.0, n)
        enabled = rng.integers(0, 2, n).astype(bool)
        overspeed = rng.integers(0, 2, n).astype(bool)
        counters = rng.integers(0, 1000, n)
        frames = proto.encode_telemetry_frames(
            range(n),
            tensions,
            currents,
            {"Enabled": enabled, "Overspeed": overspeed, "EStopActive": False},
            counters,
        )
        expected = _telemetry_of_all(proto, tensions, currents, enabled, overspeed, counters)
        assert [(f.arbitration_id, bytes(f.data)) for f in frames] == [
            (f.arbitration_id, bytes(f.data)) for f in expected
        ]
    decoded = proto.decode(frames[0]).signals
    assert decoded["Tension"] == pytest.approx(np.clip(tensions[0], -65.536, 65.534), abs=1e-3)

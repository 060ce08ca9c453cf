"""Jr3Pci against a fake device at the ioctl layer, and the simulated JR3."""

from __future__ import annotations

import logging
import struct

import numpy as np
import pytest

from tendon_grasp_ros.hardware import DriverError, DriverIOError, Jr3Pci
from tendon_grasp_ros.hardware.jr3_pci import jr3_requests
from tendon_grasp_ros.hardware.rig_config import Jr3Config
from tendon_grasp_ros.hardware.sim.sim_config import Jr3SimParams
from tendon_grasp_ros.hardware.sim.sim_jr3 import SimJr3

LOG = logging.getLogger("test_jr3")
FULL_SCALE_UNITS = [100, 100, 200, 50, 50, 40, 0, 0]  # N and dN*m, as the card reports them


class FakeJr3Device:
    """Decodes request numbers like the kernel and answers from per-filter count arrays."""

    def __init__(self, sensor: int = 0, per_sensor: int = 10) -> None:
        self.base = sensor * per_sensor
        self.counts = {k: [0] * 6 for k in range(7)}
        self.calls: list[int] = []
        self.closed = False
        self.fail = False

    def ioctl(self, request: int, buffer: bytearray | None) -> None:
        if self.fail:
            raise OSError(5, "Input/output error")
        assert (request >> 8) & 0xFF == ord("k")
        nr, size, direction = request & 0xFF, (request >> 16) & 0x3FFF, request >> 30
        self.calls.append(nr - self.base)
        cmd = nr - self.base
        if 1 <= cmd <= 7:
            assert direction == 2 and size == 24 and len(buffer) == 24
            buffer[:] = struct.pack("=6i", *self.counts[cmd - 1])
        elif cmd == 9:
            assert direction == 2 and size == 32
            buffer[:] = struct.pack("=8i", *FULL_SCALE_UNITS)
        else:
            assert cmd in (0, 8) and buffer is None and direction == 0

    def close(self) -> None:
        self.closed = True


def make(device: FakeJr3Device, **kw: object) -> Jr3Pci:
    return Jr3Pci(Jr3Config(**kw), LOG, device=device, clock=lambda: 12.5)


def test_request_numbers_match_the_kernel_header() -> None:
    # _IOR('k', 1, struct six_axis_array) = (2 << 30) | (24 << 16) | (0x6b << 8) | 1
    req = jr3_requests(0)
    assert req["FILTER0"] == 0x80186B01
    assert req["FILTER6"] == 0x80186B07
    assert req["RESET"] == 0x6B00 and req["ZEROOFFS"] == 0x6B08
    assert req["GET_FULL_SCALES"] == 0x80206B09
    assert jr3_requests(1)["FILTER0"] & 0xFF == 11
    assert jr3_requests(1, 11)["FILTER0"] & 0xFF == 12


def test_full_scales_and_scaling_to_si() -> None:
    dev = FakeJr3Device()
    jr3 = make(dev, filter_stage=0)
    f_fs, t_fs = jr3.full_scales()
    np.testing.assert_allclose(f_fs, [100, 100, 200])
    np.testing.assert_allclose(t_fs, [5.0, 5.0, 4.0])  # dN*m -> N*m
    dev.counts[0] = [8192, -16384, 4096, 1638, 0, -8192]
    w = jr3.read()
    np.testing.assert_allclose(w.force_n, [50.0, -100.0, 50.0])
    np.testing.assert_allclose(w.torque_nm, [1638 * 5 / 16384, 0.0, -2.0])
    assert w.stamp_s == 12.5


def test_filter_stage_selects_the_ioctl() -> None:
    dev = FakeJr3Device(sensor=1)
    jr3 = make(dev, sensor_index=1, filter_stage=3)
    for k in range(7):
        dev.counts[k] = [100 * (k + 1)] * 6
    assert jr3.read().force_n[0] == pytest.approx(400 * 100 / 16384)
    jr3.filter_stage = 6
    assert jr3.read().force_n[0] == pytest.approx(700 * 100 / 16384)
    assert dev.calls[-2:] == [7, 1]  # the stage's filter, then the raw data for saturation
    with pytest.raises(ValueError, match=r"0\.\.6"):
        jr3.filter_stage = 7


def test_saturation_is_flagged_on_the_raw_data_not_the_filtered() -> None:
    """An overload shows at once in the raw data; the selected low-pass (here still near
    zero) would show it only once it has crept up to full scale."""
    dev = FakeJr3Device()
    jr3 = make(dev, filter_stage=4)
    dev.counts[4] = [100, 0, 0, 0, 0, 0]  # filtered: far below full scale
    dev.counts[0] = [16384, 0, 0, 0, 0, 0]  # raw: at full scale on fx
    w = jr3.read()
    assert w.saturated and w.near_saturation
    assert w.force_n[0] == pytest.approx(100 * 100 / 16384)  # the wrench is the filtered one
    dev.counts[0] = [100, 0, 0, 0, 0, 0]
    assert not jr3.read().saturated


def test_bias_tare_set_and_read_back() -> None:
    dev = FakeJr3Device()
    jr3 = make(dev, filter_stage=0)
    dev.counts[0] = [1638, 0, 0, 0, 3276, 0]
    bias = jr3.tare(samples=5)
    np.testing.assert_allclose(bias, [1638 * 100 / 16384, 0, 0, 0, 3276 * 5 / 16384, 0])
    np.testing.assert_allclose(jr3.read().as_array(), 0.0, atol=1e-12)
    jr3.set_bias([1.0, 2.0, 3.0], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(jr3.bias(), [1, 2, 3, 0.1, 0.2, 0.3])
    w = jr3.read()
    assert w.force_n[0] == pytest.approx(1638 * 100 / 16384 - 1.0)
    jr3.zero_offsets()
    jr3.reset()
    assert dev.calls[-2:] == [8, 0]


def test_saturation_flags_use_the_unbiased_reading() -> None:
    dev = FakeJr3Device()
    jr3 = make(dev, filter_stage=0, near_saturation_fraction=0.9)
    dev.counts[0] = [15000, 0, 0, 0, 0, 0]  # 0.92 of full scale
    w = jr3.read()
    assert w.near_saturation and not w.saturated
    jr3.set_bias([85.0, 0, 0], [0, 0, 0])  # a bias must not hide saturation
    dev.counts[0] = [0, 0, 0, 0, 0, -16384]
    w = jr3.read()
    assert w.saturated and w.near_saturation
    dev.counts[0] = [100, 0, 0, 0, 0, 0]
    w = jr3.read()
    assert not w.saturated and not w.near_saturation


def test_readings_and_flags_are_the_documented_formula_on_every_axis() -> None:
    """value = counts x full scale / 16384 minus the bias, to the last bit; saturated at full
    scale, near saturation beyond the configured fraction, on whichever axis: random counts,
    with each axis in turn put exactly at full scale and exactly at the near fraction."""
    rng = np.random.default_rng(7)
    fs = np.array(FULL_SCALE_UNITS[:6], float) * [1, 1, 1, 0.1, 0.1, 0.1]
    dev = FakeJr3Device()
    jr3 = make(dev, filter_stage=0, near_saturation_fraction=0.75)
    jr3.set_bias([0.5, -1.25, 2.0], [0.01, 0.0, -0.02])
    cases = [rng.integers(-16384, 16385, 6) for _ in range(200)]
    for axis in range(6):
        for count in (16384, -16384, 12288, -12288, 12287, 16383):  # 12288 = 0.75 x 16384
            c = rng.integers(-12000, 12000, 6)
            c[axis] = count
            cases.append(c)
    flagged = {"saturated": 0, "near": 0}
    for c in cases:
        dev.counts[0] = [int(x) for x in c]
        w = jr3.read()
        value = c.astype(float) * fs / 16384
        assert np.array_equal(w.as_array(), value - jr3.bias())
        ratio = np.abs(value) / fs
        assert w.saturated == bool(np.any(ratio >= 1.0 - 1e-9))
        assert w.near_saturation == bool(np.any(ratio >= 0.75))
        flagged["saturated"] += w.saturated
        flagged["near"] += w.near_saturation
    assert flagged["saturated"] >= 12 and flagged["near"] > flagged["saturated"]


def test_device_errors_are_driver_errors_chained() -> None:
    dev = FakeJr3Device()
    jr3 = make(dev)
    dev.fail = True
    with pytest.raises(DriverIOError, match="FILTER2") as info:
        jr3.read()
    assert isinstance(info.value.__cause__, OSError)
    jr3.close()
    jr3.close()
    assert dev.closed
    with pytest.raises(DriverError, match="closed"):
        jr3.read()


def test_missing_sensor_and_missing_device_are_explained(tmp_path: object) -> None:
    class NoSensor(FakeJr3Device):
        def ioctl(self, request: int, buffer: bytearray | None) -> None:
            if buffer is not None:
                buffer[:] = bytes(len(buffer))

    with pytest.raises(DriverIOError, match="full scales"):
        make(NoSensor())
    with pytest.raises(DriverIOError, match="cannot open JR3 device"):
        Jr3Pci(Jr3Config(device=f"{tmp_path}/jr3"), LOG)


def test_sim_jr3_bias_noise_filter_and_clipping() -> None:
    params = Jr3SimParams(
        force_noise_std_n=0.5,
        torque_noise_std_nm=0.0,
        force_bias_n=(1.0, -2.0, 3.0),
        torque_bias_nm=(0.0, 0.0, 0.1),
    )
    jr3 = SimJr3(params, 0.001, np.random.default_rng(1))
    true = np.array([10.0, 0.0, -5.0, 0.2, 0.0, 0.0])
    raw0, raw4 = [], []
    for k in range(3000):
        jr3.update(k * 0.001, true)
        jr3.filter_stage = 0
        raw0.append(jr3.read().as_array())
        jr3.filter_stage = 4
        raw4.append(jr3.read().as_array())
    raw0, raw4 = np.array(raw0[1000:]), np.array(raw4[1000:])
    expected = true + np.array([1.0, -2.0, 3.0, 0.0, 0.0, 0.1])
    np.testing.assert_allclose(raw0.mean(axis=0), expected, atol=0.05)
    assert raw4[:, 0].std() < 0.25 * raw0[:, 0].std()  # 7.8 Hz low-pass removes most noise
    jr3.filter_stage = 0
    jr3.tare(samples=1)
    jr3.update(3.0, np.array([0.0, 0.0, 1000.0, 0.0, 0.0, 0.0]))
    w = jr3.read()
    assert w.saturated
    assert w.force_n[2] + jr3.bias()[2] == pytest.approx(params.force_full_scale_n[2])


def test_a_tare_averages_distinct_samples_however_fast_it_is_asked() -> None:
    """Asked between two samples of the sensor, a 50-reading tare still averages 50 samples
    of noise: those the driver read, not one sample read 50 times."""
    params = Jr3SimParams(force_noise_std_n=0.5, torque_noise_std_nm=0.01)
    jr3 = SimJr3(params, 0.001, np.random.default_rng(3))
    seen = []
    for k in range(400):
        jr3.update(k * 0.001, np.zeros(6))
        seen.append(jr3.read().as_array())
        jr3.read()  # read again before the next sample: not a new reading
    bias = jr3.tare(samples=50)
    assert jr3.tare_samples_used == 50
    np.testing.assert_allclose(bias, np.mean(seen[-50:], axis=0), rtol=1e-12)
    # the mean of 50 samples is 1/sqrt(50) of the noise away from zero, not one sample's
    assert np.abs(bias[:3]).max() < 4 * 0.5 / np.sqrt(50)
    # more than were read: those there are
    assert np.allclose(jr3.tare(samples=5000), np.mean(seen, axis=0))
    assert jr3.tare_samples_used == 400
    # a new filter stage forgets the readings of the old one: one reading now
    jr3.filter_stage = 2
    jr3.tare(samples=50)
    assert jr3.tare_samples_used == 1

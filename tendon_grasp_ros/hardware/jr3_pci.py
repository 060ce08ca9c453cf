"""JR3 receiver card through the Linux ``jr3pci`` kernel driver (character device ``/dev/jr3``).

The driver's ioctls per sensor ``s`` on the card (request numbers built like the kernel's
``_IO``/``_IOR`` macros, magic ``'k'``, command number ``s * commands_per_sensor + n``):

====  ==================  ===========================================================
 n    name                argument
====  ==================  ===========================================================
 0    RESET               none
 1-7  FILTER0..FILTER6    read ``struct six_axis_array`` (6 x int: fx fy fz mx my mz)
 8    ZEROOFFS            none (the DSP zeroes its offsets at the present load)
 9    GET_FULL_SCALES     read ``struct force_array`` (8 x int: fx fy fz mx my mz v1 v2)
====  ==================  ===========================================================

Readings are counts, +-16384 at full scale: value = raw x full_scale / 16384. Full scales
come in the sensor's integer units; :class:`~tendon_grasp_ros.hardware.rig_config.Jr3Config`
gives their SI size (``force_unit_n``, default 1 N; ``torque_unit_nm``, default 0.1 N·m for
metric sensors, which report moments in dN·m).
"""

from __future__ import annotations

import logging
import os
import struct
import time
from collections.abc import Callable
from typing import Protocol

import numpy as np

from tendon_grasp_ros.common.errors import DriverIOError
from tendon_grasp_ros.hardware.jr3 import Jr3
from tendon_grasp_ros.hardware.rig_config import Jr3Config

JR3_MAGIC = ord("k")
COUNTS_AT_FULL_SCALE = 16384
SIX_AXIS = struct.Struct("=6i")
FORCE_ARRAY = struct.Struct("=8i")
_IOC_READ = 2
CMD_RESET, CMD_FILTER0, CMD_ZEROOFFS, CMD_GET_FULL_SCALES = 0, 1, 8, 9


def ioc(direction: int, number: int, size: int) -> int:
    """Linux ioctl request number (asm-generic layout: dir 2 bits, size 14, type 8, nr 8)."""
    return (direction << 30) | (size << 16) | (JR3_MAGIC << 8) | number


def jr3_requests(sensor_index: int, commands_per_sensor: int = 10) -> dict[str, int]:
    """The ioctl request numbers of one sensor: RESET, FILTER0..6, ZEROOFFS, GET_FULL_SCALES."""
    base = sensor_index * commands_per_sensor
    req = {"RESET": ioc(0, base + CMD_RESET, 0), "ZEROOFFS": ioc(0, base + CMD_ZEROOFFS, 0)}
    for k in range(7):
        req[f"FILTER{k}"] = ioc(_IOC_READ, base + CMD_FILTER0 + k, SIX_AXIS.size)
    req["GET_FULL_SCALES"] = ioc(_IOC_READ, base + CMD_GET_FULL_SCALES, FORCE_ARRAY.size)
    return req


class IoctlDevice(Protocol):
    """What :class:`Jr3Pci` needs from the device: ``ioctl(request, buffer)`` and ``close()``.

    ``buffer`` is a writable bytearray for read requests (filled in place) or None.
    """

    def ioctl(self, request: int, buffer: bytearray | None) -> None: ...

    def close(self) -> None: ...


class CharDevice:
    """The real character device, opened read-only, driven with ``fcntl.ioctl``."""

    def __init__(self, path: str) -> None:
        import fcntl

        self._fcntl = fcntl
        try:
            self.fd = os.open(path, os.O_RDONLY)
        except OSError as err:
            raise DriverIOError(
                f"cannot open JR3 device {path} ({err}); is the jr3pci module loaded and the "
                "node created (mknod /dev/jr3 c <major> 0)?"
            ) from err

    def ioctl(self, request: int, buffer: bytearray | None) -> None:
        if buffer is None:
            self._fcntl.ioctl(self.fd, request)
        else:
            self._fcntl.ioctl(self.fd, request, buffer, True)

    def close(self) -> None:
        os.close(self.fd)


class Jr3Pci(Jr3):
    """JR3 on a PCI receiver card.

    Parameters
    ----------
    config : Jr3Config
        Device, sensor index, filter stage, full-scale units, ioctl table variant.
    logger : logging.Logger
        Where the driver reports.
    device : IoctlDevice, optional
        The ioctl layer; default opens ``config.device``. Tests pass a fake.
    clock : callable
        Stamp source (s).
    """

    def __init__(
        self,
        config: Jr3Config,
        logger: logging.Logger,
        *,
        device: IoctlDevice | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        super().__init__(config.filter_stage, config.near_saturation_fraction)
        self.config = config
        self.log = logger
        self.clock = clock
        self.requests = jr3_requests(config.sensor_index, config.ioctl_commands_per_sensor)
        self.device = device if device is not None else CharDevice(config.device)
        units = np.repeat([config.force_unit_n, config.torque_unit_nm], 3)
        raw_fs = np.array(FORCE_ARRAY.unpack(self._call("GET_FULL_SCALES", FORCE_ARRAY))[:6])
        if np.any(raw_fs <= 0):
            raise DriverIOError(
                f"JR3 sensor {config.sensor_index} reports full scales {raw_fs.tolist()}; "
                "a positive value per axis is expected (is a sensor connected?)"
            )
        self._full_scale = raw_fs * units
        # SI per count: dividing by a power of two is exact, so count * scale equals
        # count * full_scale / COUNTS_AT_FULL_SCALE to the last bit
        self._per_count = self._full_scale / COUNTS_AT_FULL_SCALE
        self.log.info(
            "JR3 %s sensor %d full scales %s N / N*m",
            config.device,
            config.sensor_index,
            self._full_scale.tolist(),
        )

    def _call(self, name: str, layout: struct.Struct | None = None) -> bytes:
        buffer = bytearray(layout.size) if layout is not None else None
        try:
            self.device.ioctl(self.requests[name], buffer)
        except OSError as err:
            raise DriverIOError(f"JR3 ioctl {name} failed ({err})") from err
        return bytes(buffer) if buffer is not None else b""

    def full_scales(self) -> tuple[np.ndarray, np.ndarray]:
        return self._full_scale[:3].copy(), self._full_scale[3:].copy()

    def _read_biased(self, stage: int) -> tuple[float, np.ndarray]:
        counts = np.array(SIX_AXIS.unpack(self._call(f"FILTER{stage}", SIX_AXIS)), dtype=float)
        return self.clock(), counts * self._per_count

    def reset(self) -> None:
        """Reset the sensor's DSP."""
        self._call("RESET")

    def zero_offsets(self) -> None:
        """Let the DSP zero its offsets at the present load (hardware tare)."""
        self._call("ZEROOFFS")

    def close(self) -> None:
        if not self._closed:
            self.device.close()
        super().close()

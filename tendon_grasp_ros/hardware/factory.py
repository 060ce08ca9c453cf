"""Drivers chosen by name from a table: ``"can"``/``"sim"`` motor arrays, ``"pci"``/``"sim"``
JR3s. The ``sim`` kinds attach to the :class:`~tendon_grasp_ros.hardware.sim.rig.SimRig`
running in this process on ``config.sim_bus_channel`` (construct it first)."""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from tendon_grasp_ros.hardware.jr3 import Jr3
from tendon_grasp_ros.hardware.jr3_pci import Jr3Pci
from tendon_grasp_ros.hardware.motor_array import MotorArray
from tendon_grasp_ros.hardware.rig_config import RigConfig
from tendon_grasp_ros.hardware.sim.bus import SimBus
from tendon_grasp_ros.hardware.sim.registry import running_rig


def _can_array(config: RigConfig, logger: logging.Logger, **kw: Any) -> MotorArray:
    return MotorArray(config, logger, **kw)


def _sim_array(config: RigConfig, logger: logging.Logger, **kw: Any) -> MotorArray:
    rig = running_rig(config.sim_bus_channel)
    kw.setdefault("clock", rig.clock)
    return MotorArray(config, logger, bus=SimBus(channel=rig.bus_channel), **kw)


def _pci_jr3(config: RigConfig, logger: logging.Logger, **kw: Any) -> Jr3:
    return Jr3Pci(config.jr3, logger, **kw)


def _sim_jr3(config: RigConfig, logger: logging.Logger, **kw: Any) -> Jr3:
    if kw:
        raise ValueError(f"the sim JR3 takes no options, got {sorted(kw)}")
    jr3 = running_rig(config.sim_bus_channel).jr3
    jr3.open()  # the rig's one sensor, opened (again) by this host
    return jr3


MOTOR_ARRAYS: dict[str, Callable[..., MotorArray]] = {"can": _can_array, "sim": _sim_array}
JR3S: dict[str, Callable[..., Jr3]] = {"pci": _pci_jr3, "sim": _sim_jr3}


def _pick(table: dict[str, Callable], kind: str, what: str) -> Callable:
    try:
        return table[kind]
    except KeyError:
        raise ValueError(f"unknown {what} kind '{kind}'; choose one of {sorted(table)}") from None


def make_motor_array(
    kind: str, config: RigConfig, logger: logging.Logger, **kwargs: Any
) -> MotorArray:
    """The motor array of ``kind`` (``"can"`` or ``"sim"``); ``kwargs`` go to MotorArray."""
    return _pick(MOTOR_ARRAYS, kind, "motor array")(config, logger, **kwargs)


def make_jr3(kind: str, config: RigConfig, logger: logging.Logger, **kwargs: Any) -> Jr3:
    """The JR3 of ``kind`` (``"pci"`` or ``"sim"``); ``kwargs`` go to Jr3Pci."""
    return _pick(JR3S, kind, "JR3")(config, logger, **kwargs)

"""Drivers behind small interfaces (motor array over CAN, JR3) and the simulated rig.

Public entry points:

* :func:`make_motor_array` / :func:`make_jr3` pick a driver by kind;
* :class:`MotorArray`, :class:`Jr3` (with :class:`Wrench`), :class:`Jr3Pci`;
* :func:`load_rig_config` for ``config/rig.yaml``; :func:`config_dir`;
* the driver errors :class:`DriverError` and subclasses (of the package's one family,
  :mod:`tendon_grasp_ros.common.errors`);
* ``hardware.sim``: :class:`~tendon_grasp_ros.hardware.sim.rig.SimRig`, ``SimFinger``,
  ``SimClock``, ``load_sim_config``.

No module here imports rclpy or ROS message types.
"""

from tendon_grasp_ros.common.errors import (
    ConfigError,
    DriverError,
    DriverFaultError,
    DriverIOError,
    DriverTimeoutError,
)
from tendon_grasp_ros.common.paths import config_dir, config_file
from tendon_grasp_ros.hardware.factory import make_jr3, make_motor_array
from tendon_grasp_ros.hardware.jr3 import Jr3, Wrench
from tendon_grasp_ros.hardware.jr3_pci import Jr3Pci
from tendon_grasp_ros.hardware.motor_array import MotorArray
from tendon_grasp_ros.hardware.rig_config import RigConfig, load_rig_config
from tendon_grasp_ros.hardware.telemetry import ChannelStats, TelemetrySample

__all__ = [
    "ChannelStats",
    "ConfigError",
    "DriverError",
    "DriverFaultError",
    "DriverIOError",
    "DriverTimeoutError",
    "Jr3",
    "Jr3Pci",
    "MotorArray",
    "RigConfig",
    "TelemetrySample",
    "Wrench",
    "config_dir",
    "config_file",
    "load_rig_config",
    "make_jr3",
    "make_motor_array",
]

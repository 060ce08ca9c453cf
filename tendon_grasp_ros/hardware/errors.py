"""The exception hierarchy of the hardware layer.

Every driver failure is a :class:`DriverError`; errors raised by python-can or the operating
system are always chained (``raise DriverIOError(...) from err``) so the cause stays visible.
Configuration mistakes are :class:`ConfigError`, a ``ValueError`` naming file, key and fix:
the package's one configuration error (:mod:`tendon_grasp_ros.common.config_loader`),
re-exported so a driver's caller catches every hardware-layer error from here.
"""

from __future__ import annotations

from tendon_grasp_ros.common.config_loader import ConfigError

__all__ = [
    "ConfigError",
    "DriverError",
    "DriverFaultError",
    "DriverIOError",
    "DriverTimeoutError",
]


class DriverError(Exception):
    """Base class of every hardware driver error."""


class DriverIOError(DriverError):
    """The bus or device could not be opened, read or written."""


class DriverTimeoutError(DriverError, TimeoutError):
    """Data did not arrive in time (stale telemetry, no first sample)."""


class DriverFaultError(DriverError):
    """The driver is in a latched fault state; motors have been commanded to zero."""

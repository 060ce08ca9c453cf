"""The package's exceptions: one family under :class:`TendonGraspError`, as python-can keeps
its own under ``can.CanError`` (``can/exceptions.py``).

A caller that wants every error the package raises on purpose catches
:class:`TendonGraspError`; one that wants a kind catches its class. Each error also keeps
the built-in base it always had (``ValueError``, ``TimeoutError``, ``RuntimeError``), so an
``except ValueError`` written before the family still catches what it caught. The modules
that raise them import them from here and keep offering them under their old names
(``common.config_loader.ConfigError``, ``hardware.DriverError``, ``control.pi.PiConfigError``
...). The tree::

    TendonGraspError
    ├── ConfigError (ValueError)           a configuration refused: file, key, value, fix
    ├── DriverError                        a hardware driver failed (motor array, JR3)
    │   ├── DriverIOError                  the bus or device cannot be opened, read, written
    │   ├── DriverTimeoutError (TimeoutError)  data did not arrive in time
    │   └── DriverFaultError               the driver's latched fault: motors at zero
    ├── ControllerError                    the tension controller refused something
    │   ├── PiConfigError (ValueError)     a controller setting beyond its range or limits
    │   └── SetpointRefused (ValueError)   a set-point not of the session that enabled it
    ├── CalibrationError (ValueError)      a run that cannot be calibrated from
    └── TrialFailed (RuntimeError)         a trial's processes failed

An error that only one module raises stays with it, in the family all the same:
``bag.foxglove_view.ViewUnavailable`` (RuntimeError: foxglove-sdk is not installed), and the
private ``nodes.params_check._Refused`` (a node's check refusing a parameter, turned into a
:class:`ConfigError`) and ``bag.reader._Damaged`` (ValueError: a damaged record body,
skipped and listed). ``test/common/test_errors.py`` holds every exception class the package
defines to the family, and this tree to the classes.
"""

from __future__ import annotations

__all__ = [
    "CalibrationError",
    "ConfigError",
    "ControllerError",
    "DriverError",
    "DriverFaultError",
    "DriverIOError",
    "DriverTimeoutError",
    "PiConfigError",
    "SetpointRefused",
    "TendonGraspError",
    "TrialFailed",
]


class TendonGraspError(Exception):
    """Base class of every error the package raises on purpose."""


class ConfigError(TendonGraspError, ValueError):
    """A configuration file is invalid: one line naming the file, key, value and fix.

    Parameters
    ----------
    file : str
        The file (or other source) that holds the bad value.
    key : str
        Dotted key path of the bad value, e.g. ``motor.telemetry_timeout_s`` or
        ``grasps.grasp_1.fingers[0].posture_deg``; ``<file>`` for the file as a whole.
    problem : str
        What is wrong, with the value found (``expected ..., got ...``).
    expected : str, optional
        What is expected instead, when ``problem`` does not say it.
    """

    def __init__(self, file: str, key: str, problem: str, expected: str | None = None) -> None:
        message = f"{file}: key '{key}': {problem}"
        if expected:
            message += f"; expected {expected}"
        super().__init__(message)
        self.file = str(file)
        self.key = key
        self.problem = problem
        self.expected = expected


class DriverError(TendonGraspError):
    """Base class of every hardware driver error. An error of python-can or the operating
    system under it is always chained (``raise DriverIOError(...) from err``), so the cause
    stays visible."""


class DriverIOError(DriverError):
    """The bus or device could not be opened, read or written."""


class DriverTimeoutError(DriverError, TimeoutError):
    """Data did not arrive in time (stale telemetry, no first sample)."""


class DriverFaultError(DriverError):
    """The driver is in a latched fault state; motors have been commanded to zero."""


class ControllerError(TendonGraspError):
    """Base class of what the tension controller refuses."""


class PiConfigError(ControllerError, ValueError):
    """A controller setting that is refused: the message names the parameter, the value and
    the limit (one line, fit for ``ros2 param set`` and for a node that cannot start)."""


class SetpointRefused(ControllerError, ValueError):
    """A set-point not of the session that enabled the loop (nothing is applied).

    ``late``: it carries the session that ended last (its sender's messages still in flight
    after a release): refused all the same, nothing to warn about."""

    def __init__(self, message: str, late: bool = False) -> None:
        super().__init__(message)
        self.late = late


class CalibrationError(TendonGraspError, ValueError):
    """A run cannot be calibrated; the message says why and what to do."""


class TrialFailed(TendonGraspError, RuntimeError):
    """A trial's processes failed; the message carries the last lines of their output."""

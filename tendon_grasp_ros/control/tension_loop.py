"""The tension control loop of the motor array: set-points in, motor currents out, safely.

One :meth:`TensionLoop.tick` per control period reads the latest load-cell tensions from the
:class:`~tendon_grasp_ros.hardware.motor_array.MotorArray`, runs the
:class:`~tendon_grasp_ros.control.pi.PiController` and commands the currents. Safety:

* the loop starts disabled and commands nothing until :meth:`enable`;
* telemetry older than ``stale_telemetry_s`` while enabled trips the array;
* any fault of the array (its own checks, a failed command, an emergency stop) sets every
  motor to zero at once (the array's trip) and latches until :meth:`clear_fault`; after
  clearing, the loop stays disabled until enabled again;
* a tendon without a new set-point for ``setpoint_timeout_s`` falls back to the pretension;
* set-points are followed only from the *session* that enabled the loop: :meth:`enable`
  opens one and returns its token, and a set-point that does not carry it (a replayed bag,
  a tool, a second experiment) is refused. The session ends at :meth:`release`, at
  :meth:`disable`, at any fault, and when no set-point of it arrived for
  ``session_timeout_s`` (before its first, ``SESSION_START_GRACE_S``: its sender may be a
  person starting a tool with the token); the tendons then hold the pretension (the loop
  stays enabled, so they stay taut), and only a new :meth:`enable` opens another.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from tendon_grasp_ros.common.errors import DriverError, DriverFaultError
from tendon_grasp_ros.control.pi import PiConfig, PiController
from tendon_grasp_ros.control.setpoint_session import (
    SESSION_START_GRACE_S,
    SESSION_TIMEOUT_S,
    SetpointRefused,
    new_session_token,
)
from tendon_grasp_ros.hardware.motor_array import MotorArray, name_tendons, stale_telemetry


@dataclass(frozen=True)
class TensionSample:
    """What one tick measured and commanded, per tendon in :attr:`TensionLoop.tendon_names`.

    ``stamp_s``: newest telemetry stamp on the drivers' time base (NaN before any);
    ``tension_n``: latest load-cell tensions (NaN where none yet); ``current_a``: the command
    (zero while disabled); ``setpoint_stale``: tendons held at pretension for lack of
    set-points.
    """

    now_s: float
    stamp_s: float
    tension_n: np.ndarray
    setpoint_n: np.ndarray
    error_n: np.ndarray
    integral_a: np.ndarray
    current_a: np.ndarray
    saturated: np.ndarray
    setpoint_stale: np.ndarray
    enabled: bool
    fault: str | None


def _check_setpoint_timeout(setpoint_timeout_s: float) -> None:
    if not (math.isfinite(setpoint_timeout_s) and setpoint_timeout_s >= 0):
        raise ValueError(f"need a finite setpoint_timeout_s >= 0, got {setpoint_timeout_s}")


class TensionLoop:
    """PI tension control of every tendon of ``array``; thread-safe.

    Parameters
    ----------
    array : MotorArray
        The motor array (its tendon order is the loop's).
    controller : PiController
        Controller sized for the array's tendons.
    stale_telemetry_s : float
        Oldest telemetry (s) the loop controls on; older trips the array.
    setpoint_timeout_s : float
        A tendon with no set-point for this long (s) falls back to the pretension (0: never,
        while the session lasts).
    logger : logging.Logger
        Where the loop reports.
    session_timeout_s : float
        A session with no set-point of it for this long (s) ends (finite, > 0).
    """

    def __init__(
        self,
        array: MotorArray,
        controller: PiController,
        *,
        stale_telemetry_s: float,
        setpoint_timeout_s: float,
        logger: logging.Logger,
        session_timeout_s: float = SESSION_TIMEOUT_S,
    ) -> None:
        if controller.n != len(array.tendon_names):
            raise ValueError(
                f"controller has {controller.n} tendons, the motor array {len(array.tendon_names)}"
            )
        if not (math.isfinite(stale_telemetry_s) and stale_telemetry_s > 0):
            raise ValueError(f"need a finite stale_telemetry_s > 0, got {stale_telemetry_s}")
        _check_setpoint_timeout(setpoint_timeout_s)
        if not (math.isfinite(session_timeout_s) and session_timeout_s > 0):
            raise ValueError(f"need a finite session_timeout_s > 0, got {session_timeout_s}")
        self.array = array
        self.session_timeout_s = session_timeout_s
        self.controller = controller
        self.stale_telemetry_s = stale_telemetry_s
        self.setpoint_timeout_s = setpoint_timeout_s
        self.log = logger
        self.tendon_names = tuple(array.tendon_names)
        self._index = {n: i for i, n in enumerate(self.tendon_names)}
        n = len(self.tendon_names)
        self._setpoint_n = np.zeros(n)
        #: the disabled motors' current: the first command after an enable rises from it
        self._zero_a = np.zeros(n)
        self._setpoint_stamp_s = np.full(n, -math.inf)
        self._enabled = False
        self._lock = threading.Lock()
        self.setpoint_messages = 0
        #: set-points refused for not carrying the open session's token
        self.refused_setpoints = 0
        self._session: str | None = None
        self._ended_session: str | None = None
        self._session_heard = False  # a set-point of the open session arrived
        self._session_seen_s = -math.inf  # the session's opening or its latest set-point
        #: why the last session ended (None while one is open or before the first)
        self.session_end: str | None = None
        self.last: TensionSample | None = None

    # -- commands ---------------------------------------------------------------------------
    def set_setpoints(
        self, setpoints_n: Mapping[str, float], now_s: float, session: str | None
    ) -> None:
        """Take new set-points (N) for some or all tendons, received at ``now_s``, of the
        ``session`` the sender was given by :meth:`enable`.

        Raises
        ------
        SetpointRefused
            No session is open, or ``session`` is not the open one (nothing is applied).
        ValueError
            Unknown tendon name or non-finite value (nothing is applied then).
        """
        unknown = sorted(set(setpoints_n) - set(self._index))
        if unknown:
            raise ValueError(
                f"unknown tendon(s) {unknown}; this controller has {list(self.tendon_names)}"
            )
        bad = {k: v for k, v in setpoints_n.items() if not math.isfinite(float(v))}
        if bad:
            raise ValueError(f"set-points must be finite numbers (N), got {bad}")
        with self._lock:
            self._lapse(now_s)
            if self._session is None or session != self._session:
                if self._enabled:  # (a disabled loop drives nothing: nothing to count)
                    self.refused_setpoints += 1
                if self._session is None:
                    why = "no set-point session is open" + (
                        f" (the last one ended: {self.session_end})" if self.session_end else ""
                    )
                else:
                    why = f"it is not of the open session (it carries {session!r})"
                raise SetpointRefused(
                    f"set-point refused: {why}; set-points are followed only from the session"
                    " that ~/enable opened, carried as header.frame_id",
                    late=bool(session) and session == self._ended_session,
                )
            for name, value in setpoints_n.items():
                self._setpoint_n[self._index[name]] = float(value)
                self._setpoint_stamp_s[self._index[name]] = now_s
            self._session_seen_s = now_s
            self._session_heard = True
            self.setpoint_messages += 1

    @property
    def session(self) -> str | None:
        """The open session's token, or None."""
        return self._session

    def release(self, reason: str = "released by its owner") -> str | None:
        """End the open session: the tendons hold the pretension (the loop stays enabled)
        and further set-points are refused until the next :meth:`enable`. Returns the
        token it ended, or None."""
        with self._lock:
            token = self._session
            self._end_session(reason)
            return token

    def _end_session(self, reason: str) -> None:
        if self._session is not None:
            self._ended_session, self._session = self._session, None
            self.session_end = reason
            self.log.info("set-point session ended: %s", reason)
        self._setpoint_stamp_s[:] = -math.inf  # every tendon back to the pretension

    def _lapse(self, now_s: float) -> None:
        if self._session is None:
            return
        limit = self.session_timeout_s
        if not self._session_heard:  # its sender may still be starting
            limit = max(limit, SESSION_START_GRACE_S)
        if now_s - self._session_seen_s > limit:
            self._end_session(f"no set-point of it for {limit} s")

    def enable(self, now_s: float | None = None) -> str:
        """Enable the motors, start controlling from a fresh integral, and open a new
        set-point session (at ``now_s``, default the array's clock); returns its token.

        Raises
        ------
        DriverFaultError
            While a fault is latched (clear it first).
        DriverError
            If telemetry is missing or stale, or another session is open (its set-points
            still arriving: a trial is running).
        """
        now_s = self.array.clock() if now_s is None else now_s
        with self._lock:
            self._lapse(now_s)
            if self._session is not None and self._enabled:
                raise DriverError(
                    "enable refused: a set-point session is open (a trial is commanding this"
                    " controller); wait for its end, or stop it (emergency stop or disable)"
                )
            stale = [
                n
                for n, a in zip(self.tendon_names, self.array.ages_s())
                if not a <= self.stale_telemetry_s
            ]
            if self.array.fault is None and stale:
                raise DriverError(
                    "cannot enable: no fresh telemetry from "
                    + name_tendons(stale, self.tendon_names)
                )
            self.controller.reset(self._zero_a)
            self.array.enable()
            self._end_session("a new session opened")
            # the session before the enabled flag: whoever reads enabled sees its session
            self._session = new_session_token()
            self._session_seen_s = now_s
            self._session_heard = False
            self.session_end = None
            self._enabled = True
            return self._session

    def disable(self) -> None:
        """Command zero current and disable every channel."""
        with self._lock:
            self._enabled = False
            self._end_session("the controller was disabled")
            self.controller.reset(self._zero_a)
            self.array.disable()

    def emergency_stop(self) -> None:
        """Bus-wide emergency stop: motors to zero, fault latched until :meth:`clear_fault`."""
        with self._lock:
            self._enabled = False
            self._end_session("emergency stop")
            self.array.emergency_stop()

    def clear_fault(self) -> str | None:
        """Clear the latched fault (returns it); the loop stays disabled."""
        with self._lock:
            fault = self.array.fault
            self.array.reset_fault()
            return fault

    def configure(self, config: PiConfig, setpoint_timeout_s: float | None = None) -> None:
        """Retune the controller (bumpless) and optionally the set-point timeout.

        Raises
        ------
        ValueError
            If the ceiling does not fit the tendons, ``config`` is beyond the controller's
            limits (:class:`~tendon_grasp_ros.control.pi.PiConfigError`) or the timeout is not
            finite and >= 0 (nothing is applied then).
        """
        if setpoint_timeout_s is not None:
            _check_setpoint_timeout(setpoint_timeout_s)
        with self._lock:
            self.controller.configure(config)
            if setpoint_timeout_s is not None:
                self.setpoint_timeout_s = setpoint_timeout_s

    @property
    def enabled(self) -> bool:
        return self._enabled

    @property
    def fault(self) -> str | None:
        return self.array.fault

    # -- the loop step ----------------------------------------------------------------------
    def tick(self, now_s: float, dt_s: float) -> TensionSample:
        """One control period at ``now_s`` after ``dt_s`` (s) on the drivers' time base."""
        with self._lock:
            samples = list(self.array.samples().values())
            tension = np.array([math.nan if s is None else s.tension_n for s in samples])
            stamps = [s.stamp_s for s in samples if s is not None]
            ages = self.array.ages_s()
            if (
                self._enabled
                and self.array.fault is None
                and np.any(ages > self.stale_telemetry_s)
            ):
                self.array.trip(stale_telemetry(self.tendon_names, ages, self.stale_telemetry_s))
            if self._enabled and self.array.fault is not None:
                self._enabled = False
                self.log.error("tension loop stopped, motors at zero: %s", self.array.fault)
            if not self._enabled:
                if self._session is not None:
                    self._end_session(f"the motors stopped ({self.array.fault or 'disabled'})")
            else:
                self._lapse(now_s)
            stale_sp = self._stale_setpoints(now_s)
            setpoint = np.where(stale_sp, 0.0, self._setpoint_n)  # clipped up to pretension
            n = len(self.tendon_names)
            if self._enabled:
                out = self.controller.step(setpoint, tension, dt_s)
                try:
                    self.array.set_currents(out.output_a)
                    current = out.output_a
                except (DriverError, ValueError) as err:
                    if not isinstance(err, DriverFaultError):
                        self.array.trip(f"current command failed ({err})")
                    self._enabled = False
                    self._end_session(f"the current command failed ({err})")
                    current = np.zeros(n)
                error, integral, saturated = out.error_n, out.integral_a, out.saturated
                setpoint = out.setpoint_n
            else:
                self.controller.reset(self._zero_a)
                setpoint = self.controller.clip_setpoints(setpoint)
                error = setpoint - tension
                integral, current = np.zeros(n), np.zeros(n)
                saturated = np.zeros(n, dtype=bool)
            sample = TensionSample(
                now_s=now_s,
                stamp_s=max(stamps) if stamps else math.nan,
                tension_n=tension,
                setpoint_n=setpoint,
                error_n=error,
                integral_a=integral,
                current_a=current,
                saturated=saturated,
                setpoint_stale=stale_sp,
                enabled=self._enabled,
                fault=self.array.fault,
            )
            self.last = sample
            return sample

    def _stale_setpoints(self, now_s: float) -> np.ndarray:
        if self.setpoint_timeout_s == 0:
            return ~np.isfinite(self._setpoint_stamp_s)
        return now_s - self._setpoint_stamp_s > self.setpoint_timeout_s

"""PI tension controller, one loop per tendon, vectorised over tendons.

For tendon ``j`` with set-point :math:`T^*_j` (clipped to ``[pretension, ceiling_j]``),
measured load-cell tension :math:`T_j` and error :math:`e_j = T^*_j - T_j`:

.. math::
    u_j = \\operatorname{sat}\\big(i_{ff}(T^*_j) + K_p e_j + I_j\\big), \\qquad
    i_{ff}(T) = T\\, r / k_t

where :math:`i_{ff}` is the steady-state inverse of the motor and spool (the simulator's
:math:`T = k_t i / r`) and ``sat`` clips to ``[output_min_a, output_max_a]``. The feed-forward
moves the tension to a new set-point within a few milliseconds, faster than one 100 Hz
period, so feedback acting on the raw error would add to that transient and overshoot.
The P and I terms therefore act on :math:`e^m_j = r_j - T_j`, where :math:`r_j` is the
set-point passed through a first-order reference model of the drive
(``reference_time_constant_s``; 0 gives plain error feedback), advanced after each step
because a command shows in the measurement one period later: they correct only what the
feed-forward did not achieve (model error, friction, disturbances), a two-degree-of-freedom
PI. The reported ``error_n`` is :math:`T^*_j - T_j`. The integral
state :math:`I` is kept in amperes (it is :math:`K_i \\int e\\,dt`), so retuning
:math:`K_i` at run time does not bump the output. Anti-windup, as ros2_controllers'
``pid_controller`` offers it:

* ``back_calculation``: :math:`\\dot I = K_i e + (u - v)/T_t`, with :math:`v` the unsaturated
  output and :math:`T_t` the tracking time constant (the tracking term is integrated
  exactly over the step, :math:`(u - v)(1 - e^{-dt/T_t})`, so it is stable for any dt);
* ``conditional_integration``: integrate only while the output is not saturated, or while
  the error drives it back out of saturation;
* ``none``: plain integration (winds up; for comparison only).

Every setting is checked against the rig's absolute limits
(:class:`~tendon_grasp_ros.hardware.rig_config.RigLimits`, ``rig.yaml`` ``limits``) when a
:class:`PiConfig` is made, however it is made (constructor, :meth:`PiConfig.from_flat`,
``dataclasses.replace``), and a :class:`PiController` keeps the limits it was built with:
every ceiling at most ``limits.tension_ceiling_n``, ``output_max_a`` at most
``limits.current_limit_a``, ``output_min_a`` at least 0 unless the drivers can push, the
pretension below every ceiling, every number finite. A refused setting raises
:class:`PiConfigError` naming the parameter, the value and the limit.

The time step is the measured one; a step ``dt <= 0`` does not integrate and a step longer
than ``max_dt_s`` is clamped to it (a stall must not dump its whole duration into the
integrator). Both are counted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from tendon_grasp_ros.common.errors import PiConfigError
from tendon_grasp_ros.hardware.rig_config import RigLimits

ANTIWINDUP_MODES = ("back_calculation", "conditional_integration", "none")


def _finite(name: str, value: object, problems: list[str]) -> bool:
    """Whether ``value`` is a finite real number; else a problem naming ``name`` is added."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        problems.append(f"{name} must be a number, got {value!r}")
        return False
    if not math.isfinite(value):
        problems.append(f"{name} must be a finite number, got {value}")
        return False
    return True


@dataclass(frozen=True)
class MotorModel:
    """Steady-state motor + spool model: tension (N) = ``torque_constant`` x current / radius.

    Parameters
    ----------
    torque_constant_nm_per_a : float
        Shaft torque per ampere (gear ratio included).
    spool_radius_m : float
        Winding radius of the tendon on the spool.
    """

    torque_constant_nm_per_a: float = 0.06
    spool_radius_m: float = 0.006

    def __post_init__(self) -> None:
        k, r = self.torque_constant_nm_per_a, self.spool_radius_m
        problems: list[str] = []
        finite = _finite("torque_constant_nm_per_a", k, problems)
        finite = _finite("spool_radius_m", r, problems) and finite
        if problems or not (k > 0 and r > 0):
            raise PiConfigError(
                "motor model needs finite torque_constant_nm_per_a > 0 and spool_radius_m > 0, "
                f"got {k} and {r}"
            )

    def feedforward_a(self, tension_n: np.ndarray) -> np.ndarray:
        """Current (A) that holds ``tension_n`` at rest: :math:`i = T r / k_t`."""
        return np.asarray(tension_n, dtype=float) * (
            self.spool_radius_m / self.torque_constant_nm_per_a
        )


@dataclass(frozen=True)
class PiConfig:
    """Gains, limits and anti-windup of the tension controller (SI units in the names).

    ``tension_ceiling_n`` is a scalar or one value per tendon; ``pretension_n`` is the floor
    of every set-point, so strings never go slack (1 N in the seed paper, Sec. 2.4.3).
    ``limits`` are the rig's absolute limits every value is checked against (the package's
    default rig limits unless given: pass the rig config's).

    Raises
    ------
    PiConfigError
        Naming every refused value, its parameter and the limit.
    """

    kp_a_per_n: float = 0.05
    ki_a_per_n_s: float = 2.0
    antiwindup: str = "back_calculation"
    tracking_time_constant_s: float = 0.05
    reference_time_constant_s: float = 0.01
    #: Largest change of the command from one step to the next (A; 0: unlimited), however
    #: long the step: a set-point step reaches the motors over a few periods, and a step
    #: that follows a stall cannot kick the tendon past its set-point.
    max_output_step_a: float = 0.06
    output_min_a: float = 0.0
    #: 29 N at steady state, under the rig's absolute 3 A
    output_max_a: float = 2.9
    pretension_n: float = 1.0
    #: under the rig's absolute 30 N; the designs go to 27.5 N
    tension_ceiling_n: float | tuple[float, ...] = 28.0
    max_dt_s: float = 0.05
    motor: MotorModel = field(default_factory=MotorModel)
    limits: RigLimits = field(default_factory=RigLimits)

    def __post_init__(self) -> None:
        problems: list[str] = []
        lim = self.limits
        if not isinstance(lim, RigLimits):
            raise PiConfigError(f"limits must be a RigLimits, got {lim!r}")
        if self.antiwindup not in ANTIWINDUP_MODES:
            problems.append(f"antiwindup '{self.antiwindup}' is not one of {ANTIWINDUP_MODES}")
        finite = {
            name: _finite(name, getattr(self, name), problems)
            for name in (
                "kp_a_per_n",
                "ki_a_per_n_s",
                "tracking_time_constant_s",
                "reference_time_constant_s",
                "max_output_step_a",
                "output_min_a",
                "output_max_a",
                "pretension_n",
                "max_dt_s",
            )
        }
        ok = {name for name, good in finite.items() if good}
        for name in ("kp_a_per_n", "ki_a_per_n_s", "max_output_step_a"):
            if name in ok and getattr(self, name) < 0:
                problems.append(f"{name} must be >= 0, got {getattr(self, name)}")
        if "reference_time_constant_s" in ok and self.reference_time_constant_s < 0:
            problems.append(
                f"reference_time_constant_s must be >= 0, got {self.reference_time_constant_s}"
            )
        for name in ("tracking_time_constant_s", "max_dt_s"):
            if name in ok and not getattr(self, name) > 0:
                problems.append(f"{name} must be > 0, got {getattr(self, name)}")
        source = f"in {lim.source}"
        lo, hi = self.output_min_a, self.output_max_a
        if "output_max_a" in ok and not 0 < hi <= lim.current_limit_a:
            problems.append(
                f"output_max_a {hi} A must be > 0 and at most the rig's absolute current "
                f"limit {lim.current_limit_a} A (limits.current_limit_a {source})"
            )
        if "output_min_a" in ok and lo < lim.output_min_a:
            why = (
                f"-{lim.current_limit_a} A (limits.current_limit_a {source})"
                if lim.drivers_can_push
                else f"0 A: a tendon cannot push (limits.drivers_can_push false {source})"
            )
            problems.append(f"output_min_a {lo} A must be at least {why}")
        if {"output_min_a", "output_max_a"} <= ok and not lo < hi:
            problems.append(f"output_min_a {lo} must be below output_max_a {hi}")
        ceiling = self._ceiling_values(problems)
        if ceiling is not None:
            above = [c for c in ceiling if c > lim.tension_ceiling_n]
            if above:
                problems.append(
                    f"tension_ceiling_n {list(ceiling)}: {above[0]} N is above the rig's "
                    f"absolute limit {lim.tension_ceiling_n} N (limits.tension_ceiling_n "
                    f"{source})"
                )
            p = self.pretension_n
            if "pretension_n" in ok and (p < 0 or any(p >= c for c in ceiling)):
                problems.append(
                    f"need 0 <= pretension_n ({p}) < tension_ceiling_n ({self.tension_ceiling_n})"
                )
        if problems:
            raise PiConfigError("invalid PI configuration: " + "; ".join(problems))

    def _ceiling_values(self, problems: list[str]) -> tuple[float, ...] | None:
        """The ceiling as a tuple of finite values > 0, or None (a problem is added)."""
        raw = self.tension_ceiling_n
        values = (raw,) if np.isscalar(raw) else tuple(np.asarray(raw, dtype=object).ravel())
        if not values:
            problems.append("tension_ceiling_n needs at least one value")
            return None
        bad = [v for v in values if not _finite("tension_ceiling_n", v, []) or not v > 0]
        if bad:
            problems.append(
                f"tension_ceiling_n {list(values)}: every value must be a finite number > 0 "
                f"(N), got {bad[0]}"
            )
            return None
        return tuple(float(v) for v in values)

    @classmethod
    def from_flat(cls, values: dict[str, object], *, limits: RigLimits) -> PiConfig:
        """Build from flat parameters: the field names, plus ``torque_constant_nm_per_a`` and
        ``spool_radius_m`` for the motor model; a one-element ceiling list is a scalar.
        ``limits`` are the rig's (``RigConfig.limits``) the values are checked against."""
        names = set(cls.__dataclass_fields__) - {"motor", "limits"}
        kw = {k: v for k, v in values.items() if k in names}
        ceiling = kw.get("tension_ceiling_n")
        if ceiling is not None and not np.isscalar(ceiling):
            ceiling = tuple(ceiling)
            kw["tension_ceiling_n"] = ceiling[0] if len(ceiling) == 1 else ceiling
        motor = {k: values[k] for k in MotorModel.__dataclass_fields__ if k in values}
        return cls(**kw, motor=MotorModel(**motor), limits=limits)

    def flat(self) -> dict[str, object]:
        """The inverse of :meth:`from_flat` (without the limits)."""
        out = {
            k: getattr(self, k) for k in self.__dataclass_fields__ if k not in ("motor", "limits")
        }
        return out | {k: getattr(self.motor, k) for k in MotorModel.__dataclass_fields__}


@dataclass(frozen=True)
class PiOutput:
    """One controller step: per-tendon arrays (set-point used, error, integral, output)."""

    setpoint_n: np.ndarray
    error_n: np.ndarray
    integral_a: np.ndarray
    output_a: np.ndarray
    saturated: np.ndarray
    dt_s: float


class PiController:
    """Vectorised PI tension controller with feed-forward; see the module docstring.

    Parameters
    ----------
    n_tendons : int
        Number of tendons (length of every array).
    config : PiConfig
        Gains and limits; replace at run time with :meth:`configure`. Its ``limits`` (the
        rig's absolute limits) are the controller's for good: :attr:`limits`.
    """

    def __init__(self, n_tendons: int, config: PiConfig | None = None) -> None:
        if n_tendons < 1:
            raise ValueError(f"need at least one tendon, got {n_tendons}")
        self.n = int(n_tendons)
        self.integral_a = np.zeros(self.n)
        self.reference_n: np.ndarray | None = None
        self.last_output_a: np.ndarray | None = None
        self.dt_nonpositive = 0
        self.dt_clamped = 0
        config = config or PiConfig()
        self.limits: RigLimits = config.limits
        self.configure(config)

    def configure(self, config: PiConfig) -> None:
        """Apply new gains/limits; the integral state is kept (bumpless), then clipped.

        Raises
        ------
        PiConfigError
            If ``config`` is not a :class:`PiConfig` (every one is checked against its
            limits), its limits are not :attr:`limits`, or the ceiling does not fit the
            tendons; nothing is applied then.
        """
        if not isinstance(config, PiConfig):
            raise PiConfigError(f"expected a PiConfig, got {type(config).__name__}")
        if config.limits != self.limits:
            raise PiConfigError(
                f"the rig's limits cannot change at run time: {config.limits} differs from "
                f"{self.limits}"
            )
        ceiling = np.asarray(config.tension_ceiling_n, float).reshape(-1)
        if ceiling.size not in (1, self.n):
            raise PiConfigError(
                f"tension_ceiling_n needs 1 or {self.n} values (one per tendon), "
                f"got {ceiling.size}"
            )
        ceiling = np.broadcast_to(ceiling, (self.n,))
        self._ceiling_n = ceiling.copy()
        self.config = config
        np.clip(
            self.integral_a,
            config.output_min_a - config.output_max_a,
            config.output_max_a - config.output_min_a,
            out=self.integral_a,
        )

    def update(self, **changes: object) -> PiConfig:
        """:meth:`configure` with ``changes`` applied to the present configuration."""
        self.configure(replace(self.config, **changes))
        return self.config

    def reset(self, output_a: np.ndarray | None = None) -> None:
        """Zero the integral state and restart the reference model (on enable, after a fault).

        ``output_a``: the current the motors are at now (the tension loop gives zero: they
        are disabled); the first command after the reset then moves from it by at most
        ``max_output_step_a``, as every other. None: the first command is free."""
        self.integral_a[:] = 0.0
        self.reference_n = None
        self.last_output_a = (
            None if output_a is None else self._vector(output_a, "output_a").copy()
        )

    def clip_setpoints(self, setpoints_n: np.ndarray) -> np.ndarray:
        """Set-points clipped to ``[pretension_n, tension_ceiling_n]`` per tendon."""
        sp = self._vector(setpoints_n, "setpoints_n")
        return np.clip(sp, self.config.pretension_n, self._ceiling_n)

    def _vector(self, values: np.ndarray, what: str) -> np.ndarray:
        v = np.asarray(values, dtype=float).reshape(-1)
        if v.shape != (self.n,):
            raise ValueError(f"{what}: expected {self.n} values (one per tendon), got {v.size}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{what} must be finite, got {v}")
        return v

    def _effective_dt(self, dt_s: float) -> float:
        if not dt_s > 0:  # also catches NaN
            self.dt_nonpositive += 1
            return 0.0
        if dt_s > self.config.max_dt_s:
            self.dt_clamped += 1
            return self.config.max_dt_s
        return float(dt_s)

    def step(self, setpoints_n: np.ndarray, measured_n: np.ndarray, dt_s: float) -> PiOutput:
        """One control step over the measured time step ``dt_s`` (s).

        Returns
        -------
        PiOutput
            ``output_a`` is the motor current command (A), within the output limits.
        """
        c = self.config
        sp = self.clip_setpoints(setpoints_n)
        measured = self._vector(measured_n, "measured_n")
        error = sp - measured
        dt = self._effective_dt(dt_s)
        if self.reference_n is None or c.reference_time_constant_s == 0:
            self.reference_n = measured.copy() if c.reference_time_constant_s else sp.copy()
        fb_error = self.reference_n - measured  # what the feed-forward did not achieve
        # the tension expected at the next sample: the command acts one period from now
        self.reference_n += (sp - self.reference_n) * -np.expm1(
            -dt / max(c.reference_time_constant_s, 1e-12)
        )
        unsat = c.motor.feedforward_a(sp) + c.kp_a_per_n * fb_error + self.integral_a
        lo = np.full(self.n, c.output_min_a)
        hi = np.full(self.n, c.output_max_a)
        if c.max_output_step_a > 0 and self.last_output_a is not None:
            lo = np.maximum(lo, self.last_output_a - c.max_output_step_a)
            hi = np.minimum(hi, self.last_output_a + c.max_output_step_a)
        out = np.clip(unsat, lo, hi)
        high, low = unsat > hi, unsat < lo
        self.last_output_a = out.copy()
        gain = c.ki_a_per_n_s * fb_error * dt
        if c.antiwindup == "back_calculation":
            # exact decay over dt, so the tracking term is stable for any step length
            gain += (out - unsat) * -np.expm1(-dt / c.tracking_time_constant_s)
        elif c.antiwindup == "conditional_integration":
            pushing = (high & (fb_error > 0)) | (low & (fb_error < 0))
            gain[pushing] = 0.0
        self.integral_a += gain
        return PiOutput(sp, error, self.integral_a.copy(), out, high | low, dt)

"""Motor, spool, tendon and load cell of every tendon, vectorised over tendons.

Per tendon ``j`` (finger held fixed at the object, so stretch comes from spool rotation
only; zero stretch = tendon just taut):

.. math::
    \\dot i = (i^* - i)/\\tau_i, \\qquad
    J_r \\dot\\omega = k_t i - b\\,\\omega - r\\,T, \\qquad \\dot\\theta = \\omega, \\\\
    T = \\max(0,\\ k\\, r\\theta + c\\, r\\omega)

integrated with semi-implicit Euler at the physics step (the current loop exactly). At rest
the tension is :math:`T = k_t i / r`.
"""

from __future__ import annotations

import numpy as np

from tendon_grasp_ros.hardware.sim.sim_config import LoadCellParams, MotorParams, TendonParams


class TendonDrives:
    """State and dynamics of ``n`` motor-spool-tendon chains.

    The state of all tendons is one (3, n) array ``x = [i; omega; theta]``. One
    semi-implicit Euler step with the previous tension :math:`T` is linear,
    :math:`x' = A x + b_u i^* + b_T T`; it is one product of ``[A | b_u | b_T]`` with the
    stacked ``[x; i^*; T]`` (kept in one (5, n) array), so it costs a few whole-array
    operations whatever ``n`` is; the tension then follows from the new state and is
    clamped at zero (a tendon cannot push).

    Parameters
    ----------
    n : int
        Number of tendons.
    motor, tendon : MotorParams, TendonParams
        Shared parameters.
    dt_s : float
        Physics step (s).
    """

    def __init__(self, n: int, motor: MotorParams, tendon: TendonParams, dt_s: float) -> None:
        self.n = n
        self.dt_s = dt_s
        self.kt = motor.torque_constant_nm_per_a
        self.r = motor.spool_radius_m
        tau = motor.current_time_constant_s
        g = 1.0 if tau == 0 else 1.0 - np.exp(-dt_s / tau)  # exact first-order current loop
        h = dt_s / motor.rotor_inertia_kg_m2
        b = motor.viscous_damping_nm_s_per_rad
        kt = self.kt
        self._A = np.array(
            [
                [1.0 - g, 0.0, 0.0],
                [h * kt * (1.0 - g), 1.0 - h * b, 0.0],
                [dt_s * h * kt * (1.0 - g), dt_s * (1.0 - h * b), 1.0],
            ]
        )
        self._b_u = np.array([[g], [h * kt * g], [dt_s * h * kt * g]])
        self._b_t = np.array([[0.0], [-h * self.r], [-dt_s * h * self.r]])
        # Tension from the state: T = k r theta + c r omega (before the clamp).
        self._pull = np.array(
            [0.0, tendon.damping_n_s_per_m * self.r, tendon.stiffness_n_per_m * self.r]
        )
        # [A | b_u | b_T] acting on the stacked [x; i*; T]
        self._A5 = np.hstack([self._A, self._b_u, self._b_t])
        self._stacked = np.zeros((5, n))
        self.tension_n = np.zeros(n)
        self.intact = np.ones(n)

    @property
    def x(self) -> np.ndarray:
        """The state [i; omega; theta] (3, n), a view."""
        return self._stacked[:3]

    @property
    def current_a(self) -> np.ndarray:
        """Motor currents (A)."""
        return self.x[0]

    @property
    def omega_rad_s(self) -> np.ndarray:
        """Spool speeds (rad/s)."""
        return self.x[1]

    @property
    def theta_rad(self) -> np.ndarray:
        """Spool angles from just taut (rad)."""
        return self.x[2]

    def steady_tension_n(self, current_a: np.ndarray | float) -> np.ndarray:
        """Tension (N) at rest for a constant motor current: :math:`k_t i / r`."""
        return np.maximum(0.0, self.kt * np.asarray(current_a, dtype=float) / self.r)

    def step(self, current_setpoint_a: np.ndarray) -> None:
        """Advance one physics step with the drivers' current set-points (A)."""
        stacked = self._stacked
        stacked[3] = current_setpoint_a
        stacked[4] = self.tension_n
        x = self._A5 @ stacked
        stacked[:3] = x
        T = self._pull @ x
        np.maximum(T, 0.0, out=T)
        T *= self.intact
        self.tension_n = T


class LoadCells:
    """Load cells at the motor side: reading = quantize(gain tension + offset + noise).

    Each channel's gain and offset (its calibration error) are drawn once, from
    ``calibration_rng``. A frozen cell repeats its last reading. Noise is drawn in blocks
    for speed; the sequence depends only on the seed.
    """

    BLOCK_STEPS = 1024

    def __init__(
        self,
        n: int,
        params: LoadCellParams,
        rng: np.random.Generator,
        calibration_rng: np.random.Generator | None = None,
    ) -> None:
        self.params = params
        self.rng = rng
        self.n = n
        self.reading_n = np.zeros(n)
        self.frozen = np.zeros(n, dtype=bool)
        self._any_frozen = False
        self._noise = np.zeros((0, n))
        self._next = 0
        cal = calibration_rng if calibration_rng is not None else np.random.default_rng(0)
        #: each channel's gain (reading per newton of tension)
        self.gain = 1.0 + (
            cal.normal(0.0, params.gain_error_std, n) if params.gain_error_std else np.zeros(n)
        )
        #: each channel's offset (N)
        self.offset_n = params.offset_n + (
            cal.normal(0.0, params.offset_error_std_n, n)
            if params.offset_error_std_n
            else np.zeros(n)
        )
        self._scaled = bool(params.gain_error_std)

    def _draw(self) -> np.ndarray:
        """The next row of noise with the offsets added (drawn in blocks)."""
        if self._next >= len(self._noise):
            p = self.params
            self._noise = self.rng.normal(0.0, p.noise_std_n, (self.BLOCK_STEPS, self.n))
            self._noise += self.offset_n
            self._next = 0
        row = self._noise[self._next]
        self._next += 1
        return row

    def set_frozen(self, indices) -> None:
        """Freeze the cells of ``indices`` (they repeat their reading); thaw the others."""
        self.frozen[:] = False
        self.frozen[list(indices)] = True
        self._any_frozen = bool(self.frozen.any())

    def measure(self, tension_n: np.ndarray) -> np.ndarray:
        """Update and return the readings (N) for the true tensions."""
        p = self.params
        sensed = tension_n * self.gain if self._scaled else tension_n
        # offsets and noise come in one row
        value = sensed + (self._draw() if p.noise_std_n > 0 else self.offset_n)
        if p.resolution_n > 0:
            value = np.round(value / p.resolution_n) * p.resolution_n
        if self._any_frozen:
            value = np.where(self.frozen, self.reading_n, value)
        self.reading_n = value
        return value

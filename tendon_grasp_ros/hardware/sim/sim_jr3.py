"""The simulated JR3: true object wrench + bias + noise, clipped at full scale, filtered."""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np

from tendon_grasp_ros.hardware.jr3 import FILTER_CUTOFF_HZ, FILTER_STAGES, Jr3
from tendon_grasp_ros.hardware.sim.sim_config import Jr3SimParams

#: Physics steps of JR3 noise drawn at once.
NOISE_BLOCK = 1024


class SimJr3(Jr3):
    """JR3 of the simulated rig; the rig calls :meth:`update` every physics step.

    Stage 0 is the unfiltered reading; stage ``k`` is a first-order low-pass of stage
    ``k - 1`` at ``FILTER_CUTOFF_HZ[k]`` (a cascade, like the sensor's DSP), vectorised so
    that each stage sees its input one physics step late.
    """

    def __init__(
        self,
        params: Jr3SimParams,
        dt_s: float,
        rng: np.random.Generator,
        clock: Callable[[], float] | None = None,
    ) -> None:
        super().__init__(params.filter_stage, params.near_saturation_fraction)
        #: the time source of the stamps (the rig's SimClock)
        self.clock = clock
        self.params = params
        self.rng = rng
        self._fs = np.array([*params.force_full_scale_n, *params.torque_full_scale_nm])
        self._neg_fs = -self._fs
        self._sensor_bias = np.array([*params.force_bias_n, *params.torque_bias_nm])
        self._noise = np.repeat([params.force_noise_std_n, params.torque_noise_std_nm], 3)
        self._noisy = bool(np.any(self._noise > 0))
        self._noise_block = np.zeros((0, 6))
        self._next = 0
        cut = np.array(FILTER_CUTOFF_HZ[1:])
        self._alpha = (1.0 - np.exp(-2.0 * np.pi * cut * dt_s))[:, None]
        self._stages = np.zeros((FILTER_STAGES, 6))
        self._stamp_s = 0.0
        self._lock = threading.Lock()
        self._started = False
        self._live = 0  # highest filter stage kept up to date
        self._views_for = -1
        self._views: tuple = ()

    def open(self) -> None:
        """Open the sensor for a host (again, after a :meth:`close`): the rig's sensor lives
        on with the rig, a host only opens and closes its view of it."""
        self._closed = False

    def full_scales(self) -> tuple[np.ndarray, np.ndarray]:
        return self._fs[:3].copy(), self._fs[3:].copy()

    def update(self, stamp_s: float, true_wrench: np.ndarray) -> None:
        """Take the true object wrench (6,) at ``stamp_s`` and advance the filters."""
        if self._noisy:
            if self._next >= len(self._noise_block):  # drawn in blocks, bias included
                block = self.rng.normal(0.0, 1.0, (NOISE_BLOCK, 6)) * self._noise
                self._noise_block = block + self._sensor_bias
                self._next = 0
            raw = true_wrench + self._noise_block[self._next]
            self._next += 1
        else:
            raw = true_wrench + self._sensor_bias
        np.minimum(raw, self._fs, out=raw)  # clipped at full scale (cheaper than np.clip)
        np.maximum(raw, self._neg_fs, out=raw)
        with self._lock:
            s = self._stages
            if not self._started:
                s[:] = raw
                self._started = True
            # Each stage lags its input by a step. Only the stages up to the selected one are
            # advanced; a stage selected later starts from its input's value.
            k = self._stage
            if k > self._live:
                s[self._live + 1 : k + 1] = s[self._live]
                self._live = k
            if k:
                if self._views_for != k:  # slices of the cascade, made once per stage
                    self._views = (s[1 : k + 1], s[:k], self._alpha[:k])
                    self._views_for = k
                out, inp, alpha = self._views
                out += alpha * (inp - out)
            s[0] = raw
            self._stamp_s = stamp_s

    def _read_biased(self, stage: int) -> tuple[float, np.ndarray]:
        with self._lock:
            return self._stamp_s, self._stages[stage].copy()

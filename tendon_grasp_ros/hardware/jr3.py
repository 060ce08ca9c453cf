"""The JR3 6-axis force/torque sensor interface: timestamped wrenches in SI units.

Implementations (:class:`~tendon_grasp_ros.hardware.jr3_pci.Jr3Pci` for the receiver card,
``SimJr3`` for the simulated rig) provide the biased reading of the selected low-pass stage
and the full scales; this base class owns bias (tare), saturation flags and the filter
selection. Stage 0 is unfiltered; stage ``n >= 1`` is a low-pass at ``500 / 4**(n-1)`` Hz.
"""

from __future__ import annotations

import abc
from collections import deque
from dataclasses import dataclass
from typing import Self

import numpy as np

from tendon_grasp_ros.common.errors import DriverError

FILTER_STAGES = 7
#: Cut-off (Hz) of each JR3 low-pass stage; stage 0 is unfiltered.
FILTER_CUTOFF_HZ = (np.inf, 500.0, 125.0, 31.25, 7.8125, 1.953125, 0.48828125)
#: Relative margin below full scale at which an axis counts as saturated.
SATURATION_MARGIN = 1e-9
#: Most recent distinct readings kept for :meth:`Jr3.tare`.
TARE_HISTORY = 10_000


@dataclass(frozen=True)
class Wrench:
    """One JR3 reading, bias removed, in the sensor (= object) frame.

    ``saturated``: an axis at or beyond its full scale; ``near_saturation``: an axis beyond
    the configured fraction of full scale. Both are judged on the reading before bias removal.
    """

    stamp_s: float
    force_n: np.ndarray
    torque_nm: np.ndarray
    saturated: bool = False
    near_saturation: bool = False

    def as_array(self) -> np.ndarray:
        """The wrench as one (6,) array [fx, fy, fz, mx, my, mz]."""
        return np.concatenate([self.force_n, self.torque_nm])


def check_filter_stage(stage: int) -> int:
    """``stage`` as an int in 0..6, or a ValueError naming the range."""
    if isinstance(stage, bool) or int(stage) != stage or not 0 <= stage < FILTER_STAGES:
        raise ValueError(f"JR3 filter stage must be an integer 0..6, got {stage!r}")
    return int(stage)


class Jr3(abc.ABC):
    """Common behaviour of JR3 drivers.

    Parameters
    ----------
    filter_stage : int
        Initial low-pass stage 0..6.
    near_saturation_fraction : float
        Fraction of full scale above which ``near_saturation`` is set.
    """

    def __init__(self, filter_stage: int, near_saturation_fraction: float) -> None:
        if not 0.0 < near_saturation_fraction <= 1.0:
            raise ValueError(
                f"near_saturation_fraction must be in (0, 1], got {near_saturation_fraction}"
            )
        self._stage = check_filter_stage(filter_stage)
        self._near = near_saturation_fraction
        self._bias = np.zeros(6)
        self._closed = False
        # the distinct readings (a new stamp each) of the selected stage, before bias removal
        self._recent: deque[np.ndarray] = deque(maxlen=TARE_HISTORY)
        self._recent_stamp: float | None = None
        #: readings averaged by the last :meth:`tare`
        self.tare_samples_used = 0
        self._full_scale_6: np.ndarray | None = None  # [force, torque] full scales, cached

    @abc.abstractmethod
    def _read_biased(self, stage: int) -> tuple[float, np.ndarray]:
        """(stamp_s, (6,) wrench in N and N·m of ``stage``) before bias removal."""

    @abc.abstractmethod
    def full_scales(self) -> tuple[np.ndarray, np.ndarray]:
        """Full scales: force (3,) in N and torque (3,) in N·m."""

    @property
    def filter_stage(self) -> int:
        """Selected low-pass stage 0..6."""
        return self._stage

    @filter_stage.setter
    def filter_stage(self, stage: int) -> None:
        stage = check_filter_stage(stage)
        if stage != self._stage:
            self._recent.clear()  # another stage: the kept readings are of the old one
        self._stage = stage

    def read(self) -> Wrench:
        """The latest wrench of the selected stage, bias removed, with saturation flags.

        The flags are read on the unfiltered stage 0, as the sensor's DSP flags saturation on
        its raw data: a low-pass of a reading clipped at full scale only creeps towards it
        (tens of milliseconds at 125 Hz), and an overload must be seen at its first sample.
        An axis's ratio to its full scale is ``|reading| / full scale`` and the flags compare
        the highest of the six (the same as comparing each); the full scales are the
        sensor's, read once per driver (they do not change while it is open).
        """
        if self._closed:
            raise DriverError("JR3 is closed")
        stamp_s, raw = self._read_biased(self._stage)
        unfiltered = raw if self._stage == 0 else self._read_biased(0)[1]
        fs = self._full_scale_6
        if fs is None:
            fs = self._full_scale_6 = np.concatenate(self.full_scales())
        peak = float((np.abs(unfiltered) / fs).max())
        if stamp_s != self._recent_stamp:
            self._recent.append(raw)
            self._recent_stamp = stamp_s
        w = raw - self._bias
        return Wrench(
            stamp_s=stamp_s,
            force_n=w[:3],
            torque_nm=w[3:],
            saturated=peak >= 1.0 - SATURATION_MARGIN,
            near_saturation=peak >= self._near,
        )

    def tare(self, samples: int = 1) -> np.ndarray:
        """Set the bias to the mean of the last ``samples`` readings; returns it (6,).

        The readings are the distinct ones (each a new sample of the sensor) that
        :meth:`read` returned, as a node that reads every sample sees them: so ``samples``
        readings average ``samples`` samples of noise, however fast the tare is asked for.
        With fewer kept (none read yet, or the filter stage just changed), those kept are
        averaged, or one reading is taken now; :attr:`tare_samples_used` says how many.
        """
        if samples < 1:
            raise ValueError(f"tare needs at least 1 sample, got {samples}")
        if self._closed:
            raise DriverError("JR3 is closed")
        if self._recent:
            raws = list(self._recent)[-samples:]
        else:
            raws = [self._read_biased(self._stage)[1]]
        self._bias = np.mean(raws, axis=0)
        self.tare_samples_used = len(raws)
        return self.bias()

    def set_bias(self, force_n: np.ndarray, torque_nm: np.ndarray) -> None:
        """Set the bias explicitly (N, N·m), e.g. restored from a previous tare."""
        bias = np.concatenate(
            [np.asarray(force_n, float).reshape(3), np.asarray(torque_nm, float).reshape(3)]
        )
        if not np.all(np.isfinite(bias)):
            raise ValueError(f"JR3 bias must be finite, got {bias}")
        self._bias = bias

    def bias(self) -> np.ndarray:
        """The current bias (6,): [fx, fy, fz] in N, [mx, my, mz] in N·m."""
        return self._bias.copy()

    def close(self) -> None:
        """Release the device. Idempotent."""
        self._closed = True

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

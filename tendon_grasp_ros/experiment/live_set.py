"""The measured grasp wrench set as it grows during a trial, hold by accepted hold.

As each hold is accepted, its mean wrench becomes a measured vertex, computed the way the
offline analysis computes it: the hold's window from the trial's own phase markers
(:func:`~tendon_grasp_ros.analysis.holds.hold_windows`), its first ``settle_s`` dropped,
the JR3 samples of the rest averaged on their header stamps
(:func:`~tendon_grasp_ros.analysis.holds.hold_statistics`). With the vertices so far come
the running measured quality and volume and, beside them, the prediction for the same
vertex pairs (the paper's Fig. 9 and 10 quantities for the steps measured so far); the last
update of a trial that ends valid carries the quality the analysis of its bag finds.

Both engines feed one of these (:class:`~tendon_grasp_ros.experiment.trial_session.TrialSession`
holds it) and publish what it returns; nothing here touches ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tendon_grasp_ros.analysis.holds import hold_statistics, hold_windows
from tendon_grasp_ros.analysis.measured import experimental_quality
from tendon_grasp_ros.analysis.slices import force_slice
from tendon_grasp_ros.bag.run_info import Prediction
from tendon_grasp_ros.experiment.plan import TrialPlan


@dataclass(frozen=True)
class MeasuredVertex:
    """One accepted hold: its step, attempt and vertex pair, and its mean wrench
    (fx, fy, fz in N; tx, ty, tz in N·m; the JR3's frame)."""

    step: int
    attempt: int
    pair: tuple[int, int]
    wrench: tuple[float, ...]
    samples: int


@dataclass(frozen=True)
class SetUpdate:
    """The measured set after one more accepted hold.

    ``quality``/``volume``: of the measured vertices so far, and ``predicted_*`` of the
    prediction's wrenches of the same pairs (NaN while fewer vertices than the set's
    dimension + 1 span no hull); ``vertices``: k x 6, in the order accepted; ``force_portion``:
    the vertices (m x 3, N) of the measured set's torque-zero slice, None while it does not
    hold the origin."""

    vertex: MeasuredVertex
    vertices: np.ndarray
    steps: tuple[int, ...]
    quality: float
    volume: float
    predicted_quality: float
    predicted_volume: float
    force_portion: np.ndarray | None

    @property
    def quality_ratio(self) -> float:
        return _ratio(self.quality, self.predicted_quality)

    @property
    def volume_ratio(self) -> float:
        return _ratio(self.volume, self.predicted_volume)

    def numbers(self) -> list[float]:
        """[measured quality (N), predicted quality (N), quality ratio, measured volume,
        predicted volume (N^d), volume ratio, vertices measured]: the running figures."""
        return [
            self.quality,
            self.predicted_quality,
            self.quality_ratio,
            self.volume,
            self.predicted_volume,
            self.volume_ratio,
            float(len(self.steps)),
        ]


#: The order of :meth:`SetUpdate.numbers` (the ``measured_quality`` topic's label).
NUMBERS_LABEL = (
    "measured_quality_n,predicted_quality_n,quality_ratio,"
    "measured_volume,predicted_volume,volume_ratio,vertices"
)


def _ratio(a: float, b: float) -> float:
    return a / b if math.isfinite(a) and math.isfinite(b) and b > 0 else math.nan


class LiveMeasuredSet:
    """Feed it the JR3 samples (:meth:`on_wrench`) and every phase marker the trial
    publishes (:meth:`on_markers`); :meth:`accept` a hold the sequencer accepted to get the
    :class:`SetUpdate`."""

    def __init__(self, plan: TrialPlan, prediction: Prediction, settle_s: float) -> None:
        self.plan = plan
        self.prediction = prediction
        self.settle_s = float(settle_s)
        self._markers: list[tuple[int, str]] = []
        self._times: list[float] = []
        self._wrenches: list[tuple[float, ...]] = []
        self.vertices: dict[int, MeasuredVertex] = {}
        self._predicted_portion: np.ndarray | bool | None = False  # False: not computed

    def on_wrench(self, stamp_s: float, wrench) -> None:
        w = tuple(float(v) for v in wrench)
        if len(w) == 6 and math.isfinite(stamp_s) and all(map(math.isfinite, w)):
            self._times.append(float(stamp_s))
            self._wrenches.append(w)

    def on_markers(self, markers, log_ns: int = 0) -> None:
        for text in markers:
            self._markers.append((int(log_ns), str(text)))

    def predicted_force_portion(self) -> np.ndarray | None:
        """The predicted set's torque-zero slice (vertices m x 3, N; as the paper's Fig. 9
        right draws it), None when it does not hold the origin."""
        if self._predicted_portion is False:
            p = self.prediction
            self._predicted_portion = force_slice(
                p.vertices, p.basis, p.torque_scale_m, scaled=True
            )
        return self._predicted_portion

    def accept(self, step: int, attempt: int) -> SetUpdate | None:
        """The set with the hold of ``step``/``attempt`` added (None when the markers hold no
        complete window of it, or no JR3 sample after its settle time: nothing measured)."""
        if step in self.vertices or not 0 <= step < len(self.plan.steps):
            return None
        group = hold_windows(self._markers).holds().get((int(step), int(attempt)))
        if not group:
            return None
        order = np.argsort(np.asarray(self._times), kind="stable")
        times = np.asarray(self._times)[order]
        W = np.asarray(self._wrenches, dtype=float).reshape(-1, 6)[order]
        stats = hold_statistics(times, W, [group], self.settle_s)
        if not stats.windows:
            return None
        mean = stats.mean[0]
        pair = tuple(self.plan.steps[step].pair)
        vertex = MeasuredVertex(int(step), int(attempt), pair, tuple(mean), int(stats.samples[0]))
        self.vertices[step] = vertex
        self._prune(group[0].start_s)
        steps = tuple(self.vertices)
        V = np.array([self.vertices[s].wrench for s in steps], dtype=float)
        p = self.prediction
        P = np.array([self.plan.steps[s].predicted_wrench for s in steps], dtype=float)
        P[:, 3:] *= p.torque_scale_m  # the plan keeps torques divided by the torque scale
        q, v = _quality(V, p)
        pq, pv = _quality(P, p)
        portion = None
        if len(V) > p.dimension:
            portion = force_slice(V, p.basis, p.torque_scale_m)
        return SetUpdate(vertex, V, steps, q, v, pq, pv, portion)

    def _prune(self, before_s: float) -> None:
        """Drop the samples before the start of the hold just accepted: a later hold
        (a later step, or a retry) starts after it."""
        keep = [k for k, t in enumerate(self._times) if t >= before_s]
        if len(keep) < len(self._times):
            self._times = [self._times[k] for k in keep]
            self._wrenches = [self._wrenches[k] for k in keep]


def _quality(W: np.ndarray, p: Prediction) -> tuple[float, float]:
    try:
        q = experimental_quality(W, p.basis, p.torque_scale_m)
    except ValueError:  # too few vertices to span the set yet
        return math.nan, math.nan
    return float(q.quality), float(q.volume)

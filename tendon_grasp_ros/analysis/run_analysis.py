"""One recorded trial: measured grasp wrench set and quality beside the prediction."""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..experiment.cdr import wrench_stamped_values
from ..experiment.measured import experimental_quality
from ..experiment.run_info import (
    PHASE_TOPIC,
    PLAN_RECORD,
    PREDICTION_RECORD,
    WRENCH_TOPIC,
    Prediction,
)
from .bag_reader import BagData, read_bag
from .holds import DEFAULT_SETTLE_S, HoldStatistics, hold_statistics, hold_windows


@dataclass
class RunAnalysis:
    """Predicted and measured quality and volume of one run, and what limited the analysis."""

    path: Path
    prediction: Prediction | None
    holds: HoldStatistics | None
    measured_quality: float | None = None
    measured_volume: float | None = None
    planned_quality: float | None = None  # prediction for the planned subset of pairs
    planned_volume: float | None = None
    planned_steps: int | None = None
    notes: list[str] = field(default_factory=list)
    message_counts: dict[str, int] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.measured_quality is not None and self.prediction is not None

    @property
    def reference_quality(self) -> float | None:
        """The prediction the measurement compares with: for the steps actually planned."""
        if self.prediction is None:
            return None
        return (
            self.planned_quality if self.planned_quality is not None else self.prediction.quality
        )

    @property
    def quality_ratio(self) -> float | None:
        ref = self.reference_quality
        if not self.ok or not ref or ref <= 0:
            return None
        return self.measured_quality / ref

    def volume_root(self, measured: bool) -> float | None:
        """volume^(1/d): the paper's Fig. 10 axis (N); predicted for the planned steps."""
        if self.prediction is None:
            return None
        if measured:
            v = self.measured_volume
        else:
            v = self.planned_volume if self.planned_volume is not None else self.prediction.volume
        return None if v is None else float(v) ** (1.0 / self.prediction.dimension)

    def as_dict(self) -> dict:
        p = self.prediction
        return {
            "run": str(self.path),
            "grasp": p.grasp if p else None,
            "design": p.design if p else None,
            "dimension": p.dimension if p else None,
            "predicted_quality": self.reference_quality,
            "predicted_quality_full_set": p.quality if p else None,
            "planned_steps": self.planned_steps,
            "measured_quality": self.measured_quality,
            "quality_ratio": self.quality_ratio,
            "predicted_volume": (
                self.planned_volume
                if self.planned_volume is not None
                else (p.volume if p else None)
            ),
            "measured_volume": self.measured_volume,
            "predicted_volume_root": self.volume_root(False),
            "measured_volume_root": self.volume_root(True),
            "holds_used": 0 if self.holds is None else len(self.holds.windows),
            "notes": self.notes,
            "message_counts": self.message_counts,
        }


def analyze_bag(bag: BagData, settle_s: float = DEFAULT_SETTLE_S) -> RunAnalysis:
    """Analyse a bag already read; never raises for missing data, reports it in ``notes``."""
    run = RunAnalysis(bag.path, None, None)
    run.message_counts = {t: bag.count(t) for t in sorted(bag.topics)}
    if bag.truncated:
        run.notes.append("the bag is truncated (its writer stopped early): read up to the cut")
    if PREDICTION_RECORD in bag.metadata:
        run.prediction = Prediction.from_record(bag.metadata[PREDICTION_RECORD])
    else:
        run.notes.append(f"no prediction record ({PREDICTION_RECORD}) in the bag")
    for topic in (PHASE_TOPIC, WRENCH_TOPIC):
        if topic not in bag.topics or bag.count(topic) == 0:
            run.notes.append(f"topic {topic} is missing or empty: no measured set")
    if run.notes and any("missing or empty" in n for n in run.notes):
        return run
    markers = [(t, m.data) for t, m in bag.decode(PHASE_TOPIC)]
    report = hold_windows(markers)
    run.notes.extend(report.notes)
    times, W = wrench_samples(bag)
    run.holds = hold_statistics(times, W, report.windows, settle_s)
    if run.holds.empty_steps:
        run.notes.append(
            f"{len(run.holds.empty_steps)} hold(s) without wrench samples after"
            f" settling: steps {run.holds.empty_steps}"
        )
    if run.prediction is None:
        return run
    if PLAN_RECORD in bag.metadata:
        _planned_prediction(run, json.loads(bag.metadata[PLAN_RECORD]["json"]))
    try:
        mq = experimental_quality(
            run.holds.mean, run.prediction.basis, run.prediction.torque_scale_m
        )
    except ValueError as err:
        run.notes.append(f"no measured set: {err}")
        return run
    run.measured_quality, run.measured_volume = mq.quality, mq.volume
    return run


def wrench_samples(bag: BagData) -> tuple[np.ndarray, np.ndarray]:
    """Log times (ns) and wrenches (k x 6, N and N·m) of the JR3 topic."""
    msgs = bag.messages.get(WRENCH_TOPIC, [])
    times = np.array([t for t, _ in msgs], dtype=np.int64)
    try:
        W = np.array([wrench_stamped_values(d) for _, d in msgs], dtype=float)
    except (ValueError, struct.error):  # not the plain little-endian layout
        W = np.array(
            [
                [
                    m.wrench.force.x,
                    m.wrench.force.y,
                    m.wrench.force.z,
                    m.wrench.torque.x,
                    m.wrench.torque.y,
                    m.wrench.torque.z,
                ]
                for _, m in bag.decode(WRENCH_TOPIC)
            ],
            dtype=float,
        )
    return times, W.reshape(-1, 6)


def _planned_prediction(run: RunAnalysis, plan: dict) -> None:
    """For a plan of a subset of the vertex pairs: the prediction of that subset."""
    steps = plan.get("steps", [])
    counts = plan.get("info", {}).get("vertex_counts")
    run.planned_steps = len(steps)
    if not counts or len(steps) >= int(np.prod(counts)):
        return
    p = run.prediction
    W = np.array([s["predicted_wrench"] for s in steps], dtype=float)
    W[:, 3:] *= p.torque_scale_m  # plan wrenches are in the theory's scaled coordinates
    try:
        q = experimental_quality(W, p.basis, p.torque_scale_m)
    except ValueError as err:
        run.notes.append(f"no prediction for the planned subset: {err}")
        return
    run.planned_quality, run.planned_volume = q.quality, q.volume
    run.notes.append(
        f"the plan is a subset ({len(steps)} of {int(np.prod(counts))} vertex"
        f" pairs): measured compared with the prediction for that subset"
        f" ({q.quality:.4f} N; full set {p.quality:.4f} N)"
    )


def analyze_run(path: str | Path, settle_s: float = DEFAULT_SETTLE_S) -> RunAnalysis:
    """Read and analyse one bag (directory or `.mcap`); only the topics it needs are kept."""
    return analyze_bag(read_bag(path, [PHASE_TOPIC, WRENCH_TOPIC]), settle_s)


def zero_intercept_fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Slope of the least-squares line through the origin and its R^2.

    :math:`b = \\sum xy / \\sum x^2`; :math:`R^2 = 1 - \\sum (y - bx)^2 / \\sum (y - \\bar y)^2`
    (the paper's Fig. 9 and 10 regressions are forced through zero).
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if len(x) < 2 or not np.any(x):
        raise ValueError(f"a regression needs at least 2 runs with x != 0, got {len(x)}")
    slope = float(x @ y / (x @ x))
    ss_res = float(np.sum((y - slope * x) ** 2))
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else (1.0 if ss_res == 0 else 0.0)
    return slope, r2

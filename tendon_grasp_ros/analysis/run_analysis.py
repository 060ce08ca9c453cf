"""One recorded trial: measured grasp wrench set and quality beside the prediction."""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from tendon_grasp_ros.analysis.hold_validation import HoldRules, check_hold, reference_rate_hz
from tendon_grasp_ros.analysis.holds import (
    HoldReport,
    HoldStatistics,
    HoldWindow,
    hold_statistics,
    hold_windows,
)
from tendon_grasp_ros.analysis.losses import STREAM_STATES, recording_losses
from tendon_grasp_ros.analysis.measured import experimental_quality
from tendon_grasp_ros.bag.cdr import (
    header_stamp_s,
    joint_state_values,
    wrench_stamped_values,
)
from tendon_grasp_ros.bag.reader import BagData, read_bag
from tendon_grasp_ros.bag.run_info import (
    PHASE_TOPIC,
    PLAN_RECORD,
    PREDICTION_RECORD,
    RULES_RECORD,
    SATURATED_TOPIC,
    TENSION_TOPIC,
    WRENCH_TOPIC,
    Prediction,
)


@dataclass
class RunAnalysis:
    """Predicted and measured quality and volume of one run, whether the run is valid, and
    what limited the analysis.

    ``valid`` is False whenever the measured quality cannot be trusted; ``reasons`` says
    why (damaged bag, aborted run, too few valid holds, ...). ``notes`` are remarks that
    do not invalidate the run.
    """

    path: Path
    prediction: Prediction | None
    holds: HoldStatistics | None
    measured_quality: float | None = None
    measured_volume: float | None = None
    planned_quality: float | None = None  # prediction for the measured subset of pairs
    planned_volume: float | None = None
    planned_steps: int | None = None
    rules: HoldRules = field(default_factory=HoldRules)
    reasons: list[str] = field(default_factory=list)
    rejected_holds: list[dict] = field(default_factory=list)
    excluded_steps: list[int] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    message_counts: dict[str, int] = field(default_factory=dict)
    #: {stream: [published, recorded]} between two of the rig's states (see ``losses``)
    recording_losses: dict[str, list[int]] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """A measured and a predicted quality exist (valid or not)."""
        return self.measured_quality is not None and self.prediction is not None

    @property
    def valid(self) -> bool:
        """The measured quality is a measurement of the predicted set: nothing spoilt it."""
        return self.ok and not self.reasons

    @property
    def reference_quality(self) -> float | None:
        """The prediction the measurement compares with: for the steps actually measured."""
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
        """volume^(1/d): the paper's Fig. 10 axis (N); predicted for the measured steps."""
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
            "valid": self.valid,
            "reasons": list(self.reasons),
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
            "rejected_holds": list(self.rejected_holds),
            "excluded_steps": list(self.excluded_steps),
            "hold_rules": self.rules.as_dict(),
            "notes": self.notes,
            "message_counts": self.message_counts,
            "recording_losses": self.recording_losses,
        }


def bag_rules(bag: BagData) -> HoldRules:
    """The hold rules the trial of ``bag`` ran with (defaults for bags without them)."""
    record = bag.metadata.get(RULES_RECORD)
    if record is None:
        return HoldRules()
    return HoldRules.from_dict(json.loads(record["json"]))


def analyze_bag(
    bag: BagData, settle_s: float | None = None, rules: HoldRules | None = None
) -> RunAnalysis:
    """Analyse a bag already read; never raises for bad data: it makes the run invalid and
    says why in ``reasons``.

    ``rules``: the hold rules (default: those recorded in the bag, as the trial ran);
    ``settle_s`` overrides their settle time.
    """
    run = RunAnalysis(bag.path, None, None)
    try:
        run.rules = rules if rules is not None else bag_rules(bag)
    except ValueError as err:
        run.reasons.append(f"the bag's hold rules are unreadable ({err}); defaults used")
    if settle_s is not None:
        run.rules = replace(run.rules, settle_s=settle_s)
    run.message_counts = {t: bag.count(t) for t in sorted(bag.topics)}
    for topic, loss in recording_losses(bag).items():
        if loss is None:
            continue
        run.recording_losses[topic] = [loss.published, loss.recorded]
        if loss.lost:
            run.notes.append(
                f"{topic}: the rig published {loss.published} messages between its first and"
                f" last recorded state, the bag holds {loss.recorded} of that span"
                + (" (messages lost in recording)" if loss.lost > 0 else "")
            )
    damage = list(getattr(bag, "damage", []) or [])
    if damage:
        run.reasons.extend(f"damaged bag: {d}" for d in damage)
    elif bag.truncated:
        run.reasons.append(
            "the bag is truncated (its writer stopped early): the run is incomplete"
        )
    if PREDICTION_RECORD in bag.metadata:
        run.prediction = Prediction.from_record(bag.metadata[PREDICTION_RECORD])
    else:
        run.reasons.append(f"no prediction record ({PREDICTION_RECORD}) in the bag")
    missing = [t for t in (PHASE_TOPIC, WRENCH_TOPIC) if bag.count(t) == 0]
    for topic in missing:
        run.reasons.append(f"topic {topic} is missing or empty: no measured set")
    if missing:
        return run
    markers = [(t, m.data) for t, m in bag.decode(PHASE_TOPIC)]
    report = hold_windows(markers)
    run.notes.extend(n for n in report.notes if n != "the run was aborted")
    if report.aborted:
        run.reasons.append("the run was aborted")
    elif not report.done:
        run.reasons.append("the run has no 'done' marker: it stopped before its plan ended")
    if not report.stamp_time:
        run.notes.append("phase markers without stamp times: holds placed on receive times")
    plan = json.loads(bag.metadata[PLAN_RECORD]["json"]) if PLAN_RECORD in bag.metadata else {}
    steps = plan.get("steps", [])
    run.planned_steps = len(steps) if steps else None
    times, W = wrench_samples(bag, report.stamp_time)
    holds = _validated_holds(bag, run, report, plan, times)
    run.holds = hold_statistics(times, W, holds, run.rules.settle_s)
    if run.holds.empty_steps:
        run.reasons.append(
            f"{len(run.holds.empty_steps)} hold(s) without wrench samples after"
            f" settling: steps {run.holds.empty_steps}"
        )
    used = len(run.holds.windows)
    if steps and used < run.rules.min_valid_fraction * len(steps):
        run.reasons.append(
            f"{used} of {len(steps)} planned steps have a valid hold, fewer than"
            f" {run.rules.min_valid_fraction:.0%}"
        )
    if run.prediction is None:
        return run
    measured_steps = [w.step for w in run.holds.windows]
    if steps:
        _subset_prediction(run, plan, measured_steps)
    try:
        mq = experimental_quality(
            run.holds.mean, run.prediction.basis, run.prediction.torque_scale_m
        )
    except ValueError as err:
        run.reasons.append(f"no measured set: {err}")
        return run
    run.measured_quality, run.measured_volume = mq.quality, mq.volume
    return run


def _validated_holds(
    bag: BagData, run: RunAnalysis, report: HoldReport, plan: dict, wrench_times: np.ndarray
) -> list[list[HoldWindow]]:
    """The holds that count, one per step (its first valid attempt), checked by the rules
    of :mod:`~tendon_grasp_ros.analysis.hold_validation`; the rejected ones are listed."""
    holds = report.holds()
    steps = plan.get("steps", [])
    names = plan.get("tendon_names", [])
    tension = tension_samples(bag, names, report.stamp_time) if names else None
    if tension is None:
        run.notes.append("no /tendons/tension samples of the plan's tendons: holds not checked")
    sat = saturated_stamps(bag, report.stamp_time)
    chosen, rejected = judge_holds(holds, steps, names, tension, wrench_times, sat, run.rules)
    run.rejected_holds.extend(rejected)
    run.excluded_steps = sorted({s for s, _ in holds} - set(chosen))
    if run.rejected_holds:
        run.notes.append(
            f"{len(run.rejected_holds)} hold(s) rejected"
            + (f"; steps {run.excluded_steps} excluded" if run.excluded_steps else "; retried")
        )
    return [chosen[s] for s in sorted(chosen)]


def judge_holds(
    holds: dict[tuple[int, int], list[HoldWindow]],
    steps: list[dict],
    names: list[str],
    tension: tuple[np.ndarray, np.ndarray] | None,
    wrench_times: np.ndarray,
    saturated_times: np.ndarray,
    rules: HoldRules,
) -> tuple[dict[int, list[HoldWindow]], list[dict]]:
    """Each step's first hold that counts, and the rejected ones (step, attempt, pair,
    reasons), in time order: the judgement the experiment makes online, on the recorded
    streams (``tension``: stamps and k x n tensions in ``names`` order, None to judge no
    hold), each hold counted against the streams' rates before it."""
    chosen: dict[int, list[HoldWindow]] = {}
    rejected: list[dict] = []
    for (step, attempt), group in sorted(holds.items(), key=lambda kv: kv[1][0].start_s):
        if step in chosen:
            continue
        reasons = []
        if tension is not None and 0 <= step < len(steps):
            start = group[0].start_s
            reasons = check_hold(
                [(w.start_s, w.end_s) for w in group],
                np.asarray(steps[step]["tensions_n"], dtype=float),
                tension[0],
                tension[1],
                wrench_times,
                saturated_times,
                rules,
                tension_rate_hz=reference_rate_hz(tension[0], start),
                wrench_rate_hz=reference_rate_hz(wrench_times, start),
                names=list(names),
            )
        if reasons:
            rejected.append(
                {"step": step, "attempt": attempt, "pair": group[0].pair, "reasons": reasons}
            )
            continue
        chosen[step] = group
    return chosen, rejected


def wrench_samples(bag: BagData, stamp_time: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Times (s: header stamps, or log times) and wrenches (k x 6, N and N·m) of the JR3
    topic, in time order."""
    msgs = bag.messages.get(WRENCH_TOPIC, [])
    try:
        W = np.array([wrench_stamped_values(d) for _, d in msgs], dtype=float)
        times = (
            np.array([header_stamp_s(d) for _, d in msgs], dtype=float)
            if stamp_time
            else np.array([t for t, _ in msgs], dtype=float) * 1e-9
        )
    except (ValueError, struct.error, IndexError):  # not the plain little-endian layout
        decoded = bag.decode(WRENCH_TOPIC)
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
                for _, m in decoded
            ],
            dtype=float,
        )
        times = np.array(
            [
                m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec if stamp_time else t * 1e-9
                for t, m in decoded
            ],
            dtype=float,
        )
    order = np.argsort(times, kind="stable")
    return times[order], W.reshape(-1, 6)[order]


def tension_samples(
    bag: BagData, names: list[str], stamp_time: bool = True
) -> tuple[np.ndarray, np.ndarray] | None:
    """Times (s) and tensions (k x n, N, in ``names`` order) of ``/tendons/tension``; None
    when the bag has none of those tendons."""
    msgs = bag.messages.get(TENSION_TOPIC, [])
    times, rows, index = [], [], None
    for t, data in msgs:
        try:
            stamp, msg_names, effort = joint_state_values(data)
        except (ValueError, struct.error, IndexError, UnicodeDecodeError):
            continue
        if index is None or index[0] != msg_names:
            pos = {n: k for k, n in enumerate(msg_names)}
            if not all(n in pos for n in names) or len(effort) != len(msg_names):
                continue
            index = (msg_names, [pos[n] for n in names])
        if len(effort) != len(msg_names):
            continue
        times.append(stamp if stamp_time else t * 1e-9)
        rows.append([effort[k] for k in index[1]])
    if not rows:
        return None
    times_a = np.asarray(times, dtype=float)
    order = np.argsort(times_a, kind="stable")
    return times_a[order], np.asarray(rows, dtype=float)[order]


def saturated_stamps(bag: BagData, stamp_time: bool = True) -> np.ndarray:
    """Times (s) of the saturated JR3 samples."""
    out = []
    for t, data in bag.messages.get(SATURATED_TOPIC, []):
        try:
            out.append(header_stamp_s(data) if stamp_time else t * 1e-9)
        except struct.error:
            continue
    return np.asarray(out, dtype=float)


def _subset_prediction(run: RunAnalysis, plan: dict, measured_steps: list[int]) -> None:
    """When the measured steps are a subset of the vertex pairs (a quick plan, or steps
    excluded), the prediction of that subset is what the measurement compares with."""
    steps = plan.get("steps", [])
    counts = plan.get("info", {}).get("vertex_counts")
    total = int(np.prod(counts)) if counts else len(steps)
    chosen = [steps[k] for k in measured_steps if 0 <= k < len(steps)]
    if not chosen or len(chosen) >= total:
        return
    p = run.prediction
    W = np.array([s["predicted_wrench"] for s in chosen], dtype=float)
    W[:, 3:] *= p.torque_scale_m  # plan wrenches are in the theory's scaled coordinates
    try:
        q = experimental_quality(W, p.basis, p.torque_scale_m)
    except ValueError as err:
        run.reasons.append(f"no prediction for the measured subset of pairs: {err}")
        return
    run.planned_quality, run.planned_volume = q.quality, q.volume
    run.notes.append(
        f"the measured steps are a subset ({len(chosen)} of {total} vertex"
        f" pairs): measured compared with the prediction for that subset"
        f" ({q.quality:.4f} N; full set {p.quality:.4f} N)"
    )


#: Topics the analysis reads (the others are only counted).
ANALYSED_TOPICS = sorted(
    {PHASE_TOPIC, WRENCH_TOPIC, TENSION_TOPIC, SATURATED_TOPIC}
    | set(STREAM_STATES)
    | set(STREAM_STATES.values())
)


def analyze_run(
    path: str | Path, settle_s: float | None = None, rules: HoldRules | None = None
) -> RunAnalysis:
    """Read and analyse one bag (directory or `.mcap`); only the topics it needs are kept.

    A bag that cannot be read at all is an invalid run with the reason, not an exception.
    """
    try:
        bag = read_bag(path, ANALYSED_TOPICS)
    except (OSError, ValueError) as err:
        run = RunAnalysis(Path(path), None, None)
        run.reasons.append(f"unreadable bag: {err}")
        return run
    return analyze_bag(bag, settle_s, rules)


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

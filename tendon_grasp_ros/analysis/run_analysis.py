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
from tendon_grasp_ros.analysis.measured import experimental_quality
from tendon_grasp_ros.analysis.recording_losses import STREAM_STATES, recording_losses
from tendon_grasp_ros.analysis.records import (
    PlanRecord,
    read_plan,
    read_rules,
    repair_notes,
    repeated_records,
)
from tendon_grasp_ros.bag.cdr import (
    header_stamp_s,
    joint_state_values,
    string_value,
    wrench_stamped_values,
)
from tendon_grasp_ros.bag.reader import BagData, read_bag
from tendon_grasp_ros.bag.run_info import (
    PHASE_TOPIC,
    PLAN_RECORD,
    PREDICTION_RECORD,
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
    """The hold rules the trial of ``bag`` ran with; ``ValueError`` when the bag holds none
    or they are unreadable (see :func:`~tendon_grasp_ros.analysis.records.read_rules`)."""
    return read_rules(bag)


#: Reasons of one kind quoted in a run's reason; the rest are counted.
_QUOTED = 3


def _quote(items: list[str]) -> str:
    more = len(items) - _QUOTED
    return "; ".join(items[:_QUOTED]) + (f"; and {more} more" if more > 0 else "")


def analyze_bag(
    bag: BagData, settle_s: float | None = None, rules: HoldRules | None = None
) -> RunAnalysis:
    """Analyse a bag already read; never raises: whatever it cannot check makes the run
    invalid and says why in ``reasons``.

    ``rules``: the hold rules (default: those recorded in the bag, as the trial ran; a bag
    without them is invalid); ``settle_s`` overrides their settle time.

    Fail closed: every record and topic the judgement rests on is checked before it is
    used (:mod:`~tendon_grasp_ros.analysis.records`), and a check that cannot be made (no
    plan to check the holds against, no tension samples of the plan's tendons, markers
    that do not follow the plan) is a reason, never a note; an error inside the analysis
    itself is a reason too, naming it.
    """
    run = RunAnalysis(bag.path, None, None)
    try:
        _analyze(bag, run, settle_s, rules)
    except Exception as err:  # an analysis that failed judges nothing
        run.reasons.append(
            f"the analysis failed ({type(err).__name__}: {err}): the run cannot be judged"
        )
    return run


#: The message type of each topic the judgement reads.
TOPIC_TYPES = {
    PHASE_TOPIC: "std_msgs/msg/String",
    WRENCH_TOPIC: "geometry_msgs/msg/WrenchStamped",
    SATURATED_TOPIC: "geometry_msgs/msg/WrenchStamped",
    TENSION_TOPIC: "sensor_msgs/msg/JointState",
}


def _analyze(
    bag: BagData, run: RunAnalysis, settle_s: float | None, rules: HoldRules | None
) -> None:
    if rules is not None:
        run.rules = rules
    else:
        try:
            run.rules = bag_rules(bag)
        except ValueError as err:
            run.reasons.append(f"{err}; the default hold rules used")
    if settle_s is not None:
        try:
            trial_settle_s = run.rules.settle_s
            run.rules = replace(run.rules, settle_s=settle_s)
        except ValueError as err:
            run.reasons.append(f"settle time refused ({err}); the rules' own used")
        else:
            if settle_s != trial_settle_s:
                run.notes.append(
                    f"holds judged after a settle time of {settle_s} s given, not the"
                    f" {trial_settle_s} s of the rules"
                )
    run.message_counts = {t: bag.count(t) for t in sorted(bag.topics)}
    _losses(bag, run)
    damage = list(getattr(bag, "damage", []) or [])
    if damage:
        run.reasons.extend(f"damaged bag: {d}" for d in damage)
    elif bag.truncated:
        run.reasons.append(
            "the bag is truncated (its writer stopped early): the run is incomplete"
        )
    run.reasons.extend(repair_notes(bag))
    repeated, unread = repeated_records(bag)
    for name, n in repeated.items():
        run.reasons.append(
            f"the bag holds {n} {name} records, not one: which one the run had is unknown"
        )
    if unread and not damage:
        run.reasons.append(f"metadata index unreadable, records not counted: {_quote(unread)}")
    if PREDICTION_RECORD in bag.metadata:
        try:
            run.prediction = Prediction.from_record(bag.metadata[PREDICTION_RECORD])
        except ValueError as err:
            run.reasons.append(f"unreadable prediction: {err}")
        else:
            _prediction_reasons(run, run.prediction)
    else:
        run.reasons.append(f"no prediction record ({PREDICTION_RECORD}) in the bag")
    plan = None
    try:
        plan = read_plan(bag)
    except ValueError as err:
        run.reasons.append(
            str(err) if PLAN_RECORD not in bag.metadata else f"unreadable plan: {err}"
        )
    if plan is not None:
        run.planned_steps = len(plan.steps)
        if run.prediction is not None:
            _plan_and_prediction(run, plan, run.prediction)
    for topic, expected in TOPIC_TYPES.items():
        if topic in bag.topics and bag.topics[topic] != expected:
            run.reasons.append(
                f"topic {topic} is of type '{bag.topics[topic]}', not {expected}: its messages"
                " are not what the analysis reads"
            )
    missing = [t for t in (PHASE_TOPIC, WRENCH_TOPIC) if bag.count(t) == 0]
    for topic in missing:
        run.reasons.append(f"topic {topic} is missing or empty: no measured set")
    if SATURATED_TOPIC not in bag.topics:
        run.reasons.append(
            f"topic {SATURATED_TOPIC} is not in the bag: whether the JR3 saturated during a"
            " hold cannot be checked"
        )
    if TENSION_TOPIC not in bag.topics or bag.count(TENSION_TOPIC) == 0:
        run.reasons.append(
            f"topic {TENSION_TOPIC} is missing or empty: no hold can be checked against its"
            " set-points"
        )
    if missing:
        return
    markers, unreadable = phase_markers(bag)
    report = hold_windows(markers)
    run.notes.extend(
        n for n in report.notes if n != "the run was aborted" and "unreadable" not in n
    )
    _marker_reasons(run, report, unreadable, plan)
    times, W, bad_wrenches = _wrench_samples(bag, report.stamp_time)
    if bad_wrenches:
        run.reasons.append(f"{bad_wrenches} {WRENCH_TOPIC} message(s) unreadable: not measured")
    _repeated_stamps(run, WRENCH_TOPIC, times, report.stamp_time)
    if plan is None:
        run.reasons.append("no hold is judged without the plan: no measured set")
        return
    holds = _validated_holds(bag, run, report, plan, times)
    run.holds = hold_statistics(times, W, holds, run.rules.settle_s)
    if run.holds.empty_steps:
        run.reasons.append(
            f"{len(run.holds.empty_steps)} hold(s) without wrench samples after"
            f" settling: steps {run.holds.empty_steps}"
        )
    used = len(run.holds.windows)
    steps = plan.steps
    if used < run.rules.min_valid_fraction * len(steps):
        run.reasons.append(
            f"{used} of {len(steps)} planned steps have a valid hold, fewer than"
            f" {run.rules.min_valid_fraction:.0%}"
        )
    if run.prediction is None:
        return
    measured_steps = [w.step for w in run.holds.windows]
    _subset_prediction(run, plan, measured_steps)
    try:
        mq = experimental_quality(
            run.holds.mean, run.prediction.basis, run.prediction.torque_scale_m
        )
    except ValueError as err:
        run.reasons.append(f"no measured set: {err}")
        return
    if not (np.isfinite(mq.quality) and np.isfinite(mq.volume)):
        run.reasons.append(
            f"the measured quality {mq.quality} or volume {mq.volume} is not finite"
        )
        return
    run.measured_quality, run.measured_volume = mq.quality, mq.volume


def _losses(bag: BagData, run: RunAnalysis) -> None:
    """The recording losses of the rig's streams (a bag that holds fewer, or more, of a
    stream's messages than the rig published over the same span is not the run's whole
    record: invalid), and the rigs that published states (more than one: their streams may
    be mixed in the bag)."""
    for topic, loss in recording_losses(bag).items():
        if loss is None:
            continue
        run.recording_losses[topic] = [loss.published, loss.recorded]
        if loss.lost:
            run.reasons.append(
                f"{topic}: the rig published {loss.published} messages between its first and"
                f" last recorded state, the bag holds {loss.recorded} of that span"
                + (
                    " (messages lost in recording)"
                    if loss.lost > 0
                    else " (messages repeated, or another publisher's)"
                )
            )
    for topic, rigs in sorted(state_rigs(bag).items()):
        if len(rigs) > 1:
            ids = ", ".join(sorted(rigs))
            run.reasons.append(
                f"{topic}: states of {len(rigs)} rigs ({ids}): the streams in the bag may mix them"
            )


def state_rigs(bag: BagData) -> dict[str, set]:
    """The rig ids in the readable states of each of the rig's state topics in ``bag``."""
    out: dict[str, set] = {}
    for topic in sorted(set(STREAM_STATES.values())):
        ids = set()
        for _, data in bag.messages.get(topic, []):
            try:
                state = json.loads(string_value(data))
            except (ValueError, struct.error, UnicodeDecodeError):
                continue
            if isinstance(state, dict) and "rig_id" in state:
                ids.add(
                    state["rig_id"] if isinstance(state["rig_id"], str) else repr(state["rig_id"])
                )
        if ids:
            out[topic] = ids
    return out


_STORE = None


def _deserialize(data: bytes, type_name: str):
    """One message decoded by rosbags (big-endian CDR, or a layout the plain decoders of
    :mod:`~tendon_grasp_ros.bag.cdr` do not read); raises on bytes that are not one."""
    global _STORE
    if _STORE is None:
        from rosbags.typesys import Stores, get_typestore

        _STORE = get_typestore(Stores.ROS2_JAZZY)
    return _STORE.deserialize_cdr(data, type_name)


def phase_markers(bag: BagData) -> tuple[list[tuple[int, str]], int]:
    """``(log_time_ns, text)`` of each phase marker in log-time order, and how many marker
    messages could not be decoded at all (neither as plain CDR nor by rosbags)."""
    out, bad = [], 0
    type_name = bag.topics.get(PHASE_TOPIC, "std_msgs/msg/String")
    for t, data in bag.messages.get(PHASE_TOPIC, []):
        try:
            out.append((t, string_value(data)))
            continue
        except (ValueError, struct.error, IndexError, UnicodeDecodeError):
            pass
        try:
            out.append((t, str(_deserialize(data, type_name).data)))
        except Exception:  # rosbags raises its own types on bad bytes
            bad += 1
    return out, bad


def _marker_reasons(
    run: RunAnalysis, report: HoldReport, unreadable: int, plan: PlanRecord | None
) -> None:
    """What the phase markers say against the run: aborted, unfinished, unreadable,
    repeated, out of sequence, or not of the plan."""
    if report.aborted:
        run.reasons.append("the run was aborted")
    elif not report.done:
        run.reasons.append("the run has no 'done' marker: it stopped before its plan ended")
    bad = unreadable + report.bad_markers
    if bad:
        run.reasons.append(
            f"{bad} unreadable phase marker(s): the holds they begin or end are unknown"
        )
    if report.repeated_markers:
        run.reasons.append(
            f"{report.repeated_markers} phase marker(s) repeat another exactly: the markers"
            " were recorded twice, or are of two runs"
        )
    if report.unstamped_markers:
        run.reasons.append(
            f"{report.unstamped_markers} phase marker(s) without a stamp time among stamped"
            " ones: the holds cannot all be placed on one time base"
        )
    elif not report.stamp_time and report.windows:
        run.notes.append("phase markers without stamp times: holds placed on receive times")
    if report.sequence_errors:
        run.reasons.append(
            f"phase markers out of sequence (a marker lost?): {_quote(report.sequence_errors)}"
        )
    if plan is None:
        return
    foreign = []
    held = set()
    for w in report.windows:
        held.add(w.step)
        if w.pair is None:
            foreign.append(f"the hold of step {w.step} names no vertex pair")
        elif not 0 <= w.step < len(plan.steps):
            foreign.append(f"a hold of step {w.step}, which the plan of {len(plan.steps)} lacks")
        elif tuple(w.pair) != plan.steps[w.step].pair:
            foreign.append(
                f"the hold of step {w.step} is of pair {list(w.pair)}, the plan's"
                f" {list(plan.steps[w.step].pair)}"
            )
    if foreign:
        run.reasons.append(
            f"the phase markers are not of the plan: {_quote(sorted(set(foreign)))}"
        )
    if report.done and not report.aborted:
        never = sorted(set(range(len(plan.steps))) - held - set(report.incomplete_steps))
        if never:
            run.reasons.append(
                f"{len(never)} planned step(s) without a hold marker in a finished run: steps"
                f" {never[:10]}{' ...' if len(never) > 10 else ''}"
            )


def _repeated_stamps(run: RunAnalysis, topic: str, times: np.ndarray, stamped: bool) -> None:
    """A stamped stream's samples each carry a stamp of their own: a stamp twice is a
    message recorded twice, or two publishers on the topic (a hold's mean or RMS over them
    is not the rig's)."""
    if not stamped or len(times) < 2:
        return
    repeats = int(len(times) - len(np.unique(times)))
    if repeats:
        run.reasons.append(
            f"{repeats} {topic} message(s) repeat the stamp of another: recorded twice, or"
            " from two publishers"
        )


def _plan_and_prediction(run: RunAnalysis, plan: PlanRecord, p: Prediction) -> None:
    """The plan and the prediction must be of one grasp and design, on one torque scale
    (the plan's predicted wrenches are compared in the prediction's coordinates)."""
    for what, planned, predicted in (
        ("grasp", plan.grasp, p.grasp),
        ("design", plan.design, p.design),
    ):
        if planned != predicted:
            run.reasons.append(
                f"the plan is of {what} '{planned}', the prediction of '{predicted}'"
            )
    if not np.isclose(plan.torque_scale_m, p.torque_scale_m, rtol=1e-9, atol=0.0):
        run.reasons.append(
            f"the plan's torque scale {plan.torque_scale_m} m is not the prediction's"
            f" {p.torque_scale_m} m"
        )
        return
    # The plan's pairs span a part of the predicted set (all of it, for a full plan): a
    # plan whose pairs reach beyond it is not of this prediction.
    W = np.array([s.predicted_wrench for s in plan.steps], dtype=float)
    W[:, 3:] *= p.torque_scale_m
    try:
        q = experimental_quality(W, p.basis, p.torque_scale_m).quality
    except ValueError:
        return  # too few pairs to span the set: the subset's own check says so
    counts = plan.vertex_counts
    full = len({s.pair for s in plan.steps}) == counts[0] * counts[1]
    if (full and not np.isclose(q, p.quality, rtol=1e-6, atol=1e-9)) or q > p.quality * (
        1 + 1e-6
    ) + 1e-9:
        run.reasons.append(
            f"the plan's pairs give quality {q:.6g} N against the prediction's"
            f" {p.quality:.6g} N{' (the plan has every pair)' if full else ''}: the plan and"
            " the prediction are not of one set"
        )


def _prediction_reasons(run: RunAnalysis, p: Prediction) -> None:
    """A prediction's quality and volume are those of its own vertices in its own basis:
    a record whose numbers disagree with its vertices was altered, or is of two sets."""
    V = np.array(p.vertices, dtype=float)
    V[:, 3:] *= p.torque_scale_m
    try:
        q = experimental_quality(V, p.basis, p.torque_scale_m)
    except ValueError as err:
        run.reasons.append(f"the prediction's vertices span no set ({err})")
        return
    if not (
        np.isclose(q.quality, p.quality, rtol=1e-6, atol=1e-9)
        and np.isclose(q.volume, p.volume, rtol=1e-6, atol=1e-12)
    ):
        run.reasons.append(
            f"the prediction says quality {p.quality:.6g} N and volume {p.volume:.6g}, its"
            f" vertices {q.quality:.6g} N and {q.volume:.6g}: the record does not hold together"
        )


def _validated_holds(
    bag: BagData, run: RunAnalysis, report: HoldReport, plan: PlanRecord, wrench_times: np.ndarray
) -> list[list[HoldWindow]]:
    """The holds that count, one per step (its first valid attempt), checked by the rules
    of :mod:`~tendon_grasp_ros.analysis.hold_validation`; the rejected ones are listed."""
    holds = report.holds()
    names = plan.tendon_names
    tension, unreadable, foreign = _tension_samples(bag, names, report.stamp_time)
    if unreadable:
        run.reasons.append(f"{unreadable} {TENSION_TOPIC} message(s) unreadable")
    if foreign:
        run.reasons.append(
            f"{foreign} {TENSION_TOPIC} message(s) do not carry every tendon of the plan"
            f" ({', '.join(names[:4])}{', ...' if len(names) > 4 else ''}): their tensions"
            " are not checked"
        )
    if tension is None:
        run.reasons.append(
            f"no {TENSION_TOPIC} sample of the plan's tendons: no hold can be checked"
        )
    else:
        _repeated_stamps(run, TENSION_TOPIC, tension[0], report.stamp_time)
    sat, bad_sat = _saturated_stamps(bag, report.stamp_time)
    if bad_sat:
        run.reasons.append(
            f"{bad_sat} {SATURATED_TOPIC} message(s) unreadable: when the JR3 saturated is unknown"
        )
    chosen, rejected = judge_holds(
        holds, plan.step_dicts(), names, tension, wrench_times, sat, run.rules
    )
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
    streams (``tension``: stamps and k x n tensions in ``names`` order), each hold counted
    against the streams' rates before it.

    A hold that cannot be checked does not count: one of a step the plan does not have, of
    another pair than the plan's, or with no tension samples (``tension`` None)."""
    chosen: dict[int, list[HoldWindow]] = {}
    rejected: list[dict] = []
    for (step, attempt), group in sorted(holds.items(), key=lambda kv: kv[1][0].start_s):
        if step in chosen:
            continue
        pair = group[0].pair
        if not 0 <= step < len(steps):
            reasons = [f"step {step} is not in the plan ({len(steps)} steps)"]
        elif (
            pair is not None and "pair" in steps[step] and list(pair) != list(steps[step]["pair"])
        ):
            reasons = [f"pair {list(pair)} is not the plan's {list(steps[step]['pair'])}"]
        elif tension is None:
            reasons = [f"no {TENSION_TOPIC} samples of the plan's tendons: not checked"]
        else:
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
    topic, in time order (a message that does not decode is left out: see
    :func:`_wrench_samples`)."""
    times, W, _ = _wrench_samples(bag, stamp_time)
    return times, W


def _wrench_samples(bag: BagData, stamp_time: bool = True) -> tuple[np.ndarray, np.ndarray, int]:
    """:func:`wrench_samples` and the number of messages that decode neither as plain
    little-endian CDR nor by rosbags."""
    msgs = bag.messages.get(WRENCH_TOPIC, [])
    times, rows, bad = [], [], 0
    type_name = bag.topics.get(WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped")
    for t, data in msgs:
        try:
            w = wrench_stamped_values(data)
            stamp = header_stamp_s(data)
        except (ValueError, struct.error, IndexError):  # not the plain little-endian layout
            try:
                m = _deserialize(data, type_name)
                f, q = m.wrench.force, m.wrench.torque
                w = (f.x, f.y, f.z, q.x, q.y, q.z)
                stamp = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
            except Exception:  # rosbags raises its own types on bad bytes
                bad += 1
                continue
        rows.append(w)
        times.append(stamp if stamp_time else t * 1e-9)
    times_a = np.asarray(times, dtype=float)
    W = np.asarray(rows, dtype=float).reshape(-1, 6)
    order = np.argsort(times_a, kind="stable")
    return times_a[order], W[order], bad


def tension_samples(
    bag: BagData, names: list[str], stamp_time: bool = True
) -> tuple[np.ndarray, np.ndarray] | None:
    """Times (s) and tensions (k x n, N, in ``names`` order) of ``/tendons/tension``; None
    when the bag has none of those tendons (messages that do not decode, or lack a tendon
    of ``names``, are left out: see :func:`_tension_samples`)."""
    return _tension_samples(bag, names, stamp_time)[0]


def _tension_samples(
    bag: BagData, names: list[str], stamp_time: bool = True
) -> tuple[tuple[np.ndarray, np.ndarray] | None, int, int]:
    """:func:`tension_samples`, the number of messages that do not decode, and the number
    that do not carry every tendon of ``names`` with one effort each."""
    msgs = bag.messages.get(TENSION_TOPIC, [])
    times, rows, index = [], [], None
    unreadable = foreign = 0
    for t, data in msgs:
        try:
            stamp, msg_names, effort = joint_state_values(data)
        except (ValueError, struct.error, IndexError, UnicodeDecodeError):
            unreadable += 1
            continue
        if len(effort) != len(msg_names):
            foreign += 1
            continue
        if index is None or index[0] != msg_names:
            pos = {n: k for k, n in enumerate(msg_names)}
            if not all(n in pos for n in names):
                foreign += 1
                continue
            index = (msg_names, [pos[n] for n in names])
        times.append(stamp if stamp_time else t * 1e-9)
        rows.append([effort[k] for k in index[1]])
    if not rows:
        return None, unreadable, foreign
    times_a = np.asarray(times, dtype=float)
    order = np.argsort(times_a, kind="stable")
    return (times_a[order], np.asarray(rows, dtype=float)[order]), unreadable, foreign


def saturated_stamps(bag: BagData, stamp_time: bool = True) -> np.ndarray:
    """Times (s) of the saturated JR3 samples."""
    return _saturated_stamps(bag, stamp_time)[0]


def _saturated_stamps(bag: BagData, stamp_time: bool = True) -> tuple[np.ndarray, int]:
    """:func:`saturated_stamps` and the number of messages too short for a stamp (a
    saturated sample whose time is unknown could lie in any hold)."""
    out, bad = [], 0
    for t, data in bag.messages.get(SATURATED_TOPIC, []):
        try:
            out.append(header_stamp_s(data) if stamp_time else t * 1e-9)
        except struct.error:
            bad += 1
    return np.asarray(out, dtype=float), bad


def _subset_prediction(run: RunAnalysis, plan: PlanRecord, measured_steps: list[int]) -> None:
    """When the measured steps are a subset of the vertex pairs (a quick plan, or steps
    excluded), the prediction of that subset is what the measurement compares with."""
    steps = plan.steps
    counts = plan.vertex_counts
    total = counts[0] * counts[1]
    chosen = [steps[k] for k in measured_steps if 0 <= k < len(steps)]
    if not chosen or len(chosen) >= total:
        return
    p = run.prediction
    W = np.array([s.predicted_wrench for s in chosen], dtype=float)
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
    except Exception as err:  # a bag the reader fails on is judged invalid
        run = RunAnalysis(Path(path), None, None)
        run.reasons.append(f"unreadable bag: the reader failed ({type(err).__name__}: {err})")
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

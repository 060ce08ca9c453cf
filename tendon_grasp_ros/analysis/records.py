"""A trial bag's metadata records as the analysis reads them: each one checked, or refused.

The analysis judges a run against what its records say: the plan (the set-point of every
hold, the vertex pair of every step, the tendons), the prediction and the hold rules. A
record that is missing, is not JSON, or holds a value of the wrong type or a number that is
not finite cannot be judged against, so each reader here returns the record checked whole
or raises ``ValueError`` naming what is wrong, and the analysis makes the run invalid with
that reason: it never skips a check because the record it needs was not there.

A bag rewritten by ``tendon-grasp repair`` carries the repair's own record
(:data:`~tendon_grasp_ros.bag.bag_repair.REPAIR_RECORD`): the repaired file reads like an intact
one, so that record is what says that damaged parts were left out (:func:`repair_notes`).
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, fields
from typing import Any

from tendon_grasp_ros.analysis.hold_validation import HoldRules
from tendon_grasp_ros.bag.bag_repair import REPAIR_RECORD
from tendon_grasp_ros.bag.reader import BagData
from tendon_grasp_ros.bag.run_info import (
    PLAN_RECORD,
    PREDICTION_RECORD,
    RESULT_RECORD,
    RULES_RECORD,
    finite_array,
    finite_number,
    record_object,
)

#: The plan format the analysis reads (``experiment.plan.PLAN_FORMAT``); a plan of another
#: format may mean something else by its fields, and is refused rather than guessed at.
PLAN_FORMAT = "tendon_grasp_ros/trial_plan/1"
#: The records a judgement rests on: each must be in a bag once.
JUDGED_RECORDS = (PLAN_RECORD, PREDICTION_RECORD, RULES_RECORD, RESULT_RECORD)


@dataclass(frozen=True)
class PlanStep:
    """One planned step as the analysis needs it: its vertex pair, the tension set-points
    of its hold (N, in the plan's tendon order) and its predicted wrench (theory
    coordinates: torques scaled by ``1/L``)."""

    pair: tuple[int, int]
    tensions_n: list[float]
    predicted_wrench: list[float]


@dataclass(frozen=True)
class PlanRecord:
    """The checked plan of a bag (see :func:`read_plan`)."""

    tendon_names: list[str]
    steps: list[PlanStep]
    pretension_n: float
    torque_scale_m: float
    vertex_counts: tuple[int, int]
    grasp: str
    design: str

    def step_dicts(self) -> list[dict]:
        """The steps as :func:`~.run_analysis.judge_holds` takes them."""
        return [
            {
                "pair": list(s.pair),
                "tensions_n": s.tensions_n,
                "predicted_wrench": s.predicted_wrench,
            }
            for s in self.steps
        ]


def read_plan(bag: BagData) -> PlanRecord:
    """The plan record of ``bag``, every field the analysis uses checked; ``ValueError``
    naming what is missing or wrong (no record, not JSON, another format, tendon names that
    are not unique names, a step whose set-points are not one finite number per tendon, a
    pair outside the vertex counts, ...)."""
    if PLAN_RECORD not in bag.metadata:
        raise ValueError(
            f"no plan record ({PLAN_RECORD}) in the bag: the holds cannot be checked against"
            " their set-points, nor the steps counted"
        )
    d = record_object(bag.metadata[PLAN_RECORD], PLAN_RECORD)
    what = f"the {PLAN_RECORD} record"
    if d.get("format") != PLAN_FORMAT:
        raise ValueError(
            f"{what} has format {d.get('format')!r}; this analysis reads {PLAN_FORMAT}"
        )
    names = d.get("tendon_names")
    if (
        not isinstance(names, list)
        or not names
        or not all(isinstance(n, str) and n for n in names)
        or len(set(names)) != len(names)
    ):
        raise ValueError(f"{what}'s tendon_names are not unique names: {str(names)[:80]}")
    info = d.get("info", {})
    if not isinstance(info, dict):
        raise ValueError(f"{what}'s info is not an object")
    counts = info.get("vertex_counts")
    if not (
        isinstance(counts, list) and len(counts) == 2 and all(_is_int(c) and c > 0 for c in counts)
    ):  # without them a subset of the pairs would be compared with the whole set
        raise ValueError(f"{what}'s info.vertex_counts are not two counts: {counts!r}")
    counts = (counts[0], counts[1])
    raw_steps = d.get("steps")
    if not isinstance(raw_steps, list) or not raw_steps:
        raise ValueError(f"{what} has no steps")
    steps = []
    for k, s in enumerate(raw_steps):
        if not isinstance(s, dict):
            raise ValueError(f"{what}'s step {k} is not an object")
        pair = s.get("pair")
        if not (
            isinstance(pair, list) and len(pair) == 2 and all(_is_int(v) and v >= 0 for v in pair)
        ):
            raise ValueError(f"{what}'s step {k} has no vertex pair: {pair!r}")
        if not (pair[0] < counts[0] and pair[1] < counts[1]):
            raise ValueError(
                f"{what}'s step {k}: pair {pair} is outside the vertex counts {list(counts)}"
            )
        tensions = finite_array(
            s.get("tensions_n"), f"{what}'s step {k} tensions_n", (len(names),)
        )
        wrench = finite_array(
            s.get("predicted_wrench"), f"{what}'s step {k} predicted_wrench", (6,)
        )
        steps.append(PlanStep((pair[0], pair[1]), tensions.tolist(), wrench.tolist()))
    if len({s.pair for s in steps}) > counts[0] * counts[1]:
        raise ValueError(f"{what} has more distinct pairs than its vertex counts {list(counts)}")
    pretension = finite_number(d.get("pretension_n"), f"{what}'s pretension_n", low=0.0)
    scale = finite_number(d.get("torque_scale_m"), f"{what}'s torque_scale_m")
    if not scale > 0:
        raise ValueError(f"{what}'s torque_scale_m is {scale}, not > 0")
    _check_plan_rest(d, info, raw_steps, len(names), what)
    labels = {}
    for key in ("grasp", "design"):  # what the prediction is checked against
        value = info.get(key)
        if not isinstance(value, str) or not value:
            raise ValueError(f"{what}'s info.{key} is not a name: {value!r}")
        labels[key] = value
    return PlanRecord(
        list(names), steps, pretension, scale, counts, labels["grasp"], labels["design"]
    )


def _check_plan_rest(d: dict, info: dict, steps: list, n: int, what: str) -> None:
    """The plan's fields the analysis does not use are checked too: a record with any part
    missing or of the wrong type was damaged or altered, and none of it is trusted."""
    for key, low in (("ramp_up_s", 0.0), ("hold_s", 0.0), ("ramp_down_s", 0.0)):
        if not finite_number(d.get(key), f"{what}'s {key}") > low:
            raise ValueError(f"{what}'s {key} is {d.get(key)}, not > 0 s")
    finite_number(d.get("rest_s"), f"{what}'s rest_s", low=0.0)
    if not finite_number(d.get("rate_hz"), f"{what}'s rate_hz") > 0:
        raise ValueError(f"{what}'s rate_hz is {d.get('rate_hz')}, not > 0")
    finite_array(d.get("ceilings_n"), f"{what}'s ceilings_n", (n,))
    for k, s in enumerate(steps):
        if not isinstance(s.get("clipped"), bool):
            raise ValueError(f"{what}'s step {k} has no clipped flag: {s.get('clipped')!r}")
    selection = info.get("selection")
    if selection is not None:
        ok = (
            isinstance(selection, dict)
            and isinstance(selection.get("pairs"), bool)
            and all(
                k in selection and (selection[k] is None or _is_int(selection[k]))
                for k in ("max_steps", "seed")
            )
        )
        if not ok:
            raise ValueError(f"{what}'s info.selection is not a selection: {selection!r}")


def read_rules(bag: BagData) -> HoldRules:
    """The hold rules the trial of ``bag`` ran with; ``ValueError`` when the record is
    missing (the rules the holds were judged by online are then unknown: judging them by
    the defaults could be more lenient than the trial was), unreadable, or out of range."""
    if RULES_RECORD not in bag.metadata:
        raise ValueError(
            f"no hold rules record ({RULES_RECORD}) in the bag: the rules the trial ran with"
            " are unknown"
        )
    data = record_object(bag.metadata[RULES_RECORD], RULES_RECORD)
    missing = sorted(f.name for f in fields(HoldRules) if f.name not in data)
    if missing:  # a rule left out would be judged by its default, unseen
        raise ValueError(f"the {RULES_RECORD} record lacks the rule(s) {missing}")
    try:
        return HoldRules.from_dict(data)
    except TypeError as err:
        raise ValueError(f"the {RULES_RECORD} record does not hold rules ({err})") from None


def repair_notes(bag: BagData) -> list[str]:
    """What a repair record of ``bag`` says was left out (empty for a bag never repaired)."""
    record = bag.metadata.get(REPAIR_RECORD)
    if record is None:
        return []
    source = record.get("source_file", "?") if isinstance(record, dict) else "?"
    try:
        damage = json.loads(record["damage_json"])
        if not isinstance(damage, list):
            raise TypeError
        said = "; ".join(str(x) for x in damage) or "damage not listed"
    except (KeyError, TypeError, ValueError):
        said = "what it left out is not readable"
    return [
        f"repaired bag: {source} was rewritten by `tendon-grasp repair`, which left out what"
        f" it could not read ({said}): the run is incomplete"
    ]


def repeated_records(bag: BagData) -> tuple[dict[str, int], list[str]]:
    """The records of :data:`JUDGED_RECORDS` that a bag's files hold more than once, with
    their counts (the reader keeps the last of each name, so two plans would go unseen), and
    the files whose metadata index could not be read to count them.

    Counted from each complete file's metadata index (its summary): a file without one is
    cut short, which the reader reports as damage."""
    from mcap.reader import make_reader

    counts: Counter[str] = Counter()
    unread = []
    for file in bag.files:
        try:
            with open(file, "rb") as f:
                summary = make_reader(f).get_summary()
        except Exception as err:  # the mcap library raises its own types
            unread.append(f"{file.name}: {type(err).__name__}: {err}")
            continue
        if summary is not None:
            counts.update(m.name for m in summary.metadata_indexes)
    repeated = {n: c for n, c in sorted(counts.items()) if n in JUDGED_RECORDS and c > 1}
    return repeated, unread


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)

"""Fail closed (hazard analysis): a judgement that certifies a result says ``valid: false``
with a reason naming what it could not check, and never certifies more than the original
bag allows.

The bags are synthetic but shaped like a trial's (``write_run``): the records a session
writes (run configuration, prediction, plan, hold rules), the phase markers, the load-cell
tensions and JR3 wrenches at 100 Hz with a little noise, the saturated-sample topic, and the
rig nodes' states with the counts of what they published (so that a message lost or added
on the way into the bag shows). The damage is made with ``damaged_bags.rewrite_bag``, a
cut, a flipped byte and ``tendon-grasp repair``; nothing here needs ROS.
"""

from __future__ import annotations

import json
import math
import shutil
import struct
import tempfile
from pathlib import Path

import numpy as np
import pytest
from damaged_bags import Layout, rewrite_bag
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tendon_grasp_ros.analysis.hold_validation import HoldRules, check_hold
from tendon_grasp_ros.analysis.holds import hold_windows
from tendon_grasp_ros.analysis.run_analysis import analyze_bag, analyze_run, judge_holds
from tendon_grasp_ros.bag.bag_repair import REPAIR_RECORD, repair_bag
from tendon_grasp_ros.bag.cdr import encode_joint_state, joint_state_values, string_value
from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.bag.recorder import RUN_RECORD, BagRecorder
from tendon_grasp_ros.bag.run_info import (
    PHASE_TOPIC,
    PLAN_RECORD,
    PREDICTION_RECORD,
    RULES_RECORD,
    SATURATED_TOPIC,
    TENSION_TOPIC,
    WRENCH_TOPIC,
    phase_marker,
)
from tendon_grasp_ros.cli import main
from tendon_grasp_ros.design.study import evaluate_design, load_study
from tendon_grasp_ros.experiment.plan import informative_pairs, plan_from_study
from tendon_grasp_ros.experiment.plan_walker import PlanWalker
from tendon_grasp_ros.experiment.synthetic import predicted_pairs, string_msg, wrench_msg

GRASP = "grasp_1"
RAMP_S, HOLD_S = 0.2, 0.6
RATE_HZ = 100
T0_NS = 1_700_000_000 * 10**9
RIG = "synthetic-rig"
CONTROLLER_STATE, JR3_STATE = "/tension_controller/state", "/jr3_node/state"
#: The hold of this step of the base run has one saturated JR3 sample: rejected.
SATURATED_STEP = 5


def write_run(
    bag_dir: Path,
    steps: int | None = 20,
    spoiled: tuple[int, ...] = (),
    tension_error_n: float = 2.0,
    saturated: tuple[int, ...] = (SATURATED_STEP,),
    noise_n: float = 0.003,
    seed: int = 0,
) -> Path:
    """A trial's bag: ``steps`` informative vertex pairs of the default design (None:
    every pair), each held as predicted (JR3 noise ``noise_n``), the tensions on their
    set-points (tendon ``f1_t1`` ``tension_error_n`` off in the holds of ``spoiled``),
    one saturated JR3 sample in the holds of ``saturated``, and the rig's states every
    0.1 s with its published counts."""
    rng = np.random.default_rng(seed)
    study = load_study()
    pred, all_pairs, wrenches = predicted_pairs(GRASP)
    pairs = None if steps is None else informative_pairs(evaluate_design(study)[GRASP], steps)
    plan = plan_from_study(
        study, GRASP, ramp_up_s=RAMP_S, hold_s=HOLD_S, ramp_down_s=RAMP_S, pairs=pairs
    )
    rec = BagRecorder(bag_dir, config={"trial": {"grasp": GRASP}}, chunk_size_bytes=1 << 15)
    rec.add_metadata(PREDICTION_RECORD, pred.to_record())
    rec.add_metadata(PLAN_RECORD, {"json": plan.to_json()})
    rec.add_metadata(RULES_RECORD, {"json": json.dumps(HoldRules().as_dict())})
    rec.add_topic(PHASE_TOPIC, "std_msgs/msg/String", "latched")
    rec.add_topic(TENSION_TOPIC, "sensor_msgs/msg/JointState", "reliable")
    rec.add_topic(WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped", "reliable")
    rec.add_topic(SATURATED_TOPIC, "geometry_msgs/msg/WrenchStamped", "reliable")
    rec.add_topic(CONTROLLER_STATE, "std_msgs/msg/String", "reliable")
    rec.add_topic(JR3_STATE, "std_msgs/msg/String", "reliable")
    names = plan.tendon_names
    base = np.full(len(names), plan.pretension_n)
    sigma = np.repeat([noise_n, noise_n * pred.torque_scale_m], 3)
    counts = {TENSION_TOPIC: [0, None], WRENCH_TOPIC: [0, None], SATURATED_TOPIC: [0, None]}
    dt = 10**9 // RATE_HZ
    t, k_sample = T0_NS, 0

    def states(at_ns: int) -> None:
        tc = {TENSION_TOPIC: counts[TENSION_TOPIC]}
        jr3 = {w: counts[w] for w in (WRENCH_TOPIC, SATURATED_TOPIC)}
        for topic, node, published in (
            (CONTROLLER_STATE, "/tension_controller", tc),
            (JR3_STATE, "/jr3_node", jr3),
        ):
            body = {"node": node, "rig_id": RIG, "published": published}
            rec.write(topic, string_msg(json.dumps(body)), at_ns)

    for k, step in enumerate(plan.steps):
        w = wrenches[all_pairs.index(step.pair)]
        target = np.asarray(step.tensions_n)
        for phase, dur in (("ramp_up", RAMP_S), ("hold", HOLD_S), ("ramp_down", RAMP_S)):
            marker = phase_marker(k, phase, step.pair, t_s=t * 1e-9)
            rec.write(PHASE_TOPIC, string_msg(marker), t)
            n = round(dur * RATE_HZ)
            for s in range(n):
                level = 1.0 if phase == "hold" else (s + 1) / n
                if phase == "ramp_down":
                    level = 1.0 - level
                tension = base + level * (target - base)
                if phase == "hold" and k in spoiled:
                    tension[0] += tension_error_n
                sec, nsec = divmod(t, 10**9)
                rec.write(
                    TENSION_TOPIC, encode_joint_state(sec, nsec, "", names, effort=tension), t
                )
                counts[TENSION_TOPIC] = [counts[TENSION_TOPIC][0] + 1, t]
                sample = level * w + rng.normal(0.0, 1.0, 6) * sigma
                topic = WRENCH_TOPIC
                if phase == "hold" and k in saturated and s == n // 2:
                    topic = SATURATED_TOPIC
                rec.write(topic, wrench_msg(t, sample), t)
                counts[topic] = [counts[topic][0] + 1, t]
                if k_sample % 10 == 0:
                    states(t)
                k_sample += 1
                t += dt
    states(t)
    rec.write(PHASE_TOPIC, string_msg(phase_marker(-1, "done", t_s=t * 1e-9)), t)
    rec.close()
    return bag_dir


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """The base run and its analysis: valid, one hold (the saturated one) rejected: 19 of
    20 steps measured, one more left out is still 90 %, two more too few."""
    bag = write_run(tmp_path_factory.mktemp("base") / "run")
    run = analyze_run(bag)
    assert run.valid, run.reasons
    assert [h["step"] for h in run.rejected_holds] == [SATURATED_STEP]
    assert run.quality_ratio == pytest.approx(1.0, abs=0.01)
    return bag, run


# ----------------------------------------------------------------------------- the known case


def test_a_bag_without_its_plan_record_is_invalid_and_analyze_says_so(tmp_path, capsys):
    """The defect this hazard analysis began with: a bag whose plan record is missing had
    every hold check skipped and was valid with exit 0, 30 of its 81 holds 2 N off."""
    spoiled = tuple(range(0, 81, 3))[:30]
    bag = write_run(tmp_path / "spoiled", steps=None, spoiled=spoiled, saturated=())
    with_plan = analyze_run(bag)
    assert not with_plan.valid
    assert {h["step"] for h in with_plan.rejected_holds} == set(spoiled)
    no_plan = rewrite_bag(
        bag, tmp_path / "no_plan", records=lambda r: [x for x in r if x[0] != PLAN_RECORD]
    )
    run = analyze_run(no_plan)
    assert not run.valid
    assert any("no plan record" in r and PLAN_RECORD in r for r in run.reasons), run.reasons
    assert run.measured_quality is None  # no number is certified without the plan
    assert main(["analyze", str(no_plan)]) == 1
    out = capsys.readouterr()
    assert "INVALID: no plan record" in out.out and "Traceback" not in out.err
    assert main(["analyze", str(no_plan), "--json"]) == 1
    row = json.loads(capsys.readouterr().out)["runs"][0]
    assert row["valid"] is False and any(PLAN_RECORD in r for r in row["reasons"])


# ----------------------------------------------------------------------------- mutations


def _json_paths(value, path=()):
    """Every (path, leaf) of a JSON value: the leaves a corruption can hit."""
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _json_paths(v, (*path, k))
    elif isinstance(value, list):
        for k, v in enumerate(value):
            yield from _json_paths(v, (*path, k))
    else:
        yield path, value


def _set(value, path, new):
    for k in path[:-1]:
        value = value[k]
    value[path[-1]] = new


def _markers(msgs) -> dict[int, tuple[int, int]]:
    """The hold span (ns) of each step, from the phase markers of a message list."""
    marks = [json.loads(string_value(d)) for topic, _, d in msgs if topic == PHASE_TOPIC]
    spans = {}
    for a, b in zip(marks, marks[1:]):
        if a["phase"] == "hold":
            spans[a["step"]] = (round(a["t"] * 1e9), round(b["t"] * 1e9))
    return spans


def _retension(data: bytes, names=None, offset=None) -> bytes:
    """A tension message with its tendon names replaced, or ``offset`` (index, N) added."""
    sec, nsec = struct.unpack_from("<iI", data, 4)
    _, msg_names, effort = joint_state_values(data)
    effort = list(effort)
    if offset is not None:
        effort[offset[0]] += offset[1]
    return encode_joint_state(sec, nsec, "", names or list(msg_names), effort=effort)


RECORDS = (PLAN_RECORD, PREDICTION_RECORD, RULES_RECORD, RUN_RECORD)
TOPICS = (PHASE_TOPIC, WRENCH_TOPIC, TENSION_TOPIC, SATURATED_TOPIC, JR3_STATE)


@st.composite
def mutations(draw):
    """One damage (a kind and its parameters), and whether the bag is then repaired."""
    kind = draw(
        st.sampled_from(
            [
                "none", "drop_record", "corrupt_record", "repeat_record", "rename_tendon",
                "drop_messages", "duplicate_messages", "offset_tensions", "truncate", "flip",
            ]
        )
    )  # fmt: skip
    m = {"kind": kind, "repair": draw(st.booleans())}
    if kind in ("drop_record", "corrupt_record", "repeat_record"):
        m["record"] = draw(st.sampled_from(RECORDS[:3] if kind != "drop_record" else RECORDS))
        m["how"] = draw(st.sampled_from(["not_json", "nan", "wrong_type", "drop_key", "list"]))
        m["leaf"] = draw(st.integers(0, 10**6))
    elif kind == "rename_tendon":
        m["where"] = draw(st.sampled_from(["plan", "every_message", "some_messages"]))
        m["tendon"] = draw(st.integers(0, 11))
    elif kind in ("drop_messages", "duplicate_messages"):
        m["topic"] = draw(st.sampled_from(TOPICS))
        m["start"] = draw(st.floats(0.0, 1.0))
        m["count"] = draw(st.integers(1, 40))
    elif kind == "offset_tensions":
        m["tendon"] = draw(st.integers(0, 11))
        m["steps"] = draw(st.lists(st.integers(0, 19), min_size=1, max_size=4, unique=True))
        m["offset_n"] = draw(st.sampled_from([-5.0, -2.0, 0.5, 1.0, 2.0, 5.0]))
    elif kind in ("truncate", "flip"):
        m["at"] = draw(st.floats(0.02, 0.98))
    return m


#: Damage a judgement cannot leave valid: what it needs is missing, repeated or unreadable.
#: (A flipped byte can change nothing: one of the LZ4 frame's descriptor bits, say; then
#: the general check holds, as for the other kinds.)
ALWAYS_INVALID = {"corrupt_record", "repeat_record", "rename_tendon", "truncate"}


def apply(m: dict, bag: Path, dest: Path) -> Path:
    """The base bag with mutation ``m`` (see :func:`mutations`) in the new directory
    ``dest`` (repaired, if asked, into ``dest/repaired``)."""
    kind = m["kind"]
    records = messages = None
    if kind == "drop_record":
        records = lambda r: [x for x in r if x[0] != m["record"]]  # noqa: E731
    elif kind in ("corrupt_record", "repeat_record"):

        def records(r):
            out = []
            for name, values in r:
                if name == m["record"]:
                    values = dict(values)
                    data = json.loads(values["json"])
                    leaves = list(_json_paths(data))
                    path, leaf = leaves[m["leaf"] % len(leaves)]
                    if m["how"] == "not_json":
                        values["json"] = values["json"][: len(values["json"]) // 2]
                    elif m["how"] == "list":
                        values["json"] = json.dumps([data])
                    else:
                        if m["how"] == "nan":
                            _set(data, path, math.nan)
                        elif m["how"] == "wrong_type":
                            _set(data, path, "x" if not isinstance(leaf, str) else 7)
                        elif len(path) and not isinstance(path[-1], int):
                            parent = data
                            for k in path[:-1]:
                                parent = parent[k]
                            del parent[path[-1]]
                        else:
                            _set(data, path, None)
                        values["json"] = json.dumps(data)
                    if kind == "repeat_record":
                        out.append((name, dict(values)))  # the record twice: one altered
                        values = dict(r[[n for n, _ in r].index(name)][1])
                out.append((name, values))
            return out

    elif kind == "rename_tendon":
        j = m["tendon"]
        if m["where"] == "plan":

            def records(r):
                out = []
                for name, values in r:
                    if name == PLAN_RECORD:
                        data = json.loads(values["json"])
                        data["tendon_names"][j] = "x_renamed"
                        values = {"json": json.dumps(data)}
                    out.append((name, values))
                return out

        else:

            def messages(msgs):
                out, n = [], 0
                for topic, t, data in msgs:
                    if topic == TENSION_TOPIC and (m["where"] == "every_message" or n % 7 == 3):
                        names = list(joint_state_values(data)[1])
                        names[j] = "x_renamed"
                        data = _retension(data, names=names)
                    n += topic == TENSION_TOPIC
                    out.append((topic, t, data))
                return out

    elif kind in ("drop_messages", "duplicate_messages"):

        def messages(msgs):
            idx = [k for k, (topic, _, _) in enumerate(msgs) if topic == m["topic"]]
            if not idx:
                return msgs
            first = int(m["start"] * (len(idx) - 1))
            hit = set(idx[first : first + m["count"]])
            out = []
            for k, msg in enumerate(msgs):
                if k in hit and kind == "drop_messages":
                    continue
                out.append(msg)
                if k in hit:
                    out.append(msg)
            return out

    elif kind == "offset_tensions":

        def messages(msgs):
            spans = _markers(msgs)
            hit = [spans[s] for s in m["steps"] if s in spans]
            out = []
            for topic, t, data in msgs:
                if topic == TENSION_TOPIC and any(lo <= t < hi for lo, hi in hit):
                    data = _retension(data, offset=(m["tendon"], m["offset_n"]))
                out.append((topic, t, data))
            return out

    if kind in ("truncate", "flip"):  # the recorder's file itself: its many small chunks
        out = Path(shutil.copytree(bag, dest))
        file = next(out.glob("*.mcap"))
        raw = bytearray(file.read_bytes())
        if kind == "truncate":
            del raw[max(1, int(m["at"] * len(raw))) :]
        else:  # in the data of a chunk, which its CRC protects (metadata records have none)
            spans = Layout(file).data_spans
            lo, hi = spans[int(m["at"] * len(spans))]
            raw[lo + int(m["at"] * (hi - lo))] ^= 0x5A
        file.write_bytes(bytes(raw))
    else:
        out = rewrite_bag(bag, dest, records=records, messages=messages)
    if m["repair"]:
        try:
            repair_bag(out, out_dir=dest / "repaired")
        except ValueError:  # nothing readable to salvage: judged as it is
            return out
        return dest / "repaired"
    return out


def _used(run) -> dict[int, np.ndarray]:
    return {w.step: run.holds.mean[k] for k, w in enumerate(run.holds.windows)}


def check_never_more_lenient(m: dict, original, run) -> None:
    """The judgement of a damaged bag against the original's: invalid with reasons, or
    valid on the same measurement (the holds it uses are the original's, unchanged; those
    it leaves out are listed as rejected) with the same measured-to-predicted ratio."""
    assert isinstance(run.reasons, list)
    if not run.valid:
        assert run.reasons and all(isinstance(r, str) and r.strip() for r in run.reasons)
        return
    assert m["kind"] not in ALWAYS_INVALID, (m, run.as_dict())
    assert not (m["kind"] == "drop_record" and m["record"] != RUN_RECORD), m
    assert not (m["kind"] in ("drop_messages", "duplicate_messages") and m["topic"] == PHASE_TOPIC)
    before, after = _used(original), _used(run)
    assert set(after) <= set(before), (m, sorted(after), sorted(before))
    for step, mean in after.items():
        np.testing.assert_allclose(mean, before[step], rtol=0, atol=1e-12, err_msg=str(m))
    rejected = {h["step"] for h in run.rejected_holds}
    assert set(before) - set(after) <= rejected, m  # nothing left out silently
    if set(after) == set(before):
        assert run.measured_quality == pytest.approx(original.measured_quality, rel=1e-9)
    assert run.quality_ratio == pytest.approx(original.quality_ratio, rel=0.01), m


@settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(m=mutations())
def test_a_damaged_bag_is_never_judged_more_leniently_than_the_original(base, m):
    bag, original = base
    with tempfile.TemporaryDirectory() as tmp:
        damaged = apply(m, bag, Path(tmp) / "damaged")
        run = analyze_run(damaged)  # never raises: an exception fails the test
        check_never_more_lenient(m, original, run)


@pytest.mark.parametrize(
    "m",
    [
        {"kind": "none", "repair": True},
        {"kind": "drop_record", "record": RUN_RECORD, "repair": False},
        {"kind": "drop_messages", "topic": SATURATED_TOPIC, "start": 0.0, "count": 1,
         "repair": False},
        {"kind": "drop_messages", "topic": WRENCH_TOPIC, "start": 0.5, "count": 3,
         "repair": False},
        {"kind": "duplicate_messages", "topic": TENSION_TOPIC, "start": 0.5, "count": 1,
         "repair": False},
        {"kind": "offset_tensions", "tendon": 1, "steps": [2], "offset_n": 5.0, "repair": False},
        {"kind": "offset_tensions", "tendon": 1, "steps": [2, 3, 4], "offset_n": 5.0,
         "repair": False},
        {"kind": "truncate", "at": 0.6, "repair": True},
        {"kind": "flip", "at": 0.5, "repair": True},
    ],
    ids=lambda m: "-".join(str(v) for v in m.values()),
)  # fmt: skip
def test_chosen_damage(base, tmp_path, m):
    """Cases the property must see whatever hypothesis draws: a lossless repair and an
    unread record change nothing; a lost saturated sample (a hold that would pass), a lost
    wrench, a repeated tension, a cut or flipped file repaired are invalid; one spoiled
    hold is rejected and left out, three are too many."""
    bag, original = base
    run = analyze_run(apply(m, bag, tmp_path / "damaged"))
    check_never_more_lenient(m, original, run)
    expect_valid = m["kind"] in ("none", "drop_record") or m.get("steps") == [2]
    assert run.valid == expect_valid, run.reasons
    if m["kind"] == "truncate" or m["kind"] == "flip":
        assert any(r.startswith("repaired bag:") for r in run.reasons), run.reasons
    if m.get("steps") == [2]:
        assert [h["step"] for h in run.rejected_holds] == [2, SATURATED_STEP]


# ----------------------------------------------------------------------------- single paths


def test_holds_that_cannot_be_checked_never_count():
    """No tension sample in a hold and no rate to count it against (or a rule that asks for
    no sample): the hold is not checked, so it does not count; a hold of a step the plan
    lacks, or with no tension stream of the plan's tendons, neither."""
    rules = HoldRules(settle_s=0.1)
    empty = np.zeros(0)
    reasons = check_hold(
        [(0.0, 1.0)], [2.0], empty, np.zeros((0, 1)), np.arange(0.0, 1.0, 0.01), empty,
        rules, tension_rate_hz=None, wrench_rate_hz=None,
    )  # fmt: skip
    assert reasons == ["no tension sample in the 0.90 s analysed: nothing to check"]
    lax = HoldRules(settle_s=0.1, min_sample_fraction=0.0)
    reasons = check_hold(
        [(0.0, 1.0)], [2.0], np.arange(0.0, 1.0, 0.01), np.full((100, 1), 2.0), empty,
        empty, lax, tension_rate_hz=100.0, wrench_rate_hz=100.0,
    )  # fmt: skip
    assert reasons == ["no JR3 sample in the 0.90 s analysed: nothing to check"]
    report = hold_windows(
        [
            (0, phase_marker(3, "ramp_up", (0, 0), t_s=0.0)),
            (1, phase_marker(3, "hold", (0, 0), t_s=0.5)),
            (2, phase_marker(3, "ramp_down", (0, 0), t_s=1.5)),
        ]
    )
    t = np.arange(0.0, 2.0, 0.01)
    steps = [{"tensions_n": [2.0]}]
    chosen, rejected = judge_holds(report.holds(), steps, ["a"], None, t, empty, rules)
    assert chosen == {} and "not in the plan" in rejected[0]["reasons"][0]
    steps = [{"tensions_n": [2.0]}] * 4
    chosen, rejected = judge_holds(report.holds(), steps, ["a"], None, t, empty, rules)
    assert chosen == {} and "not checked" in rejected[0]["reasons"][0]


def test_the_markers_of_a_run_with_a_retry_and_a_pause_are_in_sequence():
    """The sequence check of the phase markers refuses no real run: a retried step and a
    pause in the middle of a hold keep every hold between its ramp-up and ramp-down."""
    study = load_study()
    plan = plan_from_study(
        study, GRASP, ramp_up_s=RAMP_S, hold_s=HOLD_S, ramp_down_s=RAMP_S,
        pairs=informative_pairs(evaluate_design(study)[GRASP], 6), rest_s=0.1,
    )  # fmt: skip
    walker = PlanWalker(plan)
    walker.start(0.0)
    markers, now, paused, retried = [], 0.0, False, False
    while walker.state not in ("done", "aborted") and now < 60.0:
        tick = walker.tick(now)
        if tick.marker:
            markers.append((round(now * 1e9), tick.marker))
        if not paused and walker.slot == 1 and tick.phase == "hold" and tick.marker is None:
            walker.pause(now)  # in the middle of the hold of step 1
            markers.append((round(now * 1e9), walker.tick(now).marker))
            now += 1.0
            walker.resume(now)
            paused = True
        if not retried and walker.slot == 2:
            walker.retry(2)
            retried = True
        now += 0.01
    report = hold_windows(markers)
    assert report.done and paused and retried
    assert report.sequence_errors == [] and report.repeated_markers == 0
    assert (1, 1) in report.holds() and len(report.holds()[(1, 1)]) == 2  # paused
    assert (2, 2) in report.holds()  # retried


def test_a_lost_ramp_down_marker_or_a_repeated_hold_marker_is_out_of_sequence():
    """A ramp-down marker lost stretches its hold over the ramp-down; a hold marker
    recorded twice would resume the hold without its settle time: both are said."""

    def marks(*phases):
        return [
            (k, phase_marker(step, phase, (0, step) if step >= 0 else None, t_s=0.1 * k))
            for k, (step, phase) in enumerate(phases)
        ]

    lost = hold_windows(marks((0, "ramp_up"), (0, "hold"), (1, "ramp_up"), (1, "hold"),
                              (1, "ramp_down")))  # fmt: skip
    assert lost.sequence_errors == [
        "the hold of step 0 (attempt 1) ends at a ramp_up marker of step 1, not at its ramp-down"
    ]
    twice = hold_windows(marks((0, "ramp_up"), (0, "hold"), (0, "hold"), (0, "ramp_down")))
    assert len(twice.sequence_errors) == 2
    late = hold_windows(marks((0, "ramp_up"), (0, "hold"), (0, "ramp_down"), (-1, "done"),
                              (1, "ramp_up"), (1, "hold"), (1, "ramp_down")))  # fmt: skip
    assert "a hold marker of step 1 after the done marker" in late.sequence_errors


def test_analyze_counts_a_run_given_that_is_not_there(base, tmp_path, capsys):
    """A path given that holds no bag is a row of its own, invalid; the summary over the
    others says it is not over every run given."""
    bag, _ = base
    nowhere = tmp_path / "nowhere"
    assert main(["analyze", str(bag), str(nowhere), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    rows = {r["run"]: r for r in out["runs"]}
    assert rows[str(bag)]["valid"] is True and rows[str(nowhere)]["valid"] is False
    assert "no such bag" in rows[str(nowhere)]["reasons"][0]
    assert out["summary"]["valid"] is False and out["summary"]["runs_invalid"] == [str(nowhere)]


def test_records_of_the_wrong_form_are_reasons_not_tracebacks(base, tmp_path):
    """Each record the judgement rests on, missing, not JSON, not an object, or with a
    value of the wrong type: invalid, the reason naming the record."""
    bag, _ = base
    for k, (name, text) in enumerate(
        [
            (RULES_RECORD, "[1, 2]"),
            (RULES_RECORD, '{"settle_s": "x"}'),
            (RULES_RECORD, '{"settle_s": NaN}'),
            (PLAN_RECORD, '{"format": "tendon_grasp_ros/trial_plan/1"}'),
            (PLAN_RECORD, "{"),
            (PREDICTION_RECORD, '{"grasp": "grasp_1"}'),
            (PREDICTION_RECORD, "null"),
        ]
    ):

        def records(r, name=name, text=text):
            return [(n, {"json": text} if n == name else v) for n, v in r]

        run = analyze_run(rewrite_bag(bag, tmp_path / f"bad{k}", records=records))
        assert not run.valid and any(name in r for r in run.reasons), (name, text, run.reasons)


def test_a_stream_of_another_type_or_a_hold_without_its_pair_is_invalid(base, tmp_path):
    """A topic recorded with another message type would be decoded as garbage by the plain
    decoders; a hold marker that names no vertex pair cannot be matched with the plan."""
    bag, _ = base
    data = read_bag(bag)
    data.topics[WRENCH_TOPIC] = "geometry_msgs/msg/Wrench"
    run = analyze_bag(data)
    assert not run.valid and any("not geometry_msgs/msg/WrenchStamped" in r for r in run.reasons)

    def no_pair(msgs):
        out = []
        for topic, t, d in msgs:
            if (
                topic == PHASE_TOPIC
                and '"hold"' in string_value(d)
                and '"step": 3,' in string_value(d)
            ):
                marker = json.loads(string_value(d))
                marker["pair"] = None
                d = string_msg(json.dumps(marker))
            out.append((topic, t, d))
        return out

    run = analyze_run(rewrite_bag(bag, tmp_path / "no_pair", messages=no_pair))
    assert not run.valid
    assert any("the hold of step 3 names no vertex pair" in r for r in run.reasons), run.reasons


def test_a_split_bag_with_an_unreadable_file_is_marked_repaired(base, tmp_path):
    """The second file of a split bag has nothing readable: its repair leaves the first
    intact, and the bag still says a part was lost (it would read as the whole run)."""
    bag, _ = base
    split = tmp_path / "split"
    shutil.copytree(bag, split)
    (split / "run_0.mcap").rename(split / "split_0.mcap")
    (split / "split_1.mcap").write_bytes(b"\x00" * 100)
    (split / "metadata.yaml").unlink()
    assert read_bag(split).damaged
    report = repair_bag(split)
    assert [f.message_count == 0 for f in report.files] == [False, True]
    again = read_bag(split)
    assert not again.damaged and REPAIR_RECORD in again.metadata
    run = analyze_run(split)
    assert not run.valid
    assert any(r.startswith("repaired bag: split_1.mcap") for r in run.reasons), run.reasons


def test_analyze_refuses_a_settle_time_that_is_not_one(base, capsys):
    bag, _ = base
    for bad in ("nan", "-1", "inf"):
        with pytest.raises(SystemExit) as exit_:
            main(["analyze", str(bag), "--settle", bad])
        assert exit_.value.code == 2
        assert "expected a finite value" in capsys.readouterr().err


# ----------------------------------------------------------------------------- campaign


def _fake_trials(bags: dict[str, str]):
    """A ``run_trial`` of the campaign whose tests end as ``bags`` says: ``valid`` (a run
    with its ``result.json``), ``fails`` (TrialFailed, no bag) or ``garbage`` (a bag of
    noise and no result)."""
    from tendon_grasp_ros.experiment.request import TrialFailed

    def run_trial(req, progress=None):
        how = bags[req.grasp]
        bag = Path(req.output_dir) / req.bag_name
        if how == "fails":
            raise TrialFailed("the rig did not start")
        if how == "garbage":
            bag.mkdir(parents=True)
            (bag / f"{bag.name}_0.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x17" * 500)
            return {"failed": "the recorder died"}
        write_run(bag)
        result = analyze_run(bag).as_dict()
        result.update(bag=str(bag), steps_planned=20)
        (bag / "result.json").write_text(json.dumps(result))
        return result

    return run_trial


def campaign(out: Path, monkeypatch, capsys, bags: dict[str, str]) -> tuple[int, dict, str]:
    from tendon_grasp_ros.commands import campaign as command

    monkeypatch.setattr(command, "run_trial", _fake_trials(bags))
    code = main(
        ["campaign", "--out", str(out), "--engine", "nodes", "--designs", "naive_2n",
         "--grasps", *bags, "--no-progress", "--json"]
    )  # fmt: skip
    err = capsys.readouterr().err
    return code, json.loads((out / "campaign_summary.json").read_text()), err


def test_a_campaign_counts_a_failed_or_unreadable_test_and_says_it_is_partial(
    tmp_path, monkeypatch, capsys
):
    """One test valid, one that failed before it recorded anything: the failed one is a
    row of its own (invalid, the failure its reason), the summary is not valid and says
    which test is missing from its fits, and the exit status is 1."""
    out = tmp_path / "campaign"
    code, data, err = campaign(out, monkeypatch, capsys, {"grasp_1": "valid", "grasp_2": "fails"})
    assert code == 1
    rows = {Path(r["run"]).name: r for r in data["runs"]}
    assert set(rows) == {"naive_2n__grasp_1", "naive_2n__grasp_2"}
    assert rows["naive_2n__grasp_1"]["valid"] is True
    failed = rows["naive_2n__grasp_2"]
    assert failed["valid"] is False and "the rig did not start" in failed["reasons"][0]
    summary = data["summary"]
    assert summary["valid"] is False and summary["tests"] == 2
    assert summary["runs_analysed"] == 1 and summary["runs_invalid"] == [failed["run"]]
    assert any("naive_2n__grasp_2" in r and "no bag" in r for r in summary["reasons"])
    assert "1 of 2 test(s) INVALID or not run" in err and "partial" in err
    # a bag cut after its result.json was written: the result is not taken as it stands
    file = out / "naive_2n__grasp_1" / "naive_2n__grasp_1_0.mcap"
    file.write_bytes(file.read_bytes()[: file.stat().st_size // 2])
    code, data, err = campaign(out, monkeypatch, capsys, {"grasp_1": "valid", "grasp_2": "fails"})
    assert code == 1 and "naive_2n__grasp_1: already recorded" in err
    cut = {Path(r["run"]).name: r for r in data["runs"]}["naive_2n__grasp_1"]
    assert cut["valid"] is False
    assert any("changed after its result.json" in r for r in cut["reasons"]), cut["reasons"]
    assert any("truncated" in r for r in cut["reasons"]), cut["reasons"]
    # a result.json that is not one: set aside and run again; a bag of noise: invalid
    (out / "naive_2n__grasp_1" / "result.json").write_text('{"valid": tru')
    code, data, err = campaign(
        out, monkeypatch, capsys, {"grasp_1": "garbage", "grasp_2": "fails"}
    )
    assert code == 1
    assert (
        "the recorded run is unreadable" in err and (out / "naive_2n__grasp_1.invalid-1").exists()
    )
    rows = {Path(r["run"]).name: r for r in data["runs"]}
    assert rows["naive_2n__grasp_1"]["valid"] is False
    assert any(
        "damaged bag" in r or "unreadable" in r for r in rows["naive_2n__grasp_1"]["reasons"]
    )
    assert data["summary"]["runs_analysed"] == 0 and "quality_slope" not in data["summary"]


def test_a_summary_counts_only_rows_that_say_valid():
    from tendon_grasp_ros.commands.analyze import summarize

    good = {"run": "a", "valid": True, "measured_quality": 0.4, "predicted_quality": 0.5}
    rows = [
        good,
        {"run": "b", "measured_quality": 0.4, "predicted_quality": 0.5},  # no verdict
        {"run": "c", "valid": True, "measured_quality": math.nan, "predicted_quality": 0.5},
        {"run": "d", "valid": "yes", "measured_quality": 0.4, "predicted_quality": 0.5},
    ]
    s = summarize(rows)
    assert s["runs_analysed"] == 1 and s["runs_invalid"] == ["b", "c", "d"]
    assert s["valid"] is False and len(s["reasons"]) == 3


# ----------------------------------------------------------------------------- calibrate


def test_calibrate_says_why_it_cannot_use_a_run_and_prints_no_numbers(base, tmp_path, capsys):
    """An invalid run (its plan record missing), and a valid run whose plan names the
    tendons in another order than the design's (the model would give each tendon another's
    efficiency): refused with the reason, no number printed, nothing written, status 1."""
    bag, _ = base
    no_plan = rewrite_bag(
        bag, tmp_path / "no_plan", records=lambda r: [x for x in r if x[0] != PLAN_RECORD]
    )

    def swap(names):
        names = list(names)
        names[0], names[1] = names[1], names[0]
        return names

    def plan_swapped(r):
        out = []
        for name, values in r:
            if name == PLAN_RECORD:
                data = json.loads(values["json"])
                data["tendon_names"] = swap(data["tendon_names"])
                for s in data["steps"]:
                    s["tensions_n"] = swap(s["tensions_n"])
                values = {"json": json.dumps(data)}
            out.append((name, values))
        return out

    # the plan's tendons in another order, each with its own set-points (the messages name
    # every tendon, so the analysis finds each by its name)
    swapped = rewrite_bag(bag, tmp_path / "swapped", records=plan_swapped)
    assert analyze_run(swapped).valid  # consistent in itself: only the design tells
    out = tmp_path / "losses.yaml"
    for run, words in ((no_plan, "no plan record"), (swapped, "not the design")):
        assert main(["calibrate", str(run), "--out", str(out)]) == 1
        captured = capsys.readouterr()
        assert captured.out == "", captured.out
        assert words in captured.err and "no run could be calibrated" in captured.err
        assert not out.exists()
        assert main(["calibrate", str(run), "--json"]) == 1
        report = json.loads(capsys.readouterr().out)
        assert report["runs"] == [] and words in report["failed"][0]


# ----------------------------------------------------------------------------- reproduce


def test_reproduce_refuses_to_resume_from_results_it_cannot_trust(tmp_path, capsys):
    """A results file that is not one, or whose stored fitness is not a number, is not
    resumed from (a resumed study would rank designs by it): status 1, the reason, no
    traceback, the file left as it is."""
    for k, text in enumerate(
        [
            "[1]",
            '{"fingerprint": {}, "routings": {"N+1": {"[[1]]": {"fitness": NaN,'
            ' "qualities": {}}}}, "designs": {}}',
            '{"fingerprint": {}, "routings": {}, "designs": {"naive 2N": {"initial": 3}}}',
        ]
    ):
        out = tmp_path / f"study{k}"
        out.mkdir()
        (out / "results.json").write_text(text)
        assert main(["reproduce", "--out", str(out), "--no-progress"]) == 1
        err = capsys.readouterr().err
        assert "cannot be resumed from" in err and "Traceback" not in err, err
        assert (out / "results.json").read_text() == text

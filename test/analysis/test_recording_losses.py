"""Messages lost on their way into a bag, counted against the counts the rig publishes in
its states: constructed bags with a known number of messages missing."""

import json
import struct
from pathlib import Path

from tendon_grasp_ros.analysis.recording_losses import recording_losses
from tendon_grasp_ros.analysis.run_analysis import analyze_bag
from tendon_grasp_ros.bag.cdr import encode_joint_state
from tendon_grasp_ros.bag.reader import BagData

T0_NS = 1_700_000_000 * 10**9
PERIOD_NS = 10_000_000  # 100 Hz
TENSION = "/tendons/tension"
STATE = "/tension_controller/state"


def string_cdr(text: str) -> bytes:
    """std_msgs/String as CDR (little endian): the header, the length with its NUL, text."""
    raw = text.encode() + b"\0"
    return b"\x00\x01\x00\x00" + struct.pack("<I", len(raw)) + raw


def tension(k: int) -> tuple[int, bytes]:
    stamp = T0_NS + k * PERIOD_NS
    data = encode_joint_state(stamp // 10**9, stamp % 10**9, "", ("t1",), effort=b"\0" * 8)
    return stamp, data


def state(count: int, last_k: int | None, rig: str = "rig-a") -> tuple[int, bytes]:
    last = None if last_k is None else T0_NS + last_k * PERIOD_NS
    body = {"rig_id": rig, "published": {TENSION: [count, last]}}
    return (last or T0_NS), string_cdr(json.dumps(body))


def bag_of(messages: dict[str, list[tuple[int, bytes]]]) -> BagData:
    bag = BagData(Path("constructed"))
    for topic, msgs in messages.items():
        bag.topics[topic] = "x/msg/Y"
        bag.messages[topic] = list(msgs)
    return bag


def trial(drop: tuple[int, ...] = (), extra_states=()) -> BagData:
    """The rig published samples 0..299 (count k+1 after sample k); the recorder got 20..299
    (it subscribed late) less ``drop``; states at samples 10 (latched, before the first
    received), 50, 150 and 280, then ``extra_states``."""
    samples = [tension(k) for k in range(20, 300) if k not in drop]
    states = [state(k + 1, k) for k in (10, 50, 150, 280)]
    return bag_of({TENSION: samples, STATE: [*states, *extra_states]})


def test_a_complete_recording_holds_every_published_message():
    loss = recording_losses(trial())[TENSION]
    # counted from the state at sample 50 (the one at 10 came before the first received)
    assert (loss.published, loss.recorded, loss.lost) == (280 - 50, 280 - 50, 0)


def test_messages_missing_inside_the_span_are_counted_and_outside_it_are_not():
    loss = recording_losses(trial(drop=(60, 61, 200, 290)))[TENSION]
    assert (loss.published, loss.lost) == (230, 3)  # 290 is after the last state


def test_a_state_of_another_rig_is_not_counted():
    other = state(5000, 295, rig="rig-b")  # the last state: counts of another publisher
    loss = recording_losses(trial(extra_states=[other]))[TENSION]
    assert (loss.published, loss.lost) == (230, 0)


def test_a_rig_without_counts_or_a_stream_never_received_says_nothing():
    plain = bag_of({TENSION: [tension(k) for k in range(5)], STATE: []})
    assert recording_losses(plain)[TENSION] is None
    silent = bag_of({TENSION: [], STATE: [state(0, None), state(0, None)]})
    assert recording_losses(silent)[TENSION].published == 0
    unreceived = bag_of({TENSION: [], STATE: [state(10, 9), state(60, 59)]})
    loss = recording_losses(unreceived)[TENSION]
    assert (loss.published, loss.recorded, loss.lost) == (50, 0, 50)


def test_states_that_are_not_of_the_form_are_skipped():
    odd = [string_cdr(t) for t in ("[1, 2]", '{"published": 3}', "not json", '{"published":')]
    odd.append(string_cdr(json.dumps({"rig_id": "rig-a", "published": {TENSION: [1]}})))
    odd.append(b"\x00\x01")  # shorter than a string
    loss = recording_losses(trial(extra_states=[(T0_NS, d) for d in odd]))[TENSION]
    assert (loss.published, loss.lost) == (230, 0)
    short = bag_of({TENSION: [(T0_NS, b"\x00\x01\x00\x00")], STATE: []})
    assert recording_losses(short)[TENSION] is None


def test_the_analysis_reports_losses_in_the_result_and_its_reasons():
    """A bag that lost a message of a stream the rig published is not the run's whole
    record: the loss is counted in the result and makes the run invalid."""
    run = analyze_bag(trial(drop=(100,)))
    assert run.as_dict()["recording_losses"] == {TENSION: [230, 229]}
    assert any(
        n.startswith(f"{TENSION}: the rig published 230 messages") and "lost" in n
        for n in run.reasons
    ), run.reasons
    assert not run.valid
    complete = analyze_bag(trial())
    assert not any("lost" in n for n in complete.reasons + complete.notes)

"""Replay of recorded bags: the schedule, and the replay node over DDS."""

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from damaged_bags import (
    SEED,
    damaged_copy,
)

from tendon_grasp_ros.analysis.replay import loop_schedule, replay_check, replay_schedule
from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.bag.recorder import BagRecorder
from tendon_grasp_ros.bag.run_info import PHASE_TOPIC, WRENCH_TOPIC, phase_marker
from tendon_grasp_ros.experiment.synthetic import string_msg, wrench_msg

SPACING_NS = 20_000_000


@pytest.fixture(scope="module")
def small_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("replay") / "bag"
    with BagRecorder(path) as rec:
        rec.add_topic(WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped", "reliable")
        rec.add_topic(PHASE_TOPIC, "std_msgs/msg/String", "latched")
        t0 = 5 * 10**9
        for k in range(50):
            t = t0 + k * SPACING_NS
            if k % 10 == 0:
                rec.write(PHASE_TOPIC, string_msg(phase_marker(k // 10, "hold", (k, 0))), t)
            rec.write(WRENCH_TOPIC, wrench_msg(t, np.full(6, float(k))), t)
    return path


def test_schedule_order_rate_offset_and_selection(small_bag):
    bag = read_bag(small_bag)
    items = replay_schedule(bag)
    assert len(items) == 55
    assert [i.log_time_ns for i in items] == sorted(i.log_time_ns for i in items)
    assert items[-1].offset_s == pytest.approx(49 * 0.02)
    fast = replay_schedule(bag, rate=2.0)
    assert fast[-1].offset_s == pytest.approx(49 * 0.01)
    late = replay_schedule(bag, start_offset_s=0.5, topics=[WRENCH_TOPIC])
    assert len(late) == 25 and late[0].offset_s == 0.0
    assert [k for k, _ in loop_schedule(items[:2], loop=False)] == [0, 0]
    with pytest.raises(ValueError, match="no topic"):
        replay_schedule(bag, topics=["/nope"])
    with pytest.raises(ValueError, match="rate"):
        replay_schedule(bag, rate=0.0)


class Listener:
    """A node of its own context taking the raw wrench and phase messages, with arrival times."""

    def __init__(self) -> None:
        import rclpy
        from geometry_msgs.msg import WrenchStamped
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import String

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("replay_listener", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.got: dict[str, list[tuple[float, bytes]]] = {WRENCH_TOPIC: [], PHASE_TOPIC: []}
        for topic, kind in ((WRENCH_TOPIC, WrenchStamped), (PHASE_TOPIC, String)):
            self.node.create_subscription(
                kind, topic, lambda data, t=topic: self.got[t].append((time.monotonic(), data)),
                100, raw=True,
            )  # fmt: skip

    def spin_until(self, done, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not done():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown(timeout_sec=5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def start_replay(bag, *params: str) -> subprocess.Popen:
    args = [a for p in (f"bag:={bag}", "wait_for_subscribers_s:=20.0", *params) for a in ("-p", p)]
    return subprocess.Popen(
        [sys.executable, "-m", "tendon_grasp_ros.nodes.replay_node", "--ros-args", *args],
        env=os.environ.copy(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )  # fmt: skip


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


@pytest.mark.rig
def test_replay_node_republishes_with_recorded_spacing(small_bag):
    expected = read_bag(small_bag).messages[WRENCH_TOPIC]
    listener = Listener()
    got = listener.got[WRENCH_TOPIC]
    proc = start_replay(small_bag)
    try:
        listener.spin_until(lambda: len(got) >= len(expected), 40.0)
        assert len(got) == len(expected)
        assert [d for _, d in got] == [d for _, d in expected]
        # Paced on the recorded 20 ms, not sent in a burst: most gaps between arrivals are
        # near it. (A delivery held up on a busy machine bunches a few, early or late, so
        # neither the span nor any one gap is a test; the spacing's precision is bench
        # material.)
        gaps = np.diff([t for t, _ in got])
        assert np.median(gaps) >= 0.015
        assert proc.wait(timeout=20) == 0
    finally:
        stop(proc)
        listener.close()


@pytest.mark.rig
def test_replay_node_rate_loop_offset_and_topics(small_bag):
    """``rate`` 2, ``loop``, ``start_offset_s`` 0.5 s and ``topics`` [the wrench]: only the
    wrench messages from 0.5 s on (25 of 50), pass after pass, at twice the recorded pace,
    and no phase topic at all; the looping node ends on SIGINT with status 0."""
    recorded = read_bag(small_bag).messages[WRENCH_TOPIC]
    one_pass = [d for t, d in recorded if t - recorded[0][0] >= 500_000_000]
    assert len(one_pass) == 25
    listener = Listener()
    got = listener.got[WRENCH_TOPIC]
    proc = start_replay(
        small_bag, "rate:=2.0", "loop:=true", "start_offset_s:=0.5", f"topics:=[{WRENCH_TOPIC}]"
    )
    try:
        listener.spin_until(lambda: len(got) >= 3 * len(one_pass) + 5, 40.0)
        n = len(got)
        assert n >= 3 * len(one_pass) + 5, n  # a third pass begun: it loops
        assert [d for _, d in got] == (one_pass * 4)[:n]
        assert listener.got[PHASE_TOPIC] == []
        assert listener.node.count_publishers(PHASE_TOPIC) == 0
        # At rate 2 the recorded 20 ms are 10 ms: within a pass, most gaps are well under
        # 20 ms (a busy machine only bunches messages, which shortens gaps).
        within = [b - a for k, ((a, _), (b, _)) in enumerate(zip(got, got[1:])) if (k + 1) % 25]
        assert np.median(within) < 0.015, np.median(within)
        assert proc.poll() is None  # a loop does not end by itself
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0, proc.stdout.read().decode()
    finally:
        stop(proc)
        listener.close()


# ----------------------------------------------------------------------------- damaged bags


def test_replay_check_refuses_damaged_and_empty_bags(intact, tmp_path):
    _, file, layout, full = intact["lz4"]
    assert replay_check(full) == []
    data = file.read_bytes()
    flipped = bytearray(data)
    flipped[layout.data_spans[2][0] + 3] ^= 0x01
    cases = {
        "damaged bag": bytes(flipped),
        "cut before its first message": data[:200],
        "not a readable bag": random.Random(SEED).randbytes(2000),
    }
    for words, content in cases.items():
        path = tmp_path / f"{len(words)}.mcap"
        path.write_bytes(content)
        with pytest.raises(ValueError, match=words) as err:
            replay_check(read_bag(path))
        assert "\n" not in str(err.value)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: layout.ends[4] + 1])
    warnings = replay_check(read_bag(cut))
    assert len(warnings) == 1 and "truncated" in warnings[0]
    assert len(replay_schedule(read_bag(cut))) == layout.readable_before(layout.ends[4] + 1)
    nothing = tmp_path / "nothing"
    BagRecorder(nothing).close()
    with pytest.raises(ValueError, match="no topics"):
        replay_check(read_bag(nothing))


def run_replay(bag: Path, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "tendon_grasp_ros.nodes.replay_node",
            "--ros-args",
            "-p",
            f"bag:={bag}",
            "-p",
            "rate:=50.0",
        ],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        env=os.environ.copy(),
    )


@pytest.mark.rig
def test_replay_node_refuses_unreadable_bags_and_replays_a_cut_one(intact, tmp_path):
    pytest.importorskip("rclpy")
    bag, file, layout, _ = intact["lz4"]
    data = file.read_bytes()
    flipped = bytearray(data)
    flipped[layout.data_spans[1][0] + 7] ^= 0x10
    for name, content in {
        "empty": b"",
        "noise": random.Random(SEED).randbytes(4000),
        "corrupt": bytes(flipped),
        "header_only": data[:100],
    }.items():
        path = damaged_copy(bag, content, tmp_path / name)
        proc = run_replay(path)
        assert proc.returncode == 2, (name, proc.stderr)
        assert "Traceback" not in proc.stderr, proc.stderr
        errors = [line for line in proc.stderr.splitlines() if "error" in line]
        assert len(errors) == 1 and errors[0].startswith("replay_node: error:"), proc.stderr
        assert "replaying" not in proc.stderr  # refused before publishing
    cut = damaged_copy(bag, data[: layout.ends[2] + 10], tmp_path / "cut")
    proc = run_replay(cut)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "truncated bag, replayed up to the cut" in proc.stderr
    assert f"replay finished: {layout.readable_before(layout.ends[2] + 10)} messages" in (
        proc.stderr
    )


# --------------------------------------------------- log times: a clock that started late, jumps

#: A ROS clock counting from the epoch, as the simulated rig's /clock does.
EPOCH_NS = 1_798_073_639 * 10**9


def clock_bag(path: Path, before: int = 4, times_ns=None) -> Path:
    """A bag as an experiment node on simulated time records it: ``before`` messages (wrench
    and phase) received before its clock's first /clock (log time 0), then 50 wrench
    messages 20 ms apart on the clock (``times_ns``: at those log times instead)."""
    times_ns = [EPOCH_NS + k * SPACING_NS for k in range(50)] if times_ns is None else times_ns
    with BagRecorder(path) as rec:
        rec.add_topic(WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped", "reliable")
        rec.add_topic(PHASE_TOPIC, "std_msgs/msg/String", "latched")
        for k in range(before):
            if k == 1:
                rec.write(PHASE_TOPIC, string_msg(phase_marker(0, "idle")), 0)
            else:
                rec.write(WRENCH_TOPIC, wrench_msg(0, np.full(6, -1.0 - k)), 0)
        for k, t in enumerate(times_ns):
            rec.write(WRENCH_TOPIC, wrench_msg(t, np.full(6, float(k))), t)
    return path


@pytest.fixture
def recorded_as_before(monkeypatch):
    """The recorder as it was: every message at the log time it is given (none held)."""
    from tendon_grasp_ros.bag import recorder

    monkeypatch.setattr(recorder, "MAX_HELD", 0)


def test_a_recorder_writes_what_came_before_its_clock_at_the_clocks_start(tmp_path):
    """The messages an experiment node on simulated time received before its first /clock
    (log time 0: a latched state, the first stream samples) are written at the clock's
    first reading, ahead of it, none lost, and counted in the bag's metadata: the bag's
    log times span the recording, not the 57 years since the epoch."""
    bag = read_bag(clock_bag(tmp_path / "bag"))
    times = sorted(t for msgs in bag.messages.values() for t, _ in msgs)
    assert len(times) == 54 and times[:5] == [EPOCH_NS] * 5 and times[5] > EPOCH_NS
    assert [d for _, d in bag.messages[PHASE_TOPIC]] == [string_msg(phase_marker(0, "idle"))]
    wrench = [d for _, d in bag.messages[WRENCH_TOPIC]]
    assert wrench[:3] == [wrench_msg(0, np.full(6, -1.0 - k)) for k in (0, 2, 3)]  # in order
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    assert info["custom_data"]["clock_start_restamped"] == "4"
    assert info["starting_time"]["nanoseconds_since_epoch"] == EPOCH_NS
    assert info["duration"]["nanoseconds"] == 49 * SPACING_NS
    assert replay_check(bag) == []
    items = replay_schedule(bag)
    assert len(items) == 54 and items[-1].offset_s == pytest.approx(49 * 0.02)


def test_a_recorder_on_a_clock_counting_from_zero_keeps_its_times(tmp_path):
    """Log time 0 is only taken for a clock not yet started when the first other time is
    a clock that started (far from 0): a clock that counts from 0 keeps its first
    messages at 0, and a bag closed before any other time keeps them at 0 too."""
    bag = read_bag(clock_bag(tmp_path / "zero", times_ns=[k * SPACING_NS for k in range(50)]))
    times = sorted(t for msgs in bag.messages.values() for t, _ in msgs)
    assert times[:5] == [0, 0, 0, 0, 0] and times[5] == SPACING_NS and len(times) == 54
    meta = yaml.safe_load((tmp_path / "zero" / "metadata.yaml").read_text())
    assert "clock_start_restamped" not in meta["rosbag2_bagfile_information"]["custom_data"]
    items = replay_schedule(bag)
    assert items[-1].offset_s == pytest.approx(49 * 0.02)
    only = read_bag(clock_bag(tmp_path / "only", times_ns=[]))
    assert sorted(t for msgs in only.messages.values() for t, _ in msgs) == [0, 0, 0, 0]


def test_a_bag_recorded_before_its_clock_started_replays_from_the_clocks_start(
    tmp_path, recorded_as_before
):
    """A bag of the recorder as it was (its first messages at log time 0, the rest at the
    rig's clock since the epoch) replays over the recorded second, those first messages at
    its start, with one warning naming them, not after 57 years of silence."""
    bag = read_bag(clock_bag(tmp_path / "bag"))
    assert sorted(t for t, _ in bag.messages[WRENCH_TOPIC])[:3] == [0, 0, 0]  # as recorded
    (warning,) = replay_check(bag)
    assert "4 messages of log time 0" in warning and str(sorted(bag.topics)) in warning
    assert "before its recorder's clock started" in warning and "\n" not in warning
    items = replay_schedule(bag)
    assert len(items) == 54
    assert [i.offset_s for i in items[:5]] == [0.0] * 5
    assert items[-1].offset_s == pytest.approx(49 * 0.02)
    wrench = replay_schedule(bag, topics=[WRENCH_TOPIC], start_offset_s=0.5)
    assert len(wrench) == 25 and wrench[0].offset_s == 0.0


def test_a_replay_refuses_log_times_that_jump_and_says_where_to_start(tmp_path):
    """Two clocks in one bag (a second at 5 s, then one at the epoch's count): refused in
    one line naming the jump, with the start_offset_s that replays from after it; a gap
    within MAX_GAP_S is a pause of the recording and replayed as one."""
    from tendon_grasp_ros.analysis.replay import MAX_GAP_S

    early = [5 * 10**9 + k * SPACING_NS for k in range(20)]
    late = [EPOCH_NS + k * SPACING_NS for k in range(30)]
    bag = read_bag(clock_bag(tmp_path / "jump", before=0, times_ns=early + late))
    assert replay_check(bag) == []
    with pytest.raises(ValueError, match="jump") as err:
        replay_schedule(bag)
    said = str(err.value)
    assert "\n" not in said and "years" in said and "20 messages before it, 30 after" in said
    offset = float(said.split("start_offset_s:=")[1].split()[0])
    after = replay_schedule(bag, start_offset_s=offset)
    assert [i.log_time_ns for i in after] == late and after[0].offset_s == 0.0
    assert len(replay_schedule(bag, topics=[PHASE_TOPIC])) == 0  # (no message there)
    pause = int(MAX_GAP_S * 0.5e9)
    paused = read_bag(
        clock_bag(tmp_path / "pause", before=0, times_ns=early + [t + pause for t in early])
    )
    items = replay_schedule(paused)
    assert items[-1].offset_s == pytest.approx(19 * 0.02 + MAX_GAP_S / 2)
    with pytest.raises(ValueError, match="jump"):  # a start offset inside the jump
        replay_schedule(bag, start_offset_s=offset / 2)


@pytest.mark.rig
def test_replay_node_replays_a_bag_recorded_before_its_clock_started(tmp_path, recorded_as_before):
    """The launch route's bag as it was: the node replays every wrench message at the
    recorded spacing, the first ones at once, and says which it moved."""
    path = clock_bag(tmp_path / "bag")
    expected = [d for _, d in read_bag(path).messages[WRENCH_TOPIC]]
    listener = Listener()
    got = listener.got[WRENCH_TOPIC]
    proc = start_replay(path)
    try:
        listener.spin_until(lambda: len(got) >= len(expected), 40.0)
        assert [d for _, d in got] == expected
        assert np.median(np.diff([t for t, _ in got])) >= 0.015
        assert proc.wait(timeout=20) == 0
        out = proc.stdout.read().decode()
        assert "4 messages of log time 0" in out and "replay finished: 54 messages" in out
    finally:
        stop(proc)
        listener.close()


@pytest.mark.rig
def test_replay_node_refuses_a_bag_whose_log_times_jump(tmp_path):
    pytest.importorskip("rclpy")
    early = [5 * 10**9 + k * SPACING_NS for k in range(20)]
    late = [EPOCH_NS + k * SPACING_NS for k in range(30)]
    path = clock_bag(tmp_path / "jump", before=0, times_ns=early + late)
    proc = run_replay(path)
    assert proc.returncode == 2, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if "error" in line]
    assert len(errors) == 1 and errors[0].startswith("replay_node: error:"), proc.stderr
    assert "jump" in errors[0] and "start_offset_s:=" in errors[0]
    assert "replaying" not in proc.stderr and "Traceback" not in proc.stderr

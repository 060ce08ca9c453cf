"""Replay of recorded bags: the schedule, and the replay node over DDS."""

import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from tendon_grasp_ros.analysis.replay import loop_schedule, replay_schedule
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


def test_replay_node_republishes_with_recorded_spacing(small_bag):
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    expected = read_bag(small_bag).messages[WRENCH_TOPIC]
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("replay_listener", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    got, lock = [], threading.Lock()

    def on_wrench(data):
        with lock:
            got.append((time.monotonic(), bytes(data)))

    node.create_subscription(WrenchStamped, WRENCH_TOPIC, on_wrench, 100, raw=True)
    node.create_subscription(String, PHASE_TOPIC, lambda m: None, 10)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "tendon_grasp_ros.nodes.replay_node",
            "--ros-args",
            "-p",
            f"bag:={small_bag}",
            "-p",
            "wait_for_subscribers_s:=20.0",
        ],
        env=os.environ.copy(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        deadline = time.monotonic() + 40.0
        while time.monotonic() < deadline and len(got) < len(expected):
            executor.spin_once(timeout_sec=0.05)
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
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)

"""Ctrl-C or SIGTERM stops every node's process within 2 s, idle and busy, with its
documented status and no traceback; a rig driving its motors sends them to zero first."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ros_probe import probe_node
from waits import require

from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.bag.recorder import BagRecorder
from tendon_grasp_ros.bag.run_info import WRENCH_TOPIC
from tendon_grasp_ros.common.ros_env import ros_environment
from tendon_grasp_ros.experiment.synthetic import wrench_msg

rclpy = pytest.importorskip("rclpy")

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS

#: What a node may take from the signal to its exit (s).
EXIT_WITHIN_S = 2.0
#: The experiment node's status after an interrupt (its trial, if any, did not end).
INTERRUPTED = 130


class Proc:
    """A node process of this test, its output in a file."""

    def __init__(self, tmp_path: Path, name: str, *args: str) -> None:
        self.log_path = tmp_path / f"{name}.log"
        self.log = self.log_path.open("w")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", f"tendon_grasp_ros.nodes.{name}", *args],
            env=ros_environment(), stdout=self.log, stderr=subprocess.STDOUT,
            start_new_session=True,
        )  # fmt: skip

    def text(self) -> str:
        return self.log_path.read_text()

    def wait_for_line(self, words: str, timeout_s: float = 60.0) -> None:
        require(lambda: words in self.text() or self.proc.poll() is not None, words, timeout_s)
        assert words in self.text(), self.text()[-3000:]

    def stop_with(self, sig: int) -> tuple[int, float]:
        """Send ``sig``; the exit status and the time it took (s)."""
        t0 = time.monotonic()
        self.proc.send_signal(sig)
        try:
            status = self.proc.wait(timeout=10.0)
        finally:
            if self.proc.poll() is None:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5.0)
            self.log.close()
        return status, time.monotonic() - t0

    def kill(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(5.0)
        self.log.close()


def assert_clean_exit(p: Proc, status: int, took_s: float, expected: int = 0) -> None:
    text = p.text()
    assert status == expected, text[-3000:]
    assert took_s <= EXIT_WITHIN_S, (took_s, text[-2000:])
    assert "Traceback" not in text, text[-3000:]


@pytest.fixture
def probe():
    with probe_node("test_shutdown_probe") as node:
        yield node


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["sigint", "sigterm"])
def test_an_idle_node_stops_at_once(tmp_path, sig) -> None:
    """The theory node (its predictions latched, nothing else to do) and the experiment
    node (waiting for ~/start) idle in their executors; a signal ends them."""
    theory = Proc(tmp_path, "theory_node", "--ros-args", "-p", "grasp:=grasp_1")
    exp = Proc(tmp_path, "experiment_node", "--ros-args", "-p", f"output_dir:={tmp_path / 'runs'}")
    try:
        theory.wait_for_line("design ")
        exp.wait_for_line("trial of ")
        status, took = theory.stop_with(sig)
        assert_clean_exit(theory, status, took)
        status, took = exp.stop_with(sig)
        assert_clean_exit(exp, status, took, INTERRUPTED)
    finally:
        theory.kill()
        exp.kill()


def test_a_rig_driving_its_motors_zeroes_them_then_stops(tmp_path, probe) -> None:
    """sim_rig with its controller enabled and a tendon pulled to 5 N: SIGTERM ends it
    within 2 s, and the last motor command it sent is zero on every motor."""
    from sensor_msgs.msg import JointState
    from std_srvs.srv import SetBool

    from tendon_grasp_ros.control import session_of
    from tendon_grasp_ros.nodes import ros_common as rc

    rig = Proc(tmp_path, "sim_rig", "--real-time-factor", "1.0", "--ros-args",
               "-p", f"sim_rig:rig_id:=shutdown-{os.getpid()}")  # fmt: skip
    commands: list[list[float]] = []
    probe.create_subscription(
        JointState, "/tendons/motor_command", lambda m: commands.append(list(m.effort)),
        rc.STREAM_QOS,
    )  # fmt: skip
    setpoint = probe.create_publisher(JointState, "/tendons/setpoint", 10)
    enable = probe.create_client(SetBool, "/tension_controller/enable")
    try:
        rig.wait_for_line("sim_rig ready")
        assert enable.wait_for_service(timeout_sec=20.0)
        future = enable.call_async(SetBool.Request(data=True))
        require(future.done, "the enable answer", 20.0)
        assert future.result().success, future.result().message

        session = session_of(future.result().message)  # the set-points carry it

        def driving() -> bool:
            msg = JointState(name=["f1_t1"], effort=[5.0])
            msg.header.frame_id = session
            setpoint.publish(msg)
            return bool(commands) and commands[-1][0] > 0.1

        require(driving, "the motor of f1_t1 driven", 20.0)
        status, took = rig.stop_with(signal.SIGTERM)
        assert_clean_exit(rig, status, took)
        time.sleep(0.3)  # (anything still in flight arrives; the process is gone)
        assert np.all(np.array(commands[-1]) == 0.0), commands[-3:]
    finally:
        rig.kill()


@pytest.fixture
def long_bag(tmp_path):
    """A bag of 20 s of wrenches at 100 Hz: a replay stays busy through the test."""
    path = tmp_path / "bag"
    with BagRecorder(path) as rec:
        rec.add_topic(WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped", "reliable")
        for k in range(2000):
            t = 10**9 + k * 10_000_000
            rec.write(WRENCH_TOPIC, wrench_msg(t, np.full(6, float(k))), t)
    assert read_bag(path).count(WRENCH_TOPIC) == 2000
    return path


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["sigint", "sigterm"])
def test_a_replay_in_progress_stops_at_once(tmp_path, long_bag, sig) -> None:
    replay = Proc(tmp_path, "replay_node", "--ros-args", "-p", f"bag:={long_bag}")
    try:
        replay.wait_for_line("replaying 2000 messages")
        time.sleep(0.5)  # (well into its 20 s)
        status, took = replay.stop_with(sig)
        assert_clean_exit(replay, status, took)
        assert "replay finished" not in replay.text()
    finally:
        replay.kill()

"""What the rig nodes tell an operator: the JR3 node's bias answer in plain numbers, and
diagnostics whose level matches what the sensor delivers; a node process's log lines with
their time, and its cleanup that a second signal does not cut short. (The tension
controller's enable refusal: test_tension_controller.py; the experiment node's answers:
test_experiment_node.py.)

The nodes run in this process against a simulated rig (``driver: sim``, the ``ctx`` fixture
of conftest.py); the log-line and signal cases start a Python process.
"""

from __future__ import annotations

import re
import time

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from node_fixtures import SIM
from rclpy.context import Context
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from tendon_grasp_ros.control import SteppedLoop
from tendon_grasp_ros.nodes.jr3_node import Jr3Node, bias_message, sensor_status

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS

NUMBER = r"-?\d+(\.\d+)?(e-?\d+)?"
TRIPLE = rf"\[{NUMBER}, {NUMBER}, {NUMBER}\]"


class Published:
    """Stands in for a publisher: keeps what the node publishes."""

    def __init__(self) -> None:
        self.msgs: list = []

    def publish(self, msg) -> None:
        self.msgs.append(msg)


def test_the_bias_answer_carries_plain_numbers(ctx: Context) -> None:
    node = Jr3Node(context=ctx, parameter_overrides=SIM)
    try:
        res = node.on_bias(Trigger.Request(), Trigger.Response())
        assert res.success
        pattern = rf"bias: force {TRIPLE} N, torque {TRIPLE} N m \(mean of \d+ samples\)"
        assert re.fullmatch(pattern, res.message), res.message
    finally:
        node.destroy_node()


def test_bias_message_of_numpy_values() -> None:
    import numpy as np

    bias = np.array([0.30194, -0.1, 1.5, 0.0, 0.001234, -0.02])
    assert (
        bias_message(bias) == "bias: force [0.3019, -0.1, 1.5] N, torque [0.0, 0.0012, -0.02] N m"
    )
    assert bias_message(bias, 50).endswith("N m (mean of 50 samples)")


def test_sensor_status_levels() -> None:
    ok = dict(saturated=0, near_saturation=0)
    assert sensor_status(ok, None, 1000.0) == (DiagnosticStatus.OK, "ok")  # rate not yet known
    assert sensor_status(ok, 900.0, 1000.0) == (DiagnosticStatus.OK, "ok")
    level, text = sensor_status(ok, 650.0, 1000.0)
    assert level == DiagnosticStatus.WARN
    assert text == "650 samples/s, below 90% of publish_rate_hz 1000"
    near = dict(ok, near_saturation=3)
    assert sensor_status(near, 1000.0, 1000.0) == (DiagnosticStatus.WARN, "near saturation")
    level, text = sensor_status(dict(ok, saturated=1), 650.0, 1000.0)
    assert level == DiagnosticStatus.ERROR
    assert text.startswith("saturated samples withheld") and "650 samples/s" in text


def test_a_jr3_below_its_rate_warns_in_its_diagnostics(ctx: Context) -> None:
    """Configured at 1 kHz and read at most 500 times a second: the sensor's diagnostics
    WARN with the rate it delivers, where they said OK."""
    node = Jr3Node(
        context=ctx,
        loop_class=SteppedLoop,
        parameter_overrides=[*SIM, Parameter("publish_rate_hz", value=1000.0)],
    )
    node.pub_diag = Published()
    try:
        node.publish_diagnostics()  # the first: no rate yet
        t_end = time.monotonic() + 0.5
        while time.monotonic() < t_end:
            node.runner.step(node.clock.now_s())
            time.sleep(0.002)
        node.publish_diagnostics()
        first, status = (m.status[0] for m in node.pub_diag.msgs)
        assert first.level == DiagnosticStatus.OK, first.message
        values = {kv.key: kv.value for kv in status.values}
        assert status.level == DiagnosticStatus.WARN, status.message
        assert 0 < float(values["sample_rate_hz"]) <= 500.0
        assert values["publish_rate_hz"] == "1000.0"
        assert "below 90% of publish_rate_hz 1000" in status.message
    finally:
        node.destroy_node()


def test_a_jr3_node_stepped_at_its_rate_is_ok(ctx: Context) -> None:
    """The same node stepped once per sample period of simulated time (as the lockstep
    engine steps it) delivers its rate: OK."""
    node = Jr3Node(
        context=ctx,
        loop_class=SteppedLoop,
        parameter_overrides=[*SIM, Parameter("publish_rate_hz", value=50.0)],
    )
    node.pub_diag = Published()
    try:
        node.publish_diagnostics()
        t0 = node.clock.now_s()
        for k in range(25):  # on the rig's clock (its own thread), absolute deadlines
            while node.clock.now_s() < t0 + k * 0.02:
                time.sleep(0.001)
            node.runner.step(node.clock.now_s())
        node.publish_diagnostics()
        status = node.pub_diag.msgs[-1].status[0]
        values = {kv.key: kv.value for kv in status.values}
        assert status.level == DiagnosticStatus.OK, status.message
        assert float(values["sample_rate_hz"]) >= 45.0
    finally:
        node.destroy_node()


def test_every_python_logging_line_of_a_node_process_has_its_time() -> None:
    """A node process's Python-logging lines (the drivers, the simulated rig) are laid out as
    rclpy's console lines, time included."""
    import subprocess
    import sys

    code = (
        "import logging, rclpy\n"
        "from tendon_grasp_ros.nodes import ros_common as rc\n"
        "rc.init_ros(['node'])\n"  # what every node's main does first
        "rclpy.try_shutdown()\n"
        "logging.getLogger('tendon_grasp_ros.sim_rig').info('frames on the bus')\n"
        "logging.getLogger('tendon_grasp_ros.tension_controller').error('motor array tripped')\n"
    )
    t0 = time.time()
    err = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    ).stderr
    lines = err.splitlines()
    assert len(lines) == 2, err
    for line, (level, name, text) in zip(
        lines,
        [
            ("INFO", "sim_rig", "frames on the bus"),
            ("ERROR", "tension_controller", "motor array tripped"),
        ],
    ):
        m = re.fullmatch(
            rf"\[{level}\] \[(\d+\.\d{{9}})\] \[tendon_grasp_ros\.{name}\]: {text}", line
        )
        assert m, line
        assert t0 - 1.0 <= float(m.group(1)) <= time.time() + 1.0


def test_a_second_signal_does_not_cut_a_node_s_cleanup_short() -> None:
    """Ctrl-C under ``ros2 launch`` reaches every node twice (the terminal's and launch's
    SIGINT): the first stops the node, the second must not interrupt its cleanup."""
    import subprocess
    import sys

    code = (
        "import os, signal, time, rclpy\n"
        "from tendon_grasp_ros.nodes import ros_common as rc\n"
        "rc.init_ros(['node'])\n"
        "try:\n"
        "    os.kill(os.getpid(), signal.SIGINT)\n"
        "    time.sleep(5.0)\n"
        "    print('not interrupted')\n"
        "except KeyboardInterrupt:\n"
        "    os.kill(os.getpid(), signal.SIGINT)  # while cleaning up\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    time.sleep(0.2)\n"
        "    print('cleanup finished')\n"
        "finally:\n"
        "    rclpy.try_shutdown()\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "cleanup finished", out.stderr

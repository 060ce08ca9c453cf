"""The tension controller node (nodes/tension_controller.py): its parameters loaded from
tension_controller.yaml, declared with ranges and retunable at run time, the tendon subset
it drives, the limits that no parameter can raise (params file, ``ros2 param set``, a
SetParameters request), its one-line refusals at start-up, and the services its enable
refusal names.

The nodes run in this process against a simulated rig (``driver: sim``, the ``ctx`` fixture
of conftest.py), each test in a context of its own; the command-line cases start the node as
a process.
"""

from __future__ import annotations

import math
import subprocess
import sys
import threading
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
import rclpy
import yaml
from node_fixtures import SIM, yaml_params
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.exceptions import ParameterException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import SetBool
from waits import wait_for

from tendon_grasp_ros.bag.cdr import joint_state_values
from tendon_grasp_ros.control.pi import PiConfigError
from tendon_grasp_ros.hardware import config_file, load_rig_config
from tendon_grasp_ros.nodes import ros_common as rc
from tendon_grasp_ros.nodes.tension_controller import TensionControllerNode

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS


def test_tension_controller_loads_yaml_and_declares_ranges(ctx: Context) -> None:
    node = TensionControllerNode(context=ctx, parameter_overrides=SIM)
    try:
        expected = yaml_params("tension_controller.yaml", "tension_controller")
        for name, value in expected.items():
            if name not in ("driver", "rig_config"):
                assert node.get_parameter(name).value == value, name
        cfg = node.loop.controller.config
        assert (cfg.kp_a_per_n, cfg.ki_a_per_n_s) == (
            expected["kp_a_per_n"],
            expected["ki_a_per_n_s"],
        )
        assert cfg.pretension_n == expected["pretension_n"] == 1.0
        assert node.runner.period_s == pytest.approx(1.0 / expected["rate_hz"])
        assert node.names == tuple(load_rig_config().channels)  # [""]: every channel
        d = node.describe_parameter("kp_a_per_n")
        assert d.description and d.floating_point_range[0].to_value == 10.0
        assert node.describe_parameter("rate_hz").read_only
    finally:
        node.destroy_node()


def test_gains_retune_at_run_time_and_bad_values_are_refused(ctx: Context) -> None:
    node = TensionControllerNode(context=ctx, parameter_overrides=SIM)
    try:
        ok = node.set_parameters(
            [
                Parameter("kp_a_per_n", value=0.08),
                Parameter("antiwindup", value="conditional_integration"),
                Parameter("tension_ceiling_n", value=[12.0] * 12),
            ]
        )
        assert all(r.successful for r in ok)
        cfg = node.loop.controller.config
        assert cfg.kp_a_per_n == 0.08 and cfg.antiwindup == "conditional_integration"
        assert cfg.tension_ceiling_n == (12.0,) * 12
        above = cfg.output_max_a + 0.05
        bad = node.set_parameters([Parameter("output_min_a", value=above)])[0]
        assert not bad.successful and "output_min_a" in bad.reason  # above output_max_a
        assert node.loop.controller.config.output_min_a == 0.0
        mode = node.set_parameters([Parameter("antiwindup", value="clamp")])[0]
        assert not mode.successful and "antiwindup" in mode.reason
        ceiling = node.set_parameters([Parameter("tension_ceiling_n", value=[10.0, 11.0])])[0]
        assert not ceiling.successful and "1 or 12 values" in ceiling.reason
        out_of_range = node.set_parameters([Parameter("kp_a_per_n", value=-1.0)])[0]
        assert not out_of_range.successful
        assert not node.set_parameters([Parameter("rate_hz", value=50.0)])[0].successful
        assert node.set_parameters([Parameter("setpoint_timeout_s", value=2.0)])[0].successful
        assert node.loop.setpoint_timeout_s == 2.0
    finally:
        node.destroy_node()


def test_tendon_subset_from_parameters(ctx: Context) -> None:
    names = ["f1_t1", "f1_t2", "f2_t1"]
    node = TensionControllerNode(
        context=ctx, parameter_overrides=[*SIM, Parameter("tendon_names", value=names)]
    )
    try:
        assert node.names == tuple(names) and node.loop.controller.n == 3
        assert node.array.channels == (0, 1, 6)
    finally:
        node.destroy_node()
    with pytest.raises(ValueError, match=r"not in .*channels"):
        TensionControllerNode(
            context=ctx, parameter_overrides=[*SIM, Parameter("tendon_names", value=["f7_t1"])]
        )


def test_enable_refused_names_the_services_that_clear_the_fault(ctx: Context) -> None:
    node = TensionControllerNode(context=ctx, parameter_overrides=SIM)
    try:
        node.array.wait_for_telemetry(5.0)
        node.emergency_stop()
        res = node.on_enable(SetBool.Request(data=True), SetBool.Response())
        assert not res.success
        assert res.message == (
            "enable refused: motor array tripped: emergency stop requested; motors are at"
            " zero. Fix the cause, then call /tension_controller/clear_fault and"
            " /tension_controller/enable"
        )
        assert "reset_fault()" not in res.message
    finally:
        node.destroy_node()


class _Tap:
    """A publisher that also keeps what it publishes, with the thread that published it."""

    def __init__(self, pub) -> None:
        self.pub, self.sent = pub, []

    def publish(self, msg) -> None:
        self.sent.append((threading.current_thread().name, msg))
        self.pub.publish(msg)

    def __getattr__(self, name):
        return getattr(self.pub, name)


def test_a_driver_trip_publishes_its_zero_command_at_once(ctx: Context) -> None:
    """A fault the driver finds in its receive thread (a frozen load cell, which the drivers
    flag) is published as a zero motor command by that thread, when the motors are stopped,
    not at the next control period; once per latched fault."""
    from tendon_grasp_ros.hardware.sim.registry import running_rig

    node = TensionControllerNode(context=ctx, parameter_overrides=SIM)
    try:
        rig = running_rig(node.array.config.sim_bus_channel)
        node.array.wait_for_telemetry(5.0)
        tap = node.pub_cmd = _Tap(node.pub_cmd)
        assert node.on_enable(SetBool.Request(data=True), SetBool.Response()).success
        assert wait_for(lambda: any(n == "tension-loop" for n, _ in tap.sent), 5.0)
        rig.faults.freeze_load_cell(node.names[0])
        assert wait_for(lambda: node.loop.fault is not None, 5.0)
        assert "LoadCellStale" in node.loop.fault
        at_once = [m for n, m in tap.sent if n != "tension-loop"]
        assert len(at_once) == 1 and not any(joint_state_values(at_once[0])[2]), at_once
        node.emergency_stop()  # the fault is latched already: the motors were stopped then
        assert len([m for n, m in tap.sent if n != "tension-loop"]) == 1
    finally:
        node.destroy_node()


# -- limits that no parameter can raise -----------------------------------------------------
INF, NAN = math.inf, math.nan
#: (parameter, refused value, what the refusal says besides the parameter's name)
REFUSED = [
    ("tension_ceiling_n", [INF], "[inf]"),
    ("tension_ceiling_n", [NAN], "[nan]"),
    ("tension_ceiling_n", [1e6], "above the rig's absolute limit 30.0 N"),
    ("tension_ceiling_n", [20.0] * 11 + [31.0], "31.0 N is above the rig's absolute limit"),
    ("output_min_a", -3.0, "-3.0 A must be at least 0 A: a tendon cannot push"),
    ("output_max_a", 3.5, "3.5 A must be > 0 and at most the rig's absolute current limit 3.0"),
    ("output_max_a", INF, "inf"),
    ("output_max_a", NAN, "nan"),
    ("kp_a_per_n", NAN, "nan"),
    ("ki_a_per_n_s", INF, "inf"),
    ("pretension_n", NAN, "nan"),
    ("max_dt_s", INF, "inf"),
    ("setpoint_timeout_s", NAN, "nan"),
]


def params_file(tmp_path: Path, values: dict) -> Path:
    f = tmp_path / "bad_params.yaml"
    f.write_text(yaml.safe_dump({"tension_controller": {"ros__parameters": values}}))
    return f


class KeptController(TensionControllerNode):
    """A controller kept even when its construction fails, so the test can destroy it (a
    node left to the garbage collector stays on the graph meanwhile)."""

    made: ClassVar[list[Node]] = []

    def __init__(self, **kwargs) -> None:
        KeptController.made.append(self)
        super().__init__(**kwargs)


@pytest.mark.parametrize(("name", "value", "said"), REFUSED)
def test_a_params_file_cannot_raise_a_limit(tmp_path, name: str, value, said: str) -> None:
    context = Context()
    extra = ["--params-file", str(params_file(tmp_path, {name: value}))]
    rclpy.init(context=context, args=["test", "--ros-args", *rc.rig_params_files(), *extra])
    try:
        with pytest.raises((PiConfigError, ParameterException)) as info:
            KeptController(context=context, parameter_overrides=SIM)
        assert name in str(info.value) and said in str(info.value), str(info.value)
    finally:
        while KeptController.made:
            Node.destroy_node(KeptController.made.pop())  # refused before any motor or loop
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize(("name", "value", "said"), REFUSED)
def test_ros2_param_set_cannot_raise_a_limit(ctx: Context, name: str, value, said: str) -> None:
    node = TensionControllerNode(context=ctx, parameter_overrides=SIM)
    try:
        before = node.loop.controller.config, node.loop.setpoint_timeout_s
        param_before = list(np.atleast_1d(node.get_parameter(name).value))
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and name in result.reason, result.reason
        assert said in result.reason, result.reason
        assert (node.loop.controller.config, node.loop.setpoint_timeout_s) == before
        assert list(np.atleast_1d(node.get_parameter(name).value)) == param_before
    finally:
        node.destroy_node()


def test_a_set_parameters_request_over_the_service_is_refused(ctx: Context) -> None:
    node = TensionControllerNode(context=ctx, parameter_overrides=SIM)
    caller = Node("param_caller", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    executor.add_node(caller)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        client = caller.create_client(SetParameters, "/tension_controller/set_parameters")
        assert client.wait_for_service(timeout_sec=10.0)
        request = SetParameters.Request(
            parameters=[Parameter("tension_ceiling_n", value=[1e6]).to_parameter_msg()]
        )
        future = client.call_async(request)
        assert wait_for(future.done, 10.0), "set_parameters not answered"
        (result,) = future.result().results
        assert not result.successful and "absolute limit 30.0 N" in result.reason
        assert node.loop.controller.config.tension_ceiling_n == 28.0
    finally:
        executor.shutdown(timeout_sec=2.0)
        thread.join(timeout=2.0)
        caller.destroy_node()
        node.destroy_node()


def run_controller(*ros_args: str) -> subprocess.CompletedProcess:
    """The tension_controller as ``ros2 run`` starts it, with the package's params file."""
    return subprocess.run(
        [sys.executable, "-m", "tendon_grasp_ros.nodes.tension_controller", "--ros-args",
         "--params-file", str(config_file("tension_controller.yaml")), "-p", "driver:=sim",
         *ros_args],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip


def test_a_refused_params_file_ends_the_node_with_one_line(tmp_path) -> None:
    bad = params_file(tmp_path, {"tension_ceiling_n": [INF]})
    done = run_controller("--params-file", str(bad))
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    line = done.stderr.strip().splitlines()[-1]
    assert line.startswith("tension_controller: cannot start: ") and "tension_ceiling_n" in line


def test_a_rig_yaml_beyond_the_physical_maximum_ends_the_node(tmp_path) -> None:
    text = config_file("rig.yaml").read_text()
    old = "current_limit_a: 3.0      #"
    assert old in text
    bad = tmp_path / "rig.yaml"
    bad.write_text(
        text.replace(old, "current_limit_a: 1.0e+12  #").replace(
            "dbc_file: tendon_rig.dbc", f"dbc_file: {config_file('tendon_rig.dbc')}"
        )
    )
    done = run_controller("-p", f"rig_config:={bad}")
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    line = done.stderr.strip().splitlines()[-1]
    assert str(bad) in line and "'limits.current_limit_a'" in line and "10.0 A" in line, line


@pytest.mark.parametrize(
    ("override", "said"),
    [
        ("rate_hz:=abc", "expected a floating-point number"),
        ("rate_hz:=100", "with a dot"),
        ("rate_hz:=5000.0", "[10, 1000]"),
        ("kp_a_per_n:=.nan", "finite"),
        ("rte_hz:=100.0", "did you mean 'rate_hz'"),
    ],
)
def test_a_bad_command_line_override_is_named_in_one_line(override: str, said: str) -> None:
    done = run_controller("-p", override)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    line = done.stderr.strip().splitlines()[-1]
    assert line.startswith("tension_controller: cannot start: the command line: ")
    assert f"'-p {override}'" in line and said in line, line


def test_a_missing_can_device_ends_the_node_with_one_line() -> None:
    # a CAN channel that exists on no machine: the driver cannot open it
    done = run_controller("-p", "driver:=can", "-p", "can_channel:=nocan9")
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    line = done.stderr.strip().splitlines()[-1]
    assert line.startswith("tension_controller: cannot start: cannot open CAN bus"), line
    assert "nocan9" in line and "ip link" in line, line

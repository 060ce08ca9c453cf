"""The rig's managed nodes: every lifecycle transition of the tension controller and the JR3
node, in this process against a simulated rig, and what each leaves the motors doing."""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.context import Context  # noqa: E402
from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402
from trial_config import calibrated_cells, rig_yaml_of_own_channel  # noqa: E402
from waits import require  # noqa: E402

from tendon_grasp_ros.hardware import load_rig_config  # noqa: E402
from tendon_grasp_ros.hardware.sim import SimRig, load_sim_config  # noqa: E402
from tendon_grasp_ros.hardware.sim.demo_fingers import demo_fingers  # noqa: E402
from tendon_grasp_ros.nodes import ros_common as rc  # noqa: E402
from tendon_grasp_ros.nodes.jr3_node import Jr3Node  # noqa: E402
from tendon_grasp_ros.nodes.tension_controller import TensionControllerNode  # noqa: E402

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS

LOG = logging.getLogger("test_lifecycle")
OK = TransitionCallbackReturn.SUCCESS
MANAGED = [Parameter("driver", value="sim"), Parameter("autostart", value=False)]


@dataclass
class Bench:
    ctx: Context
    rig: SimRig


@pytest.fixture
def bench(tmp_path) -> Iterator[Bench]:
    """A simulated rig on a channel of this test and a context whose nodes find it."""
    rig_yaml = rig_yaml_of_own_channel(tmp_path, "test_lc")
    rig = SimRig(
        calibrated_cells(load_sim_config()), load_rig_config(rig_yaml), demo_fingers(), LOG
    )
    rig.start(real_time_factor=1.0)
    ctx = Context()
    rclpy.init(context=ctx, args=["test", "--ros-args", "-p", f"rig_config:={rig_yaml}"])
    try:
        yield Bench(ctx, rig)
    finally:
        rclpy.try_shutdown(context=ctx)
        rig.close()


def enable(node, on: bool = True) -> SetBool.Response:
    return node.on_enable(SetBool.Request(data=on), SetBool.Response())


def status(node) -> dict:
    return node.status()


def test_the_controller_walks_every_transition(bench: Bench) -> None:
    node = TensionControllerNode(context=bench.ctx, parameter_overrides=MANAGED)
    fw = bench.rig.firmware
    try:
        # unconfigured: no bus open, nothing driven; enable says what to do; e-stop answers
        assert node.lifecycle == "unconfigured" and node.array is None
        assert status(node)["lifecycle"] == "unconfigured" and not status(node)["enabled"]
        res = enable(node)
        assert not res.success and "lifecycle set /tension_controller configure" in res.message
        stop = node.on_emergency_stop(Trigger.Request(), Trigger.Response())
        assert stop.success and "no motor driven" in stop.message
        # configure: the bus opens, the loop does not run yet
        assert node.trigger_configure() == OK
        assert node.lifecycle == "inactive" and node.array is not None
        node.array.wait_for_telemetry(2.0)
        assert not node.runner.running
        res = enable(node)
        assert not res.success and "lifecycle set /tension_controller activate" in res.message
        # activate: the loop runs; the motors still wait for enable
        assert node.trigger_activate() == OK
        assert node.lifecycle == "active" and node.runner.running
        assert not node.loop.enabled and np.all(fw.drive_currents_a() == 0.0)
        # the e-stop given while unconfigured is latched across configure and activate
        res = enable(node)
        assert not res.success and "emergency stop" in res.message and "clear_fault" in res.message
        assert status(node)["fault"] == "emergency stop requested"
        cleared = node.on_clear_fault(Trigger.Request(), Trigger.Response())
        assert "cleared: emergency stop" in cleared.message
        res = enable(node)
        assert res.success and node.loop.enabled
        msg = JointState(name=list(node.names), effort=[5.0] * len(node.names))
        node.on_setpoint(msg)  # no session token: refused, the tendons at the pretension
        time.sleep(0.1)
        pretension = node.loop.controller.config.pretension_n
        assert np.allclose(node.loop.last.setpoint_n, pretension)
        assert node.loop.refused_setpoints == 1 and status(node)["session_open"]
        msg.header.frame_id = node.loop.session
        assert node.loop.session in res.message
        node.on_setpoint(msg)
        require(lambda: np.all(fw.drive_currents_a() > 0.1), "the motors driven")
        # deactivate: every motor at zero and disabled, and no command after it
        assert node.trigger_deactivate() == OK
        assert node.lifecycle == "inactive" and not node.runner.running
        assert not node.loop.enabled
        require(lambda: np.all(fw.drive_currents_a() == 0.0), "the motors at zero")
        ticks = node.runner.timing.snapshot().iterations
        node.on_setpoint(msg)  # ignored while inactive
        time.sleep(0.05)
        assert np.all(fw.drive_currents_a() == 0.0)
        assert node.runner.timing.snapshot().iterations == ticks  # the loop stands
        # activate again: the loop restarts, the motors disabled until enabled again
        assert node.trigger_activate() == OK and node.runner.running
        assert not node.loop.enabled and enable(node).success
        # cleanup from inactive closes the bus
        assert node.trigger_deactivate() == OK
        array = node.array
        assert node.trigger_cleanup() == OK
        assert node.lifecycle == "unconfigured" and node.array is None
        with pytest.raises(Exception, match="closed"):
            array.set_currents(np.zeros(len(node.names)))
        # and it can be configured anew
        assert node.trigger_configure() == OK and node.trigger_activate() == OK
        node.array.wait_for_telemetry(2.0)  # a new bus: enable needs fresh telemetry first
        res = enable(node)
        assert res.success
        node.on_setpoint(msg)  # the set-points of the last session: refused
        time.sleep(0.1)
        assert node.loop.refused_setpoints == 1
        assert np.allclose(node.loop.last.setpoint_n, pretension)
        msg.header.frame_id = node.loop.session
        node.on_setpoint(msg)
        require(lambda: np.all(fw.drive_currents_a() > 0.1), "the motors driven again")
        # shutdown from active: zero first
        assert node.trigger_shutdown() == OK
        assert node.lifecycle == "finalized" and node.array is None
        require(lambda: np.all(fw.drive_currents_a() == 0.0), "the motors at zero")
    finally:
        node.destroy_node()


def test_a_latched_fault_survives_every_transition_until_clear_fault(bench: Bench) -> None:
    """An e-stop while active, then deactivate, cleanup, configure and activate: the new
    bus comes up tripped (its drivers sent zero), enable is refused until clear_fault."""
    node = TensionControllerNode(context=bench.ctx, parameter_overrides=MANAGED)
    fw = bench.rig.firmware
    try:
        assert node.trigger_configure() == OK and node.trigger_activate() == OK
        node.array.wait_for_telemetry(2.0)
        assert enable(node).success
        node.on_emergency_stop(Trigger.Request(), Trigger.Response())
        for step in (node.trigger_deactivate, node.trigger_cleanup):
            assert step() == OK
            assert status(node)["fault"] == "emergency stop requested", step
        assert node.array is None
        assert node.trigger_configure() == OK and node.trigger_activate() == OK
        node.array.wait_for_telemetry(2.0)
        assert node.array.fault == "emergency stop requested"
        res = enable(node)
        assert not res.success and "clear_fault" in res.message
        require(lambda: np.all(fw.drive_currents_a() == 0.0), "the motors at zero")
        assert (
            "cleared: emergency stop"
            in node.on_clear_fault(Trigger.Request(), Trigger.Response()).message
        )
        assert status(node)["fault"] is None and enable(node).success
    finally:
        node.destroy_node()


def test_a_refused_configuration_leaves_the_controller_unconfigured(bench: Bench) -> None:
    bad = [*MANAGED, Parameter("tendon_names", value=["f7_t1"])]
    node = TensionControllerNode(context=bench.ctx, parameter_overrides=bad)
    try:
        assert node.trigger_configure() != OK
        assert node.lifecycle == "unconfigured" and node.array is None
        assert "f7_t1" in str(node.configure_error)
        assert not enable(node).success
        assert json.loads(json.dumps(status(node)))["lifecycle"] == "unconfigured"
    finally:
        node.destroy_node()
    # with autostart (the default) the same refusal is raised by the constructor, one error
    with pytest.raises(ValueError, match="f7_t1"):
        TensionControllerNode(
            context=bench.ctx,
            parameter_overrides=[Parameter("driver", value="sim"), bad[-1]],
        )


def test_a_refused_limit_is_a_failed_configure(bench: Bench) -> None:
    over = [*MANAGED, Parameter("tension_ceiling_n", value=[1000.0])]
    node = TensionControllerNode(context=bench.ctx, parameter_overrides=over)
    try:
        assert node.trigger_configure() != OK
        assert "absolute limit" in str(node.configure_error)
        assert node.array is None  # no bus opened for a configuration beyond the limits
    finally:
        node.destroy_node()


def test_the_jr3_node_walks_every_transition(bench: Bench) -> None:
    node = Jr3Node(
        context=bench.ctx,
        parameter_overrides=[*MANAGED, Parameter("publish_rate_hz", value=200.0)],
    )
    try:
        assert node.lifecycle == "unconfigured" and node.jr3 is None
        res = node.on_bias(Trigger.Request(), Trigger.Response())
        assert not res.success and "activate it first" in res.message
        assert node.trigger_configure() == OK and node.jr3 is not None
        assert not node.runner.running and node.samples == 0
        assert node.trigger_activate() == OK
        require(lambda: node.samples > 20, "JR3 samples")
        assert node.on_bias(Trigger.Request(), Trigger.Response()).success
        assert node.trigger_deactivate() == OK
        seen = node.samples
        time.sleep(0.1)
        assert node.samples == seen  # no stream while inactive
        jr3 = node.jr3
        assert node.trigger_cleanup() == OK and node.jr3 is None
        with pytest.raises(Exception, match="closed"):
            jr3.read()
        assert node.trigger_configure() == OK and node.trigger_activate() == OK
        require(lambda: node.samples > seen, "JR3 samples again")
        assert node.trigger_shutdown() == OK and node.lifecycle == "finalized"
    finally:
        node.destroy_node()


def test_a_destroyed_managed_node_leaves_the_graph_at_once(bench: Bench) -> None:
    """rclpy's lifecycle state machine holds the node's handle: the node must still be gone
    from the graph as soon as it is destroyed, not when the garbage collector runs."""
    probe = rclpy.create_node("lifecycle_probe", context=bench.ctx)
    try:
        node = TensionControllerNode(context=bench.ctx, parameter_overrides=MANAGED)
        require(lambda: "tension_controller" in probe.get_node_names(), "the node", 10.0)
        node.destroy_node()
        require(lambda: "tension_controller" not in probe.get_node_names(), "the node gone", 10.0)
    finally:
        probe.destroy_node()


def test_configure_and_activate_raises_the_refusal(bench: Bench) -> None:
    """What sim_rig does with its nodes: a refusal comes out as the error that refused."""
    bad = [*MANAGED, Parameter("tendon_names", value=["f7_t1"])]
    node = TensionControllerNode(context=bench.ctx, parameter_overrides=bad)
    try:
        with pytest.raises(ValueError, match="f7_t1"):
            rc.configure_and_activate(node)
        assert node.lifecycle == "unconfigured"
    finally:
        node.destroy_node()

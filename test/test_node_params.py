"""Node parameters: loaded from config/*.yaml, declared with ranges, retunable at run time.

The nodes run in this process against a simulated rig (``driver: sim``), each test in a
context of its own; nothing here needs another process.
"""

from __future__ import annotations

import logging
import uuid
from collections.abc import Iterator

import pytest
import rclpy
import yaml
from rclpy.context import Context
from rclpy.parameter import Parameter

from tendon_grasp_ros.hardware import config_file, load_rig_config
from tendon_grasp_ros.hardware.sim import SimRig, load_sim_config, registry
from tendon_grasp_ros.hardware.sim.demo import demo_fingers
from tendon_grasp_ros.nodes import ros_common as rc
from tendon_grasp_ros.nodes.jr3_node import Jr3Node
from tendon_grasp_ros.nodes.tension_controller import TensionControllerNode

LOG = logging.getLogger("test_node_params")


def yaml_params(name: str, node: str) -> dict:
    return yaml.safe_load(config_file(name).read_text())[node]["ros__parameters"]


@pytest.fixture
def ctx(tmp_path) -> Iterator[Context]:
    """A context with both params files, and a simulated rig on a channel of this test,
    named in a rig.yaml of this test that the nodes get through their rig_config parameter."""
    channel = f"test_np_{uuid.uuid4().hex}"
    data = yaml.safe_load(config_file("rig.yaml").read_text())
    data["sim"]["bus_channel"] = channel
    data["dbc_file"] = str(config_file(data["dbc_file"]))
    rig_yaml = tmp_path / "rig.yaml"
    rig_yaml.write_text(yaml.safe_dump(data))
    rig = SimRig(load_sim_config(), load_rig_config(rig_yaml), demo_fingers(), LOG)
    rig.start(real_time_factor=1.0)
    context = Context()
    rclpy.init(
        context=context,
        args=[
            "test",
            "--ros-args",
            *rc.rig_params_files(),
            "-p",
            f"rig_config:={rig_yaml}",
        ],
    )
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)
        rig.close()
        assert registry._rigs.get(channel) is None


SIM = [Parameter("driver", value="sim")]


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


def test_jr3_node_loads_yaml_and_sets_the_filter_stage(ctx: Context) -> None:
    node = Jr3Node(context=ctx, parameter_overrides=SIM)
    try:
        expected = yaml_params("jr3.yaml", "jr3_node")
        for name in ("frame_id", "publish_rate_hz", "filter_stage", "tare_samples"):
            assert node.get_parameter(name).value == expected[name], name
        assert node.jr3.filter_stage == expected["filter_stage"]
        assert node.set_parameters([Parameter("filter_stage", value=4)])[0].successful
        assert node.jr3.filter_stage == 4
        assert not node.set_parameters([Parameter("filter_stage", value=7)])[0].successful
        assert node.jr3.filter_stage == 4
        assert node.describe_parameter("filter_stage").integer_range[0].to_value == 6
    finally:
        node.destroy_node()

"""What the tests of the nodes in this process share (the ``ctx`` fixture, their context
and its simulated rig, is in conftest.py): the override that puts a node on the simulated
rig, and a node's parameters as its package params file gives them."""

from __future__ import annotations

import yaml
from rclpy.parameter import Parameter

from tendon_grasp_ros.hardware import config_file

SIM = [Parameter("driver", value="sim")]


def yaml_params(name: str, node: str) -> dict:
    return yaml.safe_load(config_file(name).read_text())[node]["ros__parameters"]

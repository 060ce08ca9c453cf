"""One row of a node's parameter table: name, default, description, range. Each node keeps
one table of these; :func:`~tendon_grasp_ros.nodes.ros_common.declare` declares it with
ROS descriptors and :mod:`~tendon_grasp_ros.nodes.params_check` checks params files
against it before rclpy reads them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Param:
    """A parameter to declare: default, description, optional range (inclusive)."""

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = True

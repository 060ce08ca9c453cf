"""The environment of a ROS process of this package, with the network rule applied."""

from __future__ import annotations

import os
import sys


def ros_environment() -> dict[str, str]:
    """This process's environment with the network rule applied."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("ROS_DOMAIN_ID", "42")
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    env["PYTHONUNBUFFERED"] = "1"
    return env

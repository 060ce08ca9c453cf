"""Republish a recorded bag's topics with their original timing (no rosbag2 needed).

Parameters: ``bag`` (directory or .mcap), ``rate`` (1.0 = recorded speed), ``loop``,
``start_offset_s``, ``topics`` (empty = all), ``exit_when_done``, ``wait_for_subscribers_s``
(wait up to this long for a subscriber on every topic before starting; 0 = start at once).

A damaged, unreadable or empty bag is refused before anything is published: one line on
stderr and exit status 2. A truncated bag is replayed up to its cut, with a warning.
"""

from __future__ import annotations

import importlib
import threading
import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from tendon_grasp_ros.analysis.replay import loop_schedule, replay_check, replay_schedule
from tendon_grasp_ros.bag.qos import parse_qos_yaml
from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.nodes import ros_common as rc


def message_class(type_name: str):
    """The Python message class of ``pkg/msg/Name``."""
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def offered_qos(metadata: dict[str, str]) -> QoSProfile:
    """The QoS a recorded publisher offered (latched topics stay latched on replay)."""
    profiles = parse_qos_yaml(metadata.get("offered_qos_profiles", ""))
    p = profiles[0] if profiles else None
    latched = p is not None and p.durability == "transient_local"
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(1, p.depth if p else 10),
        reliability=ReliabilityPolicy.BEST_EFFORT
        if p is not None and p.reliability == "best_effort"
        else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class BagReplay(Node):
    """Publishes every message of a bag at its recorded time offset, scaled by ``rate``."""

    def __init__(self) -> None:
        super().__init__("replay_node")
        self.declare_parameter("bag", "")
        self.declare_parameter("rate", 1.0)
        self.declare_parameter("loop", False)
        self.declare_parameter("start_offset_s", 0.0)
        self.declare_parameter("topics", [""])
        self.declare_parameter("exit_when_done", True)
        self.declare_parameter("wait_for_subscribers_s", 0.0)
        self.exit_when_done = bool(self.get_parameter("exit_when_done").value)
        self.done = threading.Event()
        path = self.get_parameter("bag").value
        if not path:
            raise ValueError("parameter 'bag' is empty: give a bag directory or .mcap file")
        topics = [t for t in self.get_parameter("topics").value if t]
        bag = read_bag(path)
        for warning in replay_check(bag, topics):
            self.get_logger().warning(warning)
        self.items = replay_schedule(
            bag,
            float(self.get_parameter("rate").value),
            float(self.get_parameter("start_offset_s").value),
            topics,
        )
        if not self.items:
            raise ValueError(
                f"{path}: nothing to replay: start_offset_s is past the end of the recording"
            )
        used = sorted({i.topic for i in self.items})
        self.pubs = {
            t: self.create_publisher(
                message_class(bag.topics[t]), t, offered_qos(bag.channel_metadata.get(t, {}))
            )
            for t in used
        }
        self.loop = bool(self.get_parameter("loop").value)
        self.sent = 0
        self.get_logger().info(
            f"replaying {len(self.items)} messages on {len(used)} topics from {path}"
        )
        self.thread = threading.Thread(target=self._run, name="replay", daemon=True)
        self.thread.start()

    def destroy_node(self) -> None:
        self.done.set()  # the replay thread stops at its next message
        super().destroy_node()

    def _run(self) -> None:
        deadline = time.monotonic() + float(self.get_parameter("wait_for_subscribers_s").value)
        while time.monotonic() < deadline and not self.done.is_set():
            if all(p.get_subscription_count() > 0 for p in self.pubs.values()):
                break
            time.sleep(0.02)
        span = self.items[-1].offset_s if self.items else 0.0
        start = time.monotonic()
        for k, item in loop_schedule(self.items, self.loop):
            if self.done.is_set():
                return
            delay = start + k * (span + 0.01) + item.offset_s - time.monotonic()
            if delay > 0 and self.done.wait(delay):
                return
            self.pubs[item.topic].publish(item.data)
            self.sent += 1
        self.get_logger().info(f"replay finished: {self.sent} messages")
        self.done.set()


def main(args: list[str] | None = None) -> None:
    """Replay a bag; an empty or unreadable bag ends it with ``replay_node: error:`` and
    status 2."""
    rc.spin_node(
        BagReplay,
        args,
        until=lambda node: node.exit_when_done and node.done.is_set(),
        run_errors=(ValueError, OSError),
    )


if __name__ == "__main__":
    main()

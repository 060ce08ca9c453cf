"""Republish a recorded bag's topics with their original timing (no rosbag2 needed).

Parameters: ``bag`` (directory or .mcap), ``rate`` (1.0 = recorded speed), ``loop``,
``start_offset_s``, ``topics`` (empty = all), ``exit_when_done``, ``wait_for_subscribers_s``
(wait up to this long for a subscriber on every topic before starting; 0 = start at once),
``actuator_topics``.

A replay never commands a rig by default: the actuator topics (set-points, the e-stop) are
left out, and said so. ``-p actuator_topics:=true`` replays them too, but only while no
tension controller is on the graph (a node publishing ``/tendons/motor_command``): one found
at the start refuses the replay, one that appears during it stops those topics. The
controller itself follows only its open session's set-points, so even ``ros2 bag play`` of
a bag cannot drive it.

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
from tendon_grasp_ros.nodes.params import REPLAY_NODE_PARAMS as PARAMS

#: Topics that command the rig: never replayed unless asked (``actuator_topics``).
ACTUATOR_TOPICS = ("/tendons/setpoint", rc.ESTOP_TOPIC)
#: A tension controller on the graph publishes this.
CONTROLLER_TOPIC = "/tendons/motor_command"
#: With ``actuator_topics``: how long (s) discovery is given before the graph is judged
#: (the longest DDS discovery on one host, as the experiment node waits; a controller
#: found later still stops those topics).
DISCOVERY_S = 4.0
#: How often (s) the graph is checked for a controller while actuator topics replay.
GRAPH_PERIOD_S = 0.5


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
        rc.declare(self, PARAMS)
        self.exit_when_done = bool(self.get_parameter("exit_when_done").value)
        self.actuators = bool(self.get_parameter("actuator_topics").value)
        self.done = threading.Event()
        path = self.get_parameter("bag").value
        if not path:
            raise ValueError("parameter 'bag' is empty: give a bag directory or .mcap file")
        asked = [t for t in self.get_parameter("topics").value if t]
        bag = read_bag(path)
        topics, left_out = replay_topics(bag.topics, asked, self.actuators)
        if left_out:
            self.get_logger().info(
                f"not replayed: {', '.join(left_out)} (they command a rig; -p"
                " actuator_topics:=true replays them where no tension controller is on the"
                " graph)"
            )
        if not topics:
            raise ValueError(
                f"{path}: nothing to replay: only actuator topics {left_out} were chosen;"
                " add -p actuator_topics:=true (no tension controller may be on the graph)"
            )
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
        self.actuators_live = [t for t in used if t in ACTUATOR_TOPICS]
        if self.actuators_live:
            time.sleep(DISCOVERY_S)  # the graph discovered before it is judged
            if self.controller_on_graph():
                raise ValueError(
                    f"replay refused: a tension controller is on the graph"
                    f" ({', '.join(self.controllers())}), and the replay would publish"
                    f" {', '.join(self.actuators_live)}; stop it, use another ROS_DOMAIN_ID,"
                    " or replay without actuator_topics"
                )
            self.create_timer(GRAPH_PERIOD_S, self._watch_graph)
        self.get_logger().info(
            f"replaying {len(self.items)} messages on {len(used)} topics from {path}"
        )
        self.thread = threading.Thread(target=self._run, name="replay", daemon=True)
        self.thread.start()

    def controllers(self) -> list[str]:
        """The nodes publishing the controller's command stream (a tension controller)."""
        me = self.get_fully_qualified_name()
        infos = self.get_publishers_info_by_topic(CONTROLLER_TOPIC)
        names = {f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos}
        return sorted(names - {me})  # (this replay republishes that stream too)

    def controller_on_graph(self) -> bool:
        return bool(self.controllers())

    def _watch_graph(self) -> None:
        """A controller appeared while actuator topics replay: those topics stop."""
        if self.actuators_live and self.controller_on_graph():
            self.get_logger().error(
                f"a tension controller appeared ({', '.join(self.controllers())}): no more"
                f" {', '.join(self.actuators_live)} is replayed"
            )
            self.actuators_live = []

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
            if item.topic in ACTUATOR_TOPICS and item.topic not in self.actuators_live:
                continue  # (a controller appeared: see _watch_graph)
            self.pubs[item.topic].publish(item.data)
            self.sent += 1
        self.get_logger().info(f"replay finished: {self.sent} messages")
        self.done.set()


def replay_topics(
    recorded: dict | list, asked: list[str], actuators: bool
) -> tuple[list[str], list[str]]:
    """The topics to replay (``asked``, or every recorded one) and the actuator topics left
    out of them (all of them unless ``actuators``)."""
    chosen = list(asked) if asked else sorted(recorded)
    left_out = [] if actuators else [t for t in chosen if t in ACTUATOR_TOPICS]
    return [t for t in chosen if t not in left_out], left_out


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

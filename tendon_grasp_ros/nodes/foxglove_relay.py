"""The live view's ROS side: a node that subscribes to the rig's topics and hands each
message's CDR bytes, as received, to a :class:`~tendon_grasp_ros.bag.foxglove_view.RosTopicServer`.

``tendon-grasp view --live`` runs it (:func:`serve_live`). Every second it looks at the
graph and subscribes to each topic that has a publisher (or to the topics asked for), with
``raw=True``: no message is deserialized here, the bytes go to the server with the wall time
they arrived at as their log time. A topic whose publishers are all transient local (the
predictions, the node states, the measured set) is subscribed latched, so its last message
arrives at once, and the server sends it again to a client that subscribes later; any
other topic best effort, which matches reliable and best-effort publishers alike and
never holds a publisher up. The node only listens: it publishes nothing and calls no
service, so a view cannot command the rig. It is a tool of the command line, not a node of
the rig (``nodes/interface.py`` lists the rig's).
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Sequence
from functools import partial

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from tendon_grasp_ros.bag.foxglove_view import RosTopicServer
from tendon_grasp_ros.nodes import ros_common as rc
from tendon_grasp_ros.nodes.replay_node import message_class

log = logging.getLogger(__name__)

#: How often (s) the graph is looked at for new topics.
DISCOVERY_PERIOD_S = 1.0
#: A latched topic's subscription: reliable and transient local, so that the last message
#: of each publisher arrives at once.
VIEW_LATCHED_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: Any other topic's: best effort, volatile; deep enough for a 100 Hz stream's bursts.
VIEW_STREAM_QOS = QoSProfile(
    reliability=ReliabilityPolicy.BEST_EFFORT,
    history=HistoryPolicy.KEEP_LAST,
    depth=50,
    durability=DurabilityPolicy.VOLATILE,
)


class TopicRelay(Node):
    """Subscribes to the graph's topics (``topics``: only those) and forwards their CDR."""

    def __init__(self, server: RosTopicServer, topics: Sequence[str] | None = None) -> None:
        super().__init__("foxglove_view")
        self.server = server
        self.wanted = set(topics) if topics else None
        self.subs: dict[str, object] = {}
        self.received: dict[str, int] = {}
        self.refused: set[str] = set()
        self.create_timer(DISCOVERY_PERIOD_S, self.discover)
        self.discover()

    def discover(self) -> None:
        """Subscribe to each new topic that has a publisher."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subs or topic in self.refused:
                continue
            if self.wanted is not None and topic not in self.wanted:
                continue
            if len(types) != 1:
                self._refuse(topic, f"{len(types)} types on it ({', '.join(types)})")
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # a latched topic seen through its subscribers: wait for its publisher
            latched = all(
                p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers
            )
            try:
                cls = message_class(types[0])
                self.server.add_topic(topic, types[0], latched=latched)
            except (ImportError, AttributeError, ValueError, LookupError) as err:
                self._refuse(topic, str(err))
                continue
            self.subs[topic] = self.create_subscription(
                cls,
                topic,
                partial(self._forward, topic),
                VIEW_LATCHED_QOS if latched else VIEW_STREAM_QOS,
                raw=True,
            )
            log.info("view: %s (%s%s)", topic, types[0], ", latched" if latched else "")

    def _refuse(self, topic: str, why: str) -> None:
        self.refused.add(topic)
        log.warning("view: %s not served: %s", topic, why)

    def _forward(self, topic: str, data: bytes) -> None:
        self.received[topic] = self.received.get(topic, 0) + 1
        self.server.log(topic, data, time.time_ns())


def serve_live(port: int, topics: Sequence[str] | None = None, announce=print) -> int:
    """Serve the live graph's topics on ``ws://127.0.0.1:port`` until Ctrl-C or SIGTERM.

    The network rule applies (discovery on this host only; ``ROS_DOMAIN_ID`` 42 unless
    set). ``announce(text)`` is told the server's address once it listens."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_DOMAIN_ID", "42")
    import rclpy
    from rclpy.executors import ExternalShutdownException

    server = RosTopicServer(port=port, name="tendon_grasp_ros live")
    node = executor = None
    try:
        rc.init_ros()
        node = TopicRelay(server, topics)
        executor = rc.make_executor()
        executor.add_node(node)
        announce(
            f"view: the live graph (ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}) on"
            f" {server.url}; Ctrl-C to stop"
        )
        rc.spin(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rc.release_executor(executor, [] if node is None else [node])
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        server.close()
    return 0

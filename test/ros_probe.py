"""An rclpy node of a test, in a context of its own, spun in a thread: to call the rig's
services, set its parameters and watch its topics as an operator's tools would; and a
service call from such a node."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def probe_node(name: str) -> Iterator:
    """The node ``name``, spinning until the block ends; then everything it made is gone."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node(name, context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        yield node
    finally:
        executor.shutdown(timeout_sec=2.0)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        thread.join(timeout=2.0)


def call(node, srv_type, name: str, request, timeout_s: float = 10.0):
    client = node.create_client(srv_type, name)
    try:
        deadline = time.monotonic() + timeout_s
        while not client.service_is_ready():
            assert time.monotonic() < deadline, f"no server of {name}"
            time.sleep(0.05)
        future = client.call_async(request)
        while not future.done():
            assert time.monotonic() < deadline, f"no answer from {name}"
            time.sleep(0.01)
        return future.result()
    finally:
        node.destroy_client(client)

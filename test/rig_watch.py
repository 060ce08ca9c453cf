"""A simulated rig as a process, and a node that watches it: the DDS tests of the rig's
nodes (``test_rig_nodes_dds``, ``test_sim_faults``, ``test_estop_burst``) share them."""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from waits import wait_for

READY_TIMEOUT_S = 30.0  # process start + first telemetry, on a loaded 2-core VM
CALL_TIMEOUT_S = 20.0  # discovery of a service and its answer
#: Longest wait of the watcher's executor between the actions given to its thread (s).
SPIN_SLICE_S = 0.02
STOP_TIMEOUT_S = 10.0
NAMES = [f"f{f}_t{t}" for f in (1, 2) for t in range(1, 7)]


class SimRigProcess:
    """``python -m tendon_grasp_ros.nodes.sim_rig`` with stdout read by a thread."""

    def __init__(self, *args: str) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and env["ROS_DOMAIN_ID"]
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "tendon_grasp_ros.nodes.sim_rig", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=env,
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.log: list[str] = []
        self.ready_line = ""
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.log.append(line)
            self.lines.put(line)

    def wait_ready(self) -> None:
        """Until the rig prints that it is ready (its deadline checked while it is silent)."""
        deadline = time.monotonic() + READY_TIMEOUT_S
        while time.monotonic() < deadline and self.proc.poll() is None:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                continue
            if line.startswith("sim_rig ready"):
                self.ready_line = line
                return
        raise AssertionError("sim_rig not ready:\n" + "".join(self.log[-30:]))

    def stop(self) -> int | None:
        """SIGINT, then SIGKILL after :data:`STOP_TIMEOUT_S`; the exit status."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(STOP_TIMEOUT_S)
        return self.proc.returncode


class RigWatcher:
    """A node ``name`` in its own context, spun in a thread: ``topics`` (topic, type)
    recorded with their arrival times, a set-point publisher, and service calls. (The
    domain guard of conftest.py learns test node names from ``RigWatcher("...")`` too.)"""

    def __init__(self, name: str, topics: list[tuple[str, type]]) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context)
        self.lock = threading.Lock()
        self.msgs: dict[str, list[tuple[float, object]]] = {}
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        for topic, kind in topics:
            self.msgs[topic] = []
            self.node.create_subscription(kind, topic, self._recorder(topic), qos)
        self.setpoint = self.node.create_publisher(JointState, "/tendons/setpoint", 10)
        self.clients: dict[str, object] = {}
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        # Entities are made and destroyed in the spinning thread, between its waits: rclpy's
        # executor is not safe against a node changing under it from another thread (a
        # publisher's event handlers leave the wait set it is built from). Were that thread
        # to end, every later service call would go unanswered: the calls' failures say
        # whether it has ended, and why.
        self._actions: deque[tuple[Callable[[], object], Future]] = deque()
        self._stop = threading.Event()
        self.spin_error: BaseException | None = None
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        try:
            while not self._stop.is_set() and self.context.ok():
                while self._actions:
                    action, done = self._actions.popleft()
                    try:
                        done.set_result(action())
                    except BaseException as err:  # given to the caller
                        done.set_exception(err)
                self.executor.spin_once(timeout_sec=SPIN_SLICE_S)
        except BaseException as err:
            if not self._stop.is_set():
                self.spin_error = err
                raise

    def in_spin_thread(self, action: Callable[[], object]) -> object:
        """Run ``action`` in the spinning thread between two of its waits; its result."""
        done: Future = Future()
        self._actions.append((action, done))
        return done.result(timeout=CALL_TIMEOUT_S)

    def _alive(self) -> str:
        if self.thread.is_alive():
            return ""
        return f"; the watcher's executor thread has ended ({self.spin_error!r})"

    def replace_setpoint(self, qos) -> object:
        """This node's set-point publisher replaced by one of ``qos``: the node keeps one
        set-point publisher (the controller refuses set-points while two publish, and it
        counts publishers, not nodes: a second node of the same name may be a second
        experiment)."""

        def replace() -> object:
            self.node.destroy_publisher(self.setpoint)
            return self.node.create_publisher(JointState, "/tendons/setpoint", qos)

        self.setpoint = self.in_spin_thread(replace)
        return self.setpoint

    def _recorder(self, topic: str) -> Callable[[object], None]:
        def record(msg: object) -> None:
            with self.lock:
                self.msgs[topic].append((time.monotonic(), msg))

        return record

    def arrivals(self, topic: str, t0: float) -> list[tuple[float, object]]:
        """(arrival time, message) of ``topic`` since ``t0`` (monotonic s)."""
        with self.lock:
            return [(t, m) for t, m in self.msgs[topic] if t >= t0]

    def since(self, topic: str, t0: float) -> list[object]:
        """The messages of ``topic`` that arrived since ``t0``."""
        return [m for _, m in self.arrivals(topic, t0)]

    def call(self, kind: type, name: str, request: object) -> object:
        if name not in self.clients:
            self.clients[name] = self.in_spin_thread(lambda: self.node.create_client(kind, name))
        client = self.clients[name]
        ready = client.wait_for_service(timeout_sec=CALL_TIMEOUT_S)
        assert ready, f"no service {name}{self._alive()}"
        future = client.call_async(request)
        assert wait_for(future.done, CALL_TIMEOUT_S), f"{name} did not answer{self._alive()}"
        return future.result()

    def close(self) -> None:
        self._stop.set()
        self.thread.join(timeout=2.0)
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

"""An emergency stop cannot be lost: a burst of service requests is answered in full, an
e-stop in it holds, and ``/emergency_stop`` trips the controller.

sim_rig runs as a separate process (as in ``test_rig_nodes_dds``); an operator node in this
process sends over DDS. Every wait has a wall-clock deadline, checked whether or not anything
arrives. Budget: well under 60 s.
"""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rig_watch import CALL_TIMEOUT_S as DISCOVERY_TIMEOUT_S
from rig_watch import NAMES, SimRigProcess
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty
from std_srvs.srv import SetBool, Trigger
from waits import wait_for

from tendon_grasp_ros.control import session_of
from tendon_grasp_ros.nodes import ros_common as rc

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS

BURST = 600
ANSWER_TIMEOUT_S = 30.0  # every request of a burst answered within this (wall)
TRIP_TIMEOUT_S = 2.0  # motors at zero after an e-stop, as seen over DDS
CONTROLLER = "/tension_controller"
SETPOINT_N = 5.0


class Operator:
    """Clients of the controller's services (KEEP_ALL, like the services), an e-stop
    publisher, a set-point publisher and a motor-command recorder, in a context of their own."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node("estop_operator", context=self.context)
        qos = dict(qos_profile=rc.SERVICE_QOS)
        self.clients = {
            "enable": self.node.create_client(SetBool, f"{CONTROLLER}/enable", **qos),
            "estop": self.node.create_client(Trigger, f"{CONTROLLER}/emergency_stop", **qos),
            "clear": self.node.create_client(Trigger, f"{CONTROLLER}/clear_fault", **qos),
        }
        self.estop = self.node.create_publisher(Empty, rc.ESTOP_TOPIC, rc.ESTOP_QOS)
        self.setpoint = self.node.create_publisher(JointState, "/tendons/setpoint", 10)
        self.lock = threading.Lock()
        self.commands: list[tuple[float, list[float]]] = []
        self.node.create_subscription(
            JointState,
            "/tendons/motor_command",
            self._on_command,
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
        )
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on_command(self, msg: JointState) -> None:
        with self.lock:
            self.commands.append((time.monotonic(), list(msg.effort)))

    def commands_since(self, t0: float) -> list[list[float]]:
        with self.lock:
            return [e for t, e in self.commands if t >= t0]

    def wait_ready(self) -> None:
        for name, client in self.clients.items():
            assert client.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT_S), f"no {name} service"
        assert wait_for(
            lambda: self.estop.get_subscription_count() > 0 and self.commands_since(0),
            DISCOVERY_TIMEOUT_S,
        ), "controller not on /emergency_stop or /tendons/motor_command"

    def send(self, kind: str, value: bool = True):
        """Send one request without waiting; returns its future."""
        req = SetBool.Request(data=value) if kind == "enable" else Trigger.Request()
        return self.clients[kind].call_async(req)

    def call(self, kind: str, value: bool = True):
        future = self.send(kind, value)
        assert wait_for(future.done, DISCOVERY_TIMEOUT_S), f"{kind} not answered"
        return future.result()

    def burst(self, kinds: list[tuple[str, bool]]) -> list[tuple[str, object]]:
        """Send every request at once; return (kind, response) once all are answered."""
        futures = [(kind, self.send(kind, value)) for kind, value in kinds]
        done = wait_for(lambda: all(f.done() for _, f in futures), ANSWER_TIMEOUT_S, 0.05)
        answered = sum(f.done() for _, f in futures)
        assert done, f"{answered} of {len(futures)} requests answered in {ANSWER_TIMEOUT_S} s"
        return [(kind, f.result()) for kind, f in futures]

    def drive(self) -> None:
        """Enable and pull every tendon to SETPOINT_N; wait until the motors are driven."""
        enabled = self.call("enable", True)
        assert enabled.success, enabled.message
        msg = JointState(name=NAMES, effort=[SETPOINT_N] * len(NAMES))
        msg.header.frame_id = session_of(enabled.message)  # the session the enable opened

        def driven() -> bool:
            self.setpoint.publish(msg)
            recent = self.commands_since(time.monotonic() - 0.1)
            return bool(recent) and all(c > 0.1 for c in recent[-1])

        assert wait_for(driven, 5.0, poll_s=0.02), "motors not driven after enable"

    def motors_zeroed_since(self, t0: float) -> bool:
        return wait_for(
            lambda: any(all(c == 0.0 for c in e) for e in self.commands_since(t0)),
            TRIP_TIMEOUT_S,
        )

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope="module")
def rig() -> Iterator[tuple[SimRigProcess, Operator]]:
    proc = SimRigProcess("--grasp", "grasp_1", "--real-time-factor", "1.0")
    op = None
    try:
        proc.wait_ready()
        op = Operator()
        op.wait_ready()
        yield proc, op
    finally:
        if op is not None:
            op.close()
        status = proc.stop()
    # after every burst of the module (in whatever order they ran), the rig still ends
    # cleanly: status 0, no traceback
    assert status == 0, "".join(proc.log[-20:])
    assert not any("Traceback" in line for line in proc.log), "".join(proc.log[-30:])


def latched_by_estop(message: str) -> bool:
    return "emergency stop" in message


#: How an enable refused for the set-point session of an enable before it begins.
SESSION_OPEN = "enable refused: a set-point session is open"


def stale_telemetry(message: str) -> bool:
    """A refusal or trip of the loop's stale-telemetry watchdog (tension_loop)."""
    return message.startswith("cannot enable: no fresh telemetry from") or bool(
        re.search(r"telemetry of .* older than [\d.]+ s", message)
    )


def test_a_burst_of_mixed_requests_is_answered_in_full(rig) -> None:
    """600 enable / disable / emergency_stop / clear_fault requests at once: every one is
    answered, and the e-stops take effect whatever order the services took them in."""
    _, op = rig
    cycle = [("enable", True), ("estop", True), ("enable", True), ("clear", True)]
    cycle += [("enable", False), ("clear", True)]
    kinds = [cycle[i % len(cycle)] for i in range(BURST)]
    answers = op.burst(kinds)
    by_kind = {k: [r for kind, r in answers if kind == k] for k in ("enable", "estop", "clear")}
    assert all(r.success for r in by_kind["estop"] + by_kind["clear"])
    enables = [r for (kind, value), (_, r) in zip(kinds, answers) if kind == "enable" and value]
    # An enable fails only on the latched e-stop, or on telemetry the burst let age past
    # the loop's limit (600 requests occupy the rig process; on a busy machine its
    # telemetry can be late: the watchdog refuses or trips, the loop's true answer), or on
    # the session an enable just before it opened (two enables taken in a row), never on
    # anything else.
    other = sorted(
        {
            r.message
            for r in enables
            if not (
                r.success
                or latched_by_estop(r.message)
                or stale_telemetry(r.message)
                or r.message.startswith(SESSION_OPEN)
            )
        }
    )
    assert not other, other
    # after the last e-stop taken, the latch shows: an enable refused, a clear_fault that
    # cleared it, or (neither came later) the fault still latched now
    refused = any(not r.success for r in enables)
    cleared = any(latched_by_estop(r.message) for r in by_kind["clear"])
    still = not op.call("enable", True).success
    assert refused or cleared or still
    assert op.call("clear").success and op.call("enable", False).success


def test_an_estop_in_a_burst_zeroes_the_motors_and_latches(rig) -> None:
    _, op = rig
    op.drive()
    kinds = [("estop", True) if i % 3 == 1 else ("enable", True) for i in range(BURST)]
    t0 = time.monotonic()
    answers = op.burst(kinds)
    assert all(r.success for kind, r in answers if kind == "estop")
    assert op.motors_zeroed_since(t0), "motor commands not all zero after the e-stop"
    t1 = time.monotonic()
    wait_for(lambda: len(op.commands_since(t1)) >= 5, TRIP_TIMEOUT_S)
    assert all(c == 0.0 for e in op.commands_since(t1) for c in e)  # and they stay there
    again = op.call("enable", True)
    assert not again.success and latched_by_estop(again.message)  # latched until cleared
    cleared = op.call("clear")
    assert cleared.success and latched_by_estop(cleared.message)
    assert op.call("enable", True).success
    assert op.call("enable", False).success


def test_a_message_on_the_estop_topic_trips_an_enabled_controller(rig) -> None:
    _, op = rig
    op.drive()
    t0 = time.monotonic()
    op.estop.publish(Empty())
    assert op.motors_zeroed_since(t0), "/emergency_stop did not zero the motors"
    again = op.call("enable", True)
    assert not again.success and latched_by_estop(again.message)
    assert op.call("clear").success
    assert op.call("enable", True).success and op.call("enable", False).success

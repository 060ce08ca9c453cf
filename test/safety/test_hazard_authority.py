"""Only an authorised source commands the motors: the set-point session over DDS.

A simulated rig as a process of this module (so the controller it enables is its own); the
test plays the trial and the sources that must not reach an enabled controller: a
``ros2 topic pub`` without the session (a plain JointState), a replay of a recorded bag,
a replay asked to republish the actuator topics, a session that lapsed or was released.
Every wait is a condition wait with a bound; the rig and every replay are stopped.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rig_watch import NAMES, RigWatcher, SimRigProcess
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
from waits import wait_for

from tendon_grasp_ros.bag.recorder import BagRecorder
from tendon_grasp_ros.bag.run_info import WRENCH_TOPIC
from tendon_grasp_ros.control import SESSION_TIMEOUT_S, session_of
from tendon_grasp_ros.experiment.synthetic import wrench_msg
from tendon_grasp_ros.nodes import ros_common as rc
from tendon_grasp_ros.nodes.replay_node import ACTUATOR_TOPICS, replay_topics

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS

PRETENSION_N = 1.0
REPLAYED_N = 11.0  # what the recorded set-points ask: far from the pretension
VICTIM = NAMES[0]
STATE = "/tension_controller/state"


class SessionProbe(RigWatcher):
    """The rig's tensions and the controller's latched state."""

    def __init__(self, name: str) -> None:
        super().__init__(name, [("/tendons/tension", JointState)])
        self.states: list[dict] = []
        qos = QoSProfile(
            depth=10,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        self.in_spin_thread(
            lambda: self.node.create_subscription(
                String, STATE, lambda m: self.states.append(json.loads(m.data)), qos
            )
        )

    def tension(self, since: float) -> list[float]:
        return [m.effort[NAMES.index(VICTIM)] for m in self.since("/tendons/tension", since)]

    def state(self) -> dict:
        return self.states[-1] if self.states else {}

    def enable(self) -> str:
        res = self.call(SetBool, "/tension_controller/enable", SetBool.Request(data=True))
        assert res.success, res.message
        token = session_of(res.message)
        assert token, res.message
        return token

    def message(self, value: float, session: str = "") -> JointState:
        msg = JointState(name=[VICTIM], effort=[value])
        msg.header.frame_id = session
        return msg


@pytest.fixture(scope="module")
def rig() -> Iterator[tuple[SimRigProcess, SessionProbe]]:
    proc = SimRigProcess("--real-time-factor", "1.0")
    w = None
    try:
        proc.wait_ready()
        w = SessionProbe("hazard_watcher")
        assert wait_for(lambda: w.tension(0) and w.states, 20.0), "no data over DDS"
        yield proc, w
    finally:
        if w is not None:
            w.close()
        proc.stop()


def held_at(w: SessionProbe, value: float, window_s: float, publish=None) -> bool:
    """The victim's tension stays within 10 % of ``value`` for ``window_s`` (after 0.3 s to
    get there), ``publish`` called every 20 ms meanwhile."""

    def settle() -> bool:
        if publish:
            publish()
        t = w.tension(time.monotonic() - 0.1)
        return bool(t) and abs(t[-1] - value) <= 0.1 * value

    if not wait_for(settle, 5.0, poll_s=0.02):
        return False
    t0 = time.monotonic()
    while time.monotonic() - t0 < window_s:
        if publish:
            publish()
        time.sleep(0.02)
    seen = w.tension(t0)
    return bool(seen) and all(abs(v - value) <= 0.1 * value for v in seen)


def test_set_points_without_the_session_are_refused(rig) -> None:
    """What ``ros2 topic pub /tendons/setpoint ...`` without the token does to an enabled
    controller: nothing (counted); with the token the tendon follows."""
    _, w = rig
    token = w.enable()
    try:
        stranger = w.message(5.0)
        assert held_at(w, PRETENSION_N, 0.5, lambda: w.setpoint.publish(stranger))
        assert wait_for(lambda: w.state().get("refused_setpoints", 0) > 5, 5.0), w.state()
        assert w.state()["session_open"] and w.state()["enabled"]
        own = w.message(5.0, token)
        assert held_at(w, 5.0, 0.3, lambda: w.setpoint.publish(own))
        # a second enable while the session is in use is refused: a running trial is kept
        w.setpoint.publish(own)
        again = w.call(SetBool, "/tension_controller/enable", SetBool.Request(data=True))
        assert not again.success and "session is open" in again.message
    finally:
        w.call(SetBool, "/tension_controller/enable", SetBool.Request(data=False))


def test_a_released_or_lapsed_session_holds_the_pretension_taut(rig) -> None:
    """After ~/release (a trial that ended done) or session_timeout_s without a set-point,
    the tendons hold the pretension, the motors still enabled, and the old token is
    refused."""
    _, w = rig
    try:
        for end in ("release", "lapse"):
            token = w.enable()
            own = w.message(4.0, token)
            assert held_at(w, 4.0, 0.2, lambda own=own: w.setpoint.publish(own))
            if end == "release":
                res = w.call(Trigger, "/tension_controller/release", Trigger.Request())
                assert res.success and token in res.message
            else:
                time.sleep(SESSION_TIMEOUT_S + 0.2)
            assert wait_for(lambda: w.state().get("session_open") is False, 5.0), w.state()
            assert w.state()["enabled"], "the tendons must stay taut"
            assert held_at(w, PRETENSION_N, 0.5, lambda own=own: w.setpoint.publish(own))
    finally:
        w.call(SetBool, "/tension_controller/enable", SetBool.Request(data=False))


def recorded_bag(path, session: str) -> None:
    """A bag as a trial records it: set-points of ``session`` at REPLAYED_N, and the wrench
    (something a replay may show), 3 s at 100 Hz."""
    with BagRecorder(path) as rec:
        rec.add_topic("/tendons/setpoint", "sensor_msgs/msg/JointState", "reliable")
        rec.add_topic(WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped", "reliable")
        t0 = 5 * 10**9
        for k in range(300):
            t = t0 + k * 10_000_000
            sp = rc.joint_state([VICTIM], [REPLAYED_N], t / 1e9, frame_id=session)
            rec.write("/tendons/setpoint", rc.serialize(sp), t)
            rec.write(WRENCH_TOPIC, wrench_msg(t, np.zeros(6)), t)


def replay(bag, *params: str) -> subprocess.Popen:
    args = [a for p in (f"bag:={bag}", *params) for a in ("-p", p)]
    return subprocess.Popen(
        [sys.executable, "-m", "tendon_grasp_ros.nodes.replay_node", "--ros-args", *args],
        env=os.environ.copy(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def finish(proc: subprocess.Popen, timeout_s: float = 30.0) -> tuple[int, str]:
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate(timeout=10.0)
    return proc.returncode, out


def test_a_replayed_trial_does_not_drive_the_enabled_rig(rig, tmp_path) -> None:
    """The trial is over, the controller enabled at the pretension (its session released);
    the trial's bag is replayed on the same domain: its set-points are not republished by
    default, and even republished (``ros2 bag play``) they carry an ended session's token.
    Asked to republish the actuator topics onto a graph with a controller, the replay
    refuses at once."""
    _, w = rig
    token = w.enable()
    own = w.message(PRETENSION_N, token)
    w.setpoint.publish(own)
    assert w.call(Trigger, "/tension_controller/release", Trigger.Request()).success
    bag = tmp_path / "trial"
    recorded_bag(bag, token)
    try:
        proc = replay(bag)
        t0 = time.monotonic()
        try:
            assert held_at(w, PRETENSION_N, 2.0)
        finally:
            status, out = finish(proc)
        assert status == 0, out
        assert "not replayed: /tendons/setpoint" in out, out
        assert max(w.tension(t0)) < 2 * PRETENSION_N
        # the same set-points published as ros2 bag play would: refused (an old session)
        stale = w.message(REPLAYED_N, token)
        assert held_at(w, PRETENSION_N, 0.5, lambda: w.setpoint.publish(stale))
        # asked for the actuator topics, with this controller on the graph: refused
        status, out = finish(replay(bag, "actuator_topics:=true"))
        assert status == 2, out
        assert "replay refused: a tension controller is on the graph" in out, out
        assert "/tension_controller" in out
    finally:
        w.call(SetBool, "/tension_controller/enable", SetBool.Request(data=False))


def test_actuator_topics_are_left_out_unless_asked() -> None:
    recorded = ["/jr3/wrench", "/tendons/setpoint", "/emergency_stop", "/tendons/tension"]
    chosen, left = replay_topics(recorded, [], actuators=False)
    assert set(left) == set(ACTUATOR_TOPICS) and not set(chosen) & set(ACTUATOR_TOPICS)
    assert set(chosen) == {"/jr3/wrench", "/tendons/tension"}
    assert replay_topics(recorded, [], actuators=True) == (sorted(recorded), [])
    # named by hand but not allowed: left out too, and said so
    assert replay_topics(recorded, ["/tendons/setpoint"], False) == ([], ["/tendons/setpoint"])

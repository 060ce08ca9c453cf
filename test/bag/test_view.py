"""`tendon-grasp view`: a recorded run served over the Foxglove WebSocket protocol (unit
tier: a small bag, and a client of the protocol that subscribes to every advertised channel
and decodes a message of each with the schema the server advertised), the playback
controls, the one line a missing foxglove-sdk gives, and the live rig's topics (rig tier:
a sim_rig, `view --live`, its tension stream decoded).

The SDK's server accepts the protocol under its current name, ``foxglove.sdk.v1`` (the
same protocol as ``foxglove.websocket.v1``, which it no longer accepts alone); the client
offers both, as the Foxglove app does.
"""

from __future__ import annotations

import json
import os
import queue
import re
import signal
import struct
import subprocess
import sys
import threading
import time
from contextlib import ExitStack
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from websockets.sync.client import connect

from tendon_grasp_ros.bag.cdr import encode_joint_state, encode_wrench_stamped
from tendon_grasp_ros.bag.recorder import BagRecorder

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
NAMES = [f"f{f}_t{t}" for f in (1, 2) for t in range(1, 7)]
MARKER = "/theory/grasp_1/force_set_marker"
START_NS = 1_700_000_000 * 10**9
#: The small bag: 100 Hz tension and wrench for this long (s), a phase marker a second.
SPAN_S = 2.0
WAIT_S = 30.0  # a process's start and a message's way, on a loaded two-core machine


def _store():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def marker_array() -> bytes:
    store = _store()
    T = store.types
    t = T["builtin_interfaces/msg/Time"](sec=START_NS // 10**9, nanosec=0)
    header = T["std_msgs/msg/Header"](stamp=t, frame_id="jr3_sensor")
    P, C = T["geometry_msgs/msg/Point"], T["std_msgs/msg/ColorRGBA"]
    no_bytes = np.zeros(0, dtype=np.uint8)
    Pose, Q = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Quaternion"]
    marker = T["visualization_msgs/msg/Marker"](
        header=header,
        ns="theory/grasp_1",
        id=0,
        type=11,
        action=0,
        pose=Pose(position=P(x=0.0, y=0.0, z=0.0), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0)),
        scale=T["geometry_msgs/msg/Vector3"](x=1.0, y=1.0, z=1.0),
        color=C(r=0.2, g=0.6, b=1.0, a=0.6),
        lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
        frame_locked=False,
        points=[P(x=0.01, y=0.0, z=0.0), P(x=0.0, y=0.01, z=0.0), P(x=0.0, y=0.0, z=0.01)],
        colors=[],
        texture_resource="",
        texture=T["sensor_msgs/msg/CompressedImage"](header=header, format="", data=no_bytes),
        uv_coordinates=[],
        text="",
        mesh_resource="",
        mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=no_bytes),
        mesh_use_embedded_materials=False,
    )
    msg = T["visualization_msgs/msg/MarkerArray"](markers=[marker])
    return bytes(store.serialize_cdr(msg, "visualization_msgs/msg/MarkerArray"))


def string_cdr(text: str) -> bytes:
    store = _store()
    return bytes(
        store.serialize_cdr(store.types["std_msgs/msg/String"](data=text), "std_msgs/msg/String")
    )


def small_bag(path: Path) -> Path:
    """A bag of a trial's shape: a latched prediction marker at the start, tensions and
    wrenches at 100 Hz, phase markers (JSON strings)."""
    rec = BagRecorder(path)
    rec.add_topic(MARKER, "visualization_msgs/msg/MarkerArray", "latched")
    rec.add_topic("/tendons/tension", "sensor_msgs/msg/JointState", "reliable")
    rec.add_topic("/jr3/wrench", "geometry_msgs/msg/WrenchStamped", "reliable")
    rec.add_topic("/experiment/phase", "std_msgs/msg/String", "reliable")
    rec.write(MARKER, marker_array(), START_NS)
    for k in range(int(SPAN_S * 100)):
        t = START_NS + k * 10_000_000
        sec, nsec = divmod(t, 10**9)
        effort = [1.0 + 0.01 * k + i for i in range(12)]
        rec.write("/tendons/tension", encode_joint_state(sec, nsec, "", NAMES, effort=effort), t)
        rec.write(
            "/jr3/wrench", encode_wrench_stamped(sec, nsec, "jr3_sensor", (k, 0, 0), (0, 0, 0)), t
        )
        if k % 100 == 0:
            marker = json.dumps({"step": k // 100, "phase": "hold", "pair": [0, 0]})
            rec.write("/experiment/phase", string_cdr(marker), t)
    rec.close()
    return path


class Client:
    """A Foxglove WebSocket protocol client: the server's info, its advertised channels,
    subscriptions, and the message data frames (opcode 1: subscription id u32, log time
    u64, the payload) by topic."""

    def __init__(self, url: str) -> None:
        self._stack = ExitStack()
        self.ws = self._stack.enter_context(
            connect(url, subprotocols=SUBPROTOCOLS, proxy=None, max_size=None, open_timeout=WAIT_S)
        )
        self.info: dict = {}
        self.channels: dict[int, dict] = {}
        self.subscribed: dict[int, int] = {}  # subscription id -> channel id
        self.received: dict[str, list[tuple[int, bytes]]] = {}

    def subscribe(self, topics=None) -> None:
        """Subscribe to the advertised channels not subscribed yet (``topics``: of those)."""
        taken = set(self.subscribed.values())
        new = [
            cid
            for cid, c in self.channels.items()
            if cid not in taken and (topics is None or c["topic"] in topics)
        ]
        subs = []
        for cid in new:
            sid = len(self.subscribed) + 1
            self.subscribed[sid] = cid
            subs.append({"id": sid, "channelId": cid})
        if subs:
            self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def run(self, done, timeout_s: float = WAIT_S, topics=None) -> None:
        """Read frames, subscribing to each advertised channel (``topics``: only those),
        until ``done(self)``; AssertionError after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while not done(self):
            assert time.monotonic() < deadline, (
                f"timed out: channels {sorted(c['topic'] for c in self.channels.values())},"
                f" received {sorted(self.received)}"
            )
            try:
                frame = self.ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "serverInfo":
                    self.info = msg
                elif msg["op"] == "advertise":
                    self.channels.update({c["id"]: c for c in msg["channels"]})
                    self.subscribe(topics)
            elif frame[0] == 1:
                sid, log_time = struct.unpack_from("<IQ", frame, 1)
                topic = self.channels[self.subscribed[sid]]["topic"]
                self.received.setdefault(topic, []).append((log_time, bytes(frame[13:])))

    def channel(self, topic: str) -> dict:
        return next(c for c in self.channels.values() if c["topic"] == topic)

    def close(self) -> None:
        self._stack.close()


def decode(channel: dict, payload: bytes):
    """The message, decoded with nothing but the channel's advertised ``ros2msg`` schema."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    assert channel["encoding"] == "cdr" and channel["schemaEncoding"] == "ros2msg", channel
    store = get_typestore(Stores.EMPTY)
    parts = re.split(r"^={80}\n", channel["schema"], flags=re.M)
    types = get_types_from_msg(parts[0], channel["schemaName"])
    for part in parts[1:]:
        head, _, text = part.partition("\n")
        pkg, name = head.removeprefix("MSG: ").strip().split("/")
        types.update(get_types_from_msg(text, f"{pkg}/msg/{name}"))
    store.register(types)
    return store.deserialize_cdr(payload, channel["schemaName"])


def start_view(*args: str) -> tuple[subprocess.Popen, str, queue.Queue]:
    """``tendon-grasp view ARGS --port 0``: the process, its server's URL and its output."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "tendon_grasp_ros.cli", "view", *args, "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()
    seen, deadline = [], time.monotonic() + WAIT_S
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            line = lines.get(timeout=0.1)
        except queue.Empty:
            continue
        seen.append(line)
        if m := re.search(r"ws://127\.0\.0\.1:\d+", line):
            return proc, m.group(0), lines
    proc.kill()
    raise AssertionError("view did not start:\n" + "".join(seen))


def stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)
    return proc.returncode


# ---------------------------------------------------------------------------------- unit


def test_a_run_is_served_and_each_channel_decodes(tmp_path) -> None:
    from tendon_grasp_ros.bag.reader import read_bag

    bag = read_bag(small_bag(tmp_path / "run"))
    proc, url, _ = start_view(str(tmp_path / "run"), "--exit-at-end")
    try:
        client = Client(url)
        client.run(lambda c: c.channels and set(c.received) == set(bag.topics))
        assert {"time", "playbackControl"} <= set(client.info["capabilities"])
        assert client.info["dataStartTime"] == {"sec": START_NS // 10**9, "nsec": 0}
        for topic, type_name in bag.topics.items():
            channel = client.channel(topic)
            assert channel["schemaName"] == type_name
            # the first message, as recorded: its bytes and its log time
            assert client.received[topic][0] == bag.messages[topic][0], topic
            assert type(decode(channel, client.received[topic][0][1])).__name__
        tension = decode(
            client.channel("/tendons/tension"), client.received["/tendons/tension"][0][1]
        )
        assert list(tension.name) == NAMES and tension.effort[11] == pytest.approx(12.0)
        marker = decode(client.channel(MARKER), client.received[MARKER][0][1])
        assert marker.markers[0].header.frame_id == "jr3_sensor"
        phase = decode(
            client.channel("/experiment/phase"), client.received["/experiment/phase"][0][1]
        )
        assert json.loads(phase.data)["phase"] == "hold"

        # a client subscribing later gets the latched marker at once, the others do not
        late = Client(url)
        late.run(lambda c: MARKER in c.received, timeout_s=5.0, topics={MARKER})
        assert late.received[MARKER][0][1] == bag.messages[MARKER][0][1]
        client.run(lambda c: len(c.received["/tendons/tension"]) > 20)
        late.close()
        client.close()
        assert proc.wait(WAIT_S) == 0  # --exit-at-end: once played
    finally:
        stop(proc)


def test_the_playback_controls_pause_seek_and_play(tmp_path) -> None:
    from foxglove.websocket import PlaybackCommand, PlaybackStatus

    from tendon_grasp_ros.bag.foxglove_view import BagPlayback, RosTopicServer, merged_messages
    from tendon_grasp_ros.bag.reader import read_bag

    bag = read_bag(small_bag(tmp_path / "run"))
    messages = merged_messages(bag, bag.topics)
    server = RosTopicServer(port=0, playback_range=(messages[0][0], messages[-1][0]))
    try:
        for topic, type_name in bag.topics.items():
            server.add_topic(topic, type_name, latched=topic == MARKER)
        player = BagPlayback(server, messages)

        def ask(command, seek=None, speed=1.0):
            request = SimpleNamespace(playback_command=command, playback_speed=speed,
                                      seek_time=seek, request_id="r")  # fmt: skip
            return server.on_playback_control_request(request)

        middle = START_NS + 10**9
        state = ask(PlaybackCommand.Pause, seek=middle, speed=2.0)
        assert state.status == PlaybackStatus.Paused and state.current_time == middle
        assert state.did_seek and state.request_id == "r" and state.playback_speed == 2.0
        assert messages[player._index - 1][0] < middle <= messages[player._index][0]
        assert server._last[MARKER] == bag.messages[MARKER][0][1]  # sent again at the seek
        assert player._step() == pytest.approx(0.05)  # paused: nothing is sent
        assert ask(PlaybackCommand.Play).status == PlaybackStatus.Playing
        time.sleep(0.05)
        index = player._index
        player._step()
        assert player._index > index  # at twice the pace, the messages due went
        ask(PlaybackCommand.Play, seek=messages[-1][0])
        player._step(), player._step()
        assert player._step() is None and player._status == PlaybackStatus.Ended
        assert ask(PlaybackCommand.Play).status == PlaybackStatus.Playing  # from the start
        assert player._position_ns == messages[0][0]
    finally:
        server.close()


def test_without_the_sdk_one_line_names_the_install(tmp_path) -> None:
    code = (
        "import sys; sys.modules['foxglove'] = None\n"
        "from tendon_grasp_ros.cli import main\n"
        f"sys.exit(main(['view', {str(tmp_path)!r}]))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=WAIT_S)  # fmt: skip
    assert out.returncode == 2, out
    assert out.stderr.count("\n") == 1 and "pip install -e .[view]" in out.stderr, out.stderr
    assert "Traceback" not in out.stderr + out.stdout


def test_view_wants_a_run_or_live(capsys) -> None:
    from tendon_grasp_ros.cli import main

    assert main(["view"]) == 2
    assert "give a run directory to serve, or --live" in capsys.readouterr().err


# ---------------------------------------------------------------------------------- rig


@pytest.mark.rig
def test_the_live_rig_is_served() -> None:
    """A simulated rig's tension stream and its controller's latched state, decoded."""
    from rig_watch import SimRigProcess

    rig = SimRigProcess("--real-time-factor", "1.0")
    view = None
    try:
        rig.wait_ready()
        view, url, _ = start_view("--live")
        client = Client(url)
        state = "/tension_controller/state"
        client.run(lambda c: {"/tendons/tension", state} <= set(c.received))
        channel = client.channel("/tendons/tension")
        assert channel["schemaName"] == "sensor_msgs/msg/JointState"
        tension = decode(channel, client.received["/tendons/tension"][-1][1])
        assert list(tension.name) == NAMES and len(tension.effort) == 12
        log_time = client.received["/tendons/tension"][-1][0]
        assert abs(log_time - time.time_ns()) < 10 * 10**9  # the wall time it came at
        assert json.loads(decode(client.channel(state), client.received[state][0][1]).data)
        client.close()
        assert stop(view) == 0
    finally:
        if view is not None:
            stop(view)
        rig.stop()

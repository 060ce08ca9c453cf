"""ROS 2 messages served to Foxglove or Lichtblick over the Foxglove WebSocket protocol.

:class:`RosTopicServer` is a WebSocket server of the Foxglove SDK (``foxglove-sdk``, the
``view`` extra) on ``127.0.0.1`` whose channels carry ROS 2 messages as they travel: CDR
bytes (message encoding ``cdr``) with the ``ros2msg`` schema rosbag2 writes into a bag
(:func:`~tendon_grasp_ros.bag.msg_definitions.message_definition`), so that a client decodes
them as it decodes a bag. Nothing is decoded or converted here. Latched topics (transient
local: the predictions, the node states, the measured set) are sent again to a client that
subscribes late, as a ROS subscriber would get them.

:class:`BagPlayback` plays a recorded bag into such a server at its recorded pace (or
``rate`` times it), once or in a loop, with the server's clock following the bag's log
time; the Foxglove app's play, pause, seek and speed controls act on it (the protocol's
playback control), a client without them (Lichtblick) just sees the bag play. The live
rig's topics reach a server through :mod:`tendon_grasp_ros.nodes.foxglove_relay`.

Only a viewer: a server never publishes to the ROS graph and advertises no client publish,
parameter or service capability.
"""

from __future__ import annotations

import bisect
import heapq
import math
import queue
import threading
import time
from collections.abc import Callable, Iterable
from typing import Any

from tendon_grasp_ros.bag.msg_definitions import message_definition, normalize_type_name
from tendon_grasp_ros.bag.qos import parse_qos_yaml
from tendon_grasp_ros.bag.reader import BagData
from tendon_grasp_ros.common.errors import TendonGraspError

#: Every server listens on this host only.
HOST = "127.0.0.1"
#: The Foxglove WebSocket protocol's usual port (Foxglove and Lichtblick offer it).
DEFAULT_PORT = 8765
#: What a missing SDK is told, in one line.
INSTALL_HINT = "pip install -e .[view]"
#: Wall time (s) between a first subscription and the start of a bag's playback: a client
#: subscribes to its channels one request after another.
SETTLE_S = 0.3
#: Longest sleep (s) of the playback loop: play, pause and seek act within this long.
TICK_S = 0.05
#: How often (Hz, at most) the server's clock is broadcast during a playback.
TIME_HZ = 30.0
MIN_RATE, MAX_RATE = 0.01, 100.0


class ViewUnavailable(TendonGraspError, RuntimeError):
    """foxglove-sdk is not installed (the ``view`` extra)."""


def load_sdk():
    """The ``foxglove`` module of foxglove-sdk; :class:`ViewUnavailable` (one line naming
    the install command) when it is missing."""
    try:
        import foxglove.websocket

        import foxglove
    except ImportError as err:
        raise ViewUnavailable(
            f"the Foxglove view needs foxglove-sdk ({err.name or 'foxglove'} is not installed):"
            f" {INSTALL_HINT}"
        ) from None
    return foxglove


def ros2msg_schema(type_name: str) -> bytes:
    """The ``ros2msg`` schema of ``type_name``: the installed ``.msg`` files as rosbag2
    writes them, else (a type of no installed package) rosbags' definition of it."""
    try:
        return message_definition(type_name).encode()
    except LookupError:
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS2_JAZZY)
        try:
            text, _ = store.generate_msgdef(normalize_type_name(type_name), ros_version=2)
        except KeyError:
            raise LookupError(f"no message definition of {type_name} is known") from None
        return text.encode()


def latched_topics(bag: BagData) -> set[str]:
    """The topics of ``bag`` whose recorded publisher offered transient-local durability."""
    out = set()
    for topic, meta in bag.channel_metadata.items():
        try:
            profiles = parse_qos_yaml(meta.get("offered_qos_profiles", ""))
        except ValueError:
            continue
        if profiles and all(p.durability == "transient_local" for p in profiles):
            out.add(topic)
    return out


class RosTopicServer:
    """A Foxglove WebSocket server of ROS 2 topics (CDR, ``ros2msg`` schemas).

    ``port`` 0 takes any free port (:attr:`port` says which). ``playback_range`` (log-time
    ns, first and last): a recorded bag's, which turns on the protocol's time and playback
    control capabilities (a :class:`BagPlayback` answers the requests). :meth:`log` sends a
    message; :meth:`close` stops the server.
    """

    def __init__(
        self,
        port: int = DEFAULT_PORT,
        name: str = "tendon_grasp_ros",
        playback_range: tuple[int, int] | None = None,
    ) -> None:
        fg = load_sdk()
        from foxglove.websocket import Capability

        self._fg = fg
        self._context = fg.Context()
        self._lock = threading.Lock()
        self._channels: dict[str, Any] = {}
        self._latched: set[str] = set()
        self._last: dict[str, bytes] = {}
        self._resend: queue.SimpleQueue[str | None] = queue.SimpleQueue()
        #: Set once a client has subscribed to a channel.
        self.subscribed = threading.Event()
        #: The log time a message sent again to a late subscriber carries (ns).
        self.now: Callable[[], int] = time.time_ns
        #: Answers the app's playback control requests (a :class:`BagPlayback`).
        self.playback: BagPlayback | None = None
        caps, extra = [], {}
        if playback_range is not None:
            caps = [Capability.Time, Capability.PlaybackControl]
            extra["playback_time_range"] = (int(playback_range[0]), int(playback_range[1]))
        self.server = fg.start_server(
            name=name,
            host=HOST,
            port=port,
            capabilities=caps,
            server_listener=self,
            context=self._context,
            **extra,
        )
        self.port = self.server.port
        self._resender = threading.Thread(target=self._resend_loop, name="resend", daemon=True)
        self._resender.start()

    @property
    def url(self) -> str:
        return f"ws://{HOST}:{self.port}"

    def add_topic(self, topic: str, type_name: str, latched: bool = False) -> None:
        """Advertise ``topic`` (``pkg/msg/Name``); ``latched``: sent again to late subscribers."""
        with self._lock:
            if topic in self._channels:
                return
            schema = self._fg.Schema(
                name=normalize_type_name(type_name),
                encoding="ros2msg",
                data=ros2msg_schema(type_name),
            )
            self._channels[topic] = self._fg.Channel(
                topic, schema=schema, message_encoding="cdr", context=self._context
            )
            if latched:
                self._latched.add(topic)

    @property
    def topics(self) -> list[str]:
        with self._lock:
            return list(self._channels)

    def log(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Send one CDR-encoded message of ``topic`` to its subscribers."""
        channel = self._channels[topic]
        if topic in self._latched:
            self._last[topic] = data
        channel.log(data, log_time=int(log_time_ns))

    def forget_latched(self) -> None:
        """Drop the kept latched messages (a playback seeking back before them)."""
        self._last.clear()

    def broadcast_time(self, t_ns: int) -> None:
        self.server.broadcast_time(int(t_ns))

    def close(self) -> None:
        self._resend.put(None)
        self.server.stop()
        with self._lock:
            for channel in self._channels.values():
                channel.close()

    # -- the SDK's ServerListener -------------------------------------------------------

    def on_subscribe(self, client, channel) -> None:
        self.subscribed.set()
        if channel.topic in self._latched:
            self._resend.put(channel.topic)

    def on_unsubscribe(self, client, channel) -> None:
        return None

    def on_playback_control_request(self, request):
        if self.playback is None:
            return None
        return self.playback.control(request)

    def _resend_loop(self) -> None:
        """Send the last latched message of a topic again once a client subscribes to it
        (the SDK registers a subscription before it calls :meth:`on_subscribe`)."""
        while (topic := self._resend.get()) is not None:
            data = self._last.get(topic)
            if data is not None:
                self._channels[topic].log(data, log_time=int(self.now()))


def merged_messages(bag: BagData, topics: Iterable[str]) -> list[tuple[int, str, bytes]]:
    """``(log_time_ns, topic, cdr)`` of every message of ``topics``, in log-time order."""
    streams = [[(t, topic, data) for t, data in bag.messages.get(topic, ())] for topic in topics]
    return list(heapq.merge(*streams, key=lambda m: m[0]))


class BagPlayback:
    """Plays ``messages`` (:func:`merged_messages`) into ``server`` at the recorded pace.

    :meth:`run` waits for a client's first subscription, then plays: once, or with
    ``loop`` from the start again after each end. The app's requests (:meth:`control`)
    pause, play, seek and set the speed; play at the end starts again from the start.
    """

    def __init__(
        self,
        server: RosTopicServer,
        messages: list[tuple[int, str, bytes]],
        *,
        rate: float = 1.0,
        loop: bool = False,
    ) -> None:
        if not messages:
            raise ValueError("the bag has no message to play")
        from foxglove.websocket import PlaybackState, PlaybackStatus

        self._State, self._Status = PlaybackState, PlaybackStatus
        self.server = server
        self.messages = messages
        self.times = [m[0] for m in messages]
        self.start_ns, self.end_ns = self.times[0], self.times[-1]
        self.loop = loop
        self.rate = _clamp_rate(rate)
        self._lock = threading.Lock()
        self._status = PlaybackStatus.Paused
        self._index = 0
        self._position_ns = self.start_ns
        self._anchor = (time.monotonic_ns(), self.start_ns)
        self._last_time_sent = 0
        self.plays = 0
        server.playback = self
        server.now = lambda: self._position_ns

    # -- what the app asks --------------------------------------------------------------

    def control(self, request):
        """Answer a playback control request: seek, speed, then play or pause."""
        from foxglove.websocket import PlaybackCommand

        with self._lock:
            did_seek = request.seek_time is not None
            if did_seek:
                self._seek(int(request.seek_time))
            self._set_rate(request.playback_speed)
            if request.playback_command == PlaybackCommand.Play:
                self._play()
            elif request.playback_command == PlaybackCommand.Pause:
                self._pause()
            return self._state(did_seek, request.request_id)

    def _state(self, did_seek: bool = False, request_id: str | None = None):
        return self._State(
            status=self._status,
            current_time=self._position_ns,
            playback_speed=self.rate,
            did_seek=did_seek,
            request_id=request_id,
        )

    def _broadcast(self, did_seek: bool = False) -> None:
        self.server.server.broadcast_playback_state(self._state(did_seek))

    def _play(self) -> None:
        if self._status == self._Status.Ended:
            self._seek(self.start_ns)
        self._anchor = (time.monotonic_ns(), self._position_ns)
        self._status = self._Status.Playing

    def _pause(self) -> None:
        if self._status == self._Status.Playing:
            self._position_ns = self._log_time_now()
            self._status = self._Status.Paused

    def _set_rate(self, rate: float) -> None:
        if self._status == self._Status.Playing:
            self._position_ns = self._log_time_now()
            self._anchor = (time.monotonic_ns(), self._position_ns)
        self.rate = _clamp_rate(rate)

    def _seek(self, t_ns: int) -> None:
        """Move to ``t_ns``: the latched topics' last messages before it are sent again
        (the panels of the app are cleared on a seek)."""
        t_ns = max(self.start_ns, min(int(t_ns), self.end_ns))
        self._index = bisect.bisect_left(self.times, t_ns)
        self._position_ns = t_ns
        self._anchor = (time.monotonic_ns(), t_ns)
        self._last_time_sent = 0
        if self._status == self._Status.Ended:
            self._status = self._Status.Paused
        self.server.forget_latched()
        latest: dict[str, bytes] = {}
        for _, topic, data in self.messages[: self._index]:
            if topic in self.server._latched:
                latest[topic] = data
        for topic, data in latest.items():
            self.server.log(topic, data, t_ns)

    def _log_time_now(self) -> int:
        wall0, log0 = self._anchor
        return log0 + int((time.monotonic_ns() - wall0) * self.rate)

    # -- the loop -----------------------------------------------------------------------

    def run(self, stop: threading.Event, exit_at_end: bool = False, linger_s: float = 1.0) -> None:
        """Wait for a subscriber, then play; until ``stop``, or with ``exit_at_end`` until
        the end of a single playback (and ``linger_s`` more, for the last messages to go)."""
        while not self.server.subscribed.wait(TICK_S):
            if stop.is_set():
                return
        if stop.wait(SETTLE_S):
            return
        with self._lock:
            self._play()
            self._broadcast()
        while not stop.is_set():
            with self._lock:
                wait = self._step()
            if wait is None:  # a single playback has ended
                if exit_at_end:
                    stop.wait(linger_s)
                    return
                wait = TICK_S
            if wait > 0:
                stop.wait(min(wait, TICK_S))

    def _step(self) -> float | None:
        """Send what is due; the wall time (s) until the next message is, 0 to go on at
        once, None while a single playback has ended."""
        if self._status == self._Status.Ended:
            return None
        if self._status != self._Status.Playing:
            return TICK_S
        if self._index >= len(self.messages):
            self.plays += 1
            if self.loop:
                self._seek(self.start_ns)
                self._broadcast(did_seek=True)
                return 0.0
            self._status = self._Status.Ended
            self._position_ns = self.end_ns
            self._broadcast()
            return None
        now = self._log_time_now()
        due = self.times[self._index]
        if due > now:
            return (due - now) / self.rate / 1e9
        while self._index < len(self.messages) and self.times[self._index] <= now:
            t, topic, data = self.messages[self._index]
            self._position_ns = t
            self.server.log(topic, data, t)
            self._index += 1
        if now - self._last_time_sent >= 1e9 / TIME_HZ:
            self.server.broadcast_time(self._position_ns)
            self._last_time_sent = now
        return 0.0


def _clamp_rate(rate: float) -> float:
    if rate is None or math.isnan(rate) or rate <= 0:
        return 1.0
    return min(max(float(rate), MIN_RATE), MAX_RATE)

"""Record serialized ROS 2 messages into a rosbag2-compatible MCAP bag, without a ROS graph.

A bag is a directory holding ``metadata.yaml`` and one ``<bag>_0.mcap`` file, as rosbag2's
MCAP storage writes it: profile ``ros2``, one ``ros2msg`` schema per type (its ``.msg`` text
with every dependency), channels with ``cdr`` encoding and ``offered_qos_profiles`` /
``topic_type_hash`` metadata, chunked messages with per-chunk message indexes, the summary
section and the ``rosbag2`` metadata record. Messages are stored exactly as given: pass the
bytes a raw subscription delivers.

Messages of log time 0 before any other: a recorder on simulated time reads 0 until its first
``/clock``, and a message it received meanwhile (a latched state or prediction, delivered at
once, a stream faster than the clock reached it) would put the rest of the recording its
clock's whole count (decades since the epoch) after it. They are held back until the first
message of another log time: when that is more than :data:`CLOCK_START_S` from 0 (a clock
that started, not one that counts from 0), they are written with its log time, ahead of it
(rosbag2 records none of them, ros2/rosbag2#1378; kept, a latched message received once is
not lost), and counted in the ``custom_data`` ``clock_start_restamped``; else as given.

The run configuration and the package version go into the file too: a metadata record
``tendon_grasp_ros`` (keys ``version``, ``config_yaml``, ``created_ns``, ...) and an attachment
``config.yaml``, both written when the bag opens.

Interruption: chunks are closed after ``chunk_size_bytes`` and, by a background thread, at
least every ``flush_period_s``; each is written and flushed to the OS whole, and
``metadata.yaml`` is rewritten with the counts so far. A process killed (even with SIGKILL)
leaves a file without summary that a streaming reader reads up to the last flushed chunk;
:func:`~.repair.repair_bag` completes it.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import yaml
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from tendon_grasp_ros import __version__
from tendon_grasp_ros.bag.metadata import BagInfo, TopicRecord
from tendon_grasp_ros.bag.msg_definitions import (
    message_definition,
    normalize_type_name,
    type_hash,
)
from tendon_grasp_ros.bag.qos import QosProfile, make_qos, qos_profiles_yaml

COMPRESSION = {"lz4": CompressionType.LZ4, "none": CompressionType.NONE}
#: Name of the MCAP metadata record (and attachment prefix) holding the run configuration.
RUN_RECORD = "tendon_grasp_ros"

QosSpec = str | dict | QosProfile | list[QosProfile] | None
#: A first log time other than 0 this far from 0 (s) is a clock that started (a recorder on
#: simulated time reads 0 before it), not one that counts from 0: the messages of log time
#: 0 before it are written at it. (The replay's ``MAX_GAP_S``: a longer gap is a jump.)
CLOCK_START_S = 600.0
#: At most this many messages of log time 0 are held back; beyond, they are written as given.
MAX_HELD = 100_000


def _qos_list(qos: QosSpec) -> list[QosProfile]:
    if isinstance(qos, list):
        return [make_qos(q) for q in qos]
    return [make_qos(qos)]


def _config_text(config: Any) -> str:
    if config is None:
        return ""
    if isinstance(config, str):
        return config
    return yaml.safe_dump(config, sort_keys=False)


class BagRecorder:
    """Thread-safe writer of one rosbag2 MCAP bag.

    Parameters
    ----------
    bag_dir : the bag directory; created, and must not exist yet or be empty.
    config : the run configuration (a mapping, or YAML text) stored inside the file.
    compression : chunk compression, ``"lz4"`` (default) or ``"none"``.
    chunk_size_bytes : a chunk is closed once its uncompressed size exceeds this.
    flush_period_s : the longest time a message stays in memory before it reaches the file.
    custom_data : string pairs for ``custom_data`` of the bag metadata.
    """

    def __init__(
        self,
        bag_dir: str | Path,
        config: Any = None,
        compression: str = "lz4",
        chunk_size_bytes: int = 1 << 20,
        flush_period_s: float = 1.0,
        custom_data: dict[str, str] | None = None,
    ) -> None:
        if compression not in COMPRESSION:
            raise ValueError(
                f"compression '{compression}' unknown; use one of {list(COMPRESSION)}"
            )
        if not flush_period_s > 0:
            raise ValueError(f"flush_period_s must be > 0 s, got {flush_period_s}")
        self.bag_dir = Path(bag_dir)
        if self.bag_dir.exists() and any(self.bag_dir.iterdir()):
            raise FileExistsError(f"{self.bag_dir} exists and is not empty; choose a new bag path")
        self.bag_dir.mkdir(parents=True, exist_ok=True)
        self.mcap_path = self.bag_dir / f"{self.bag_dir.name}_0.mcap"
        self._lock = threading.Lock()
        self._stream = self.mcap_path.open("wb")
        self._writer = Writer(
            self._stream, chunk_size=int(chunk_size_bytes), compression=COMPRESSION[compression]
        )
        self._writer.start(
            profile="ros2", library=f"tendon_grasp_ros {__version__}; {LIBRARY_IDENTIFIER}"
        )
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, TopicRecord]] = {}
        self._sequence: dict[int, int] = {}
        #: messages of log time 0 held back until another log time comes (None: no more)
        self._held: list[tuple[tuple[int, TopicRecord], bytes, int | None]] | None = []
        info = dict(custom_data or {}, tendon_grasp_ros_version=__version__)
        self.info = BagInfo(self.mcap_path.name, custom_data=info)
        self._closed = False
        self._dirty = False
        now_ns = time.time_ns()
        self._writer.add_metadata("rosbag2", {"serialized_metadata": self.info.serialized()})
        text = _config_text(config)
        self._writer.add_metadata(
            RUN_RECORD,
            {"version": __version__, "config_yaml": text, "created_ns": str(now_ns)},
        )
        if text:
            self._writer.add_attachment(
                now_ns, now_ns, "config.yaml", "application/yaml", text.encode()
            )
        self._writer.flush()
        self.info.write_yaml(self.bag_dir)
        self._stop = threading.Event()
        self._period_s = float(flush_period_s)
        self._flusher = threading.Thread(target=self._flush_loop, name="bag-flush", daemon=True)
        self._flusher.start()

    # ----------------------------------------------------------------------- writing

    def add_topic(self, name: str, type_name: str, qos: QosSpec = None) -> int:
        """Register a topic of message type ``type_name`` with its offered QoS; its channel id.

        ``qos`` is a :class:`~.qos.QosProfile`, a list of them (one per publisher), a preset
        name (``reliable``, ``sensor_data``, ``latched``) or a dict of profile fields.
        Registering the same topic again with the same type returns the same channel.
        """
        full = normalize_type_name(type_name)
        profiles = _qos_list(qos)
        with self._lock:
            self._check_open()
            if name in self._channels:
                cid, rec = self._channels[name]
                if rec.type != full:
                    raise ValueError(f"topic {name} is already recorded with type {rec.type}")
                return cid
            if full not in self._schemas:
                text = message_definition(full)
                self._schemas[full] = self._writer.register_schema(full, "ros2msg", text.encode())
            digest = type_hash(full)
            metadata = {"offered_qos_profiles": qos_profiles_yaml(profiles)}
            if digest:
                metadata["topic_type_hash"] = digest
            cid = self._writer.register_channel(name, "cdr", self._schemas[full], metadata)
            rec = TopicRecord(name, full, profiles, digest)
            self._channels[name] = (cid, rec)
            self._sequence[cid] = 0
            self.info.topics.append(rec)
            self._dirty = True
            return cid

    def write(
        self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None
    ) -> None:
        """Append one serialized (CDR) message of a registered topic (one of log time 0
        before any other is held back: see the module's notes)."""
        with self._lock:
            entry = self._channels.get(topic)
            if entry is None:
                self._check_open()
                raise KeyError(f"topic {topic} is not registered; call add_topic() first")
            if self._closed:
                self._check_open()
            held = self._held
            if held is not None:
                if log_time_ns == 0 and len(held) < MAX_HELD:
                    held.append((entry, data, publish_time_ns))
                    return
                self._release_held(log_time_ns)
            self._add(entry, data, log_time_ns, publish_time_ns)

    def _add(self, entry, data: bytes, log_time_ns: int, publish_time_ns: int | None) -> None:
        cid, rec = entry
        seq = self._sequence[cid] = self._sequence[cid] + 1
        self._writer.add_message(
            cid,
            log_time_ns,
            data,
            log_time_ns if publish_time_ns is None else publish_time_ns,
            seq,
        )
        rec.message_count += 1
        info = self.info
        if info.start_ns is None or log_time_ns < info.start_ns:
            info.start_ns = log_time_ns
        if info.end_ns is None or log_time_ns > info.end_ns:
            info.end_ns = log_time_ns
        self._dirty = True

    def _release_held(self, log_time_ns: int) -> None:
        """Write the messages held back: at ``log_time_ns`` if that is a clock that started
        (more than :data:`CLOCK_START_S` from 0), else as given; hold no more."""
        held, self._held = self._held or [], None
        started = log_time_ns > CLOCK_START_S * 1e9
        for entry, data, publish_time_ns in held:
            if started:
                self._add(entry, data, log_time_ns, None)
            else:
                self._add(entry, data, 0, publish_time_ns)
        if started and held:
            self.info.custom_data["clock_start_restamped"] = str(len(held))

    def add_metadata(self, name: str, values: dict[str, str]) -> None:
        """Store a named metadata record (string keys and values) in the file."""
        bad = [k for k, v in values.items() if not isinstance(k, str) or not isinstance(v, str)]
        if bad:
            raise ValueError(f"metadata '{name}': keys and values must be strings ({bad})")
        with self._lock:
            self._check_open()
            self._writer.add_metadata(name, dict(values))
            self._dirty = True

    def flush(self) -> None:
        """Close the chunk in progress, push everything to the OS, update ``metadata.yaml``."""
        with self._lock:
            if not self._closed and self._dirty:
                self._writer.flush()
                self._dirty = False
                self.info.write_yaml(self.bag_dir)

    def _flush_loop(self) -> None:
        while not self._stop.wait(self._period_s):
            self.flush()

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has run (nothing more is written)."""
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"bag {self.bag_dir} is closed; open a new BagRecorder")

    # ----------------------------------------------------------------------- closing

    @property
    def message_count(self) -> int:
        return self.info.message_count

    def close(self) -> None:
        """Finish the file (summary, final ``rosbag2`` record) and rewrite ``metadata.yaml``."""
        self._stop.set()
        if self._flusher.is_alive() and threading.current_thread() is not self._flusher:
            self._flusher.join()
        with self._lock:
            if self._closed:
                return
            self._release_held(0)  # (no other log time came: as given)
            self._writer.add_metadata("rosbag2", {"serialized_metadata": self.info.serialized()})
            self._writer.finish()
            self._stream.close()
            self._closed = True
            self.info.write_yaml(self.bag_dir)

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

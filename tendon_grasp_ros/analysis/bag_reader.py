"""Read a recorded bag (rosbag2 MCAP) with no ROS graph: the `mcap` library and rosbags' CDR.

One pass over the records, so a bag whose writer was killed (no summary, a cut final
chunk) still yields every message up to the cut; :attr:`BagData.truncated` says so.
"""

from __future__ import annotations

import io
import struct
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Metadata, Schema


@dataclass
class BagData:
    """Everything in one bag: topics, raw messages by topic, metadata records."""

    path: Path
    topics: dict[str, str] = field(default_factory=dict)
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=lambda: defaultdict(list))
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    channel_metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    truncated: bool = False

    counts: dict[str, int] = field(default_factory=dict)

    def count(self, topic: str) -> int:
        """Messages recorded on ``topic`` (also for topics read without their messages)."""
        return self.counts.get(topic, len(self.messages.get(topic, ())))

    def decode(self, topic: str) -> list[tuple[int, Any]]:
        """``(log_time_ns, message)`` of every message on ``topic``, decoded from CDR."""
        if topic not in self.topics:
            raise KeyError(f"{self.path}: no topic {topic} (the bag has {sorted(self.topics)})")
        store = _typestore()
        type_name = self.topics[topic]
        return [(t, store.deserialize_cdr(data, type_name)) for t, data in self.messages[topic]]


_STORE = None


def _typestore():
    global _STORE
    if _STORE is None:
        from rosbags.typesys import Stores, get_typestore

        _STORE = get_typestore(Stores.ROS2_JAZZY)
    return _STORE


def mcap_file(path: str | Path) -> Path:
    """The `.mcap` file of a bag directory, or the path itself if it is one."""
    path = Path(path)
    if path.is_dir():
        files = sorted(path.glob("*.mcap"))
        if not files:
            raise FileNotFoundError(f"{path}: no .mcap file in the bag directory")
        return files[0]
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such bag (give a bag directory or an .mcap file)")
    return path


def _decompress(chunk: Chunk) -> bytes:
    if chunk.compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(chunk.data)
    if chunk.compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(chunk.data, chunk.uncompressed_size)
    if chunk.compression == "":
        return chunk.data
    raise ValueError(f"chunk compression '{chunk.compression}' is not supported")


class _Scan:
    """Collects the records of one bag; messages of unwanted topics are only counted."""

    def __init__(self, bag: BagData, topics: set[str] | None) -> None:
        self.bag, self.topics = bag, topics
        self.schemas: dict[int, str] = {}
        self.channels: dict[int, tuple[str, list | None]] = {}
        self.counts: dict[int, int] = defaultdict(int)

    def record(self, record) -> None:
        bag = self.bag
        if isinstance(record, Message):
            self.message(record.channel_id, record.log_time, record.data)
        elif isinstance(record, Channel):
            self.channel(record)
        elif isinstance(record, Schema):
            self.schemas[record.id] = record.name
        elif isinstance(record, Metadata):
            bag.metadata[record.name] = dict(record.metadata)

    def channel(self, record: Channel) -> None:
        bag = self.bag
        keep = self.topics is None or record.topic in self.topics
        self.channels[record.id] = (record.topic, bag.messages[record.topic] if keep else None)
        bag.topics[record.topic] = self.schemas.get(record.schema_id, "")
        bag.channel_metadata[record.topic] = dict(record.metadata)

    def message(self, channel_id: int, log_time: int, data: bytes) -> None:
        self.counts[channel_id] += 1
        entry = self.channels.get(channel_id)
        if entry is not None and entry[1] is not None:
            entry[1].append((log_time, data))

    def chunk(self, chunk: Chunk) -> None:
        """The records of a chunk, scanned with struct (fast) rather than parsed one by one."""
        data = _decompress(chunk)
        pos, end = 0, len(data)
        unpack = struct.unpack_from
        while pos + 9 <= end:
            opcode, length = unpack("<BQ", data, pos)
            body = pos + 9
            if body + length > end:
                raise EOFError("chunk record cut short")
            if opcode == Opcode.MESSAGE:
                channel_id, log_time = unpack("<H4xQ", data, body)
                entry = self.channels.get(channel_id)
                self.counts[channel_id] += 1
                if entry is not None and entry[1] is not None:
                    entry[1].append((log_time, data[body + 22 : body + length]))
            elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                stream = ReadDataStream(io.BytesIO(data[body : body + length]))
                rec = (Schema if opcode == Opcode.SCHEMA else Channel).read(stream)
                self.record(rec)
            pos = body + length


MAGIC = b"\x89MCAP0\r\n"


def _records(stream) -> tuple[int, int, bytes]:
    """(opcode, length, body) of every top-level record; raises EOFError where cut short."""
    if stream.read(8) != MAGIC:
        raise ValueError("not an MCAP file (bad magic)")
    head = struct.Struct("<BQ")
    while True:
        raw = stream.read(9)
        if len(raw) < 9:
            raise EOFError("file ends inside a record header")
        opcode, length = head.unpack(raw)
        body = stream.read(length)
        if len(body) < length:
            raise EOFError("file ends inside a record")
        yield opcode, body
        if opcode == Opcode.FOOTER:
            return


def _chunk(body: bytes) -> Chunk:
    start, end, size, crc, n = struct.unpack_from("<QQQII", body, 0)
    compression = body[32 : 32 + n].decode()
    (length,) = struct.unpack_from("<Q", body, 32 + n)
    data = body[40 + n : 40 + n + length]
    return Chunk(
        compression=compression,
        data=data,
        message_end_time=end,
        message_start_time=start,
        uncompressed_crc=crc,
        uncompressed_size=size,
    )


def read_bag(path: str | Path, topics: list[str] | None = None) -> BagData:
    """Read a bag's topics, metadata records and messages (of ``topics``, default all).

    Messages of other topics are counted (:meth:`BagData.count`) but not kept. Index and
    summary records are skipped: one pass reads a complete bag and a cut one alike.
    """
    file = mcap_file(path)
    bag = BagData(Path(path))
    scan = _Scan(bag, None if topics is None else set(topics))
    readers = {
        Opcode.SCHEMA: Schema,
        Opcode.CHANNEL: Channel,
        Opcode.METADATA: Metadata,
        Opcode.MESSAGE: Message,
    }
    seen_footer = False
    with file.open("rb") as stream:
        try:
            for opcode, body in _records(stream):
                if opcode == Opcode.CHUNK:
                    scan.chunk(_chunk(body))
                elif opcode in readers:
                    scan.record(readers[opcode].read(ReadDataStream(io.BytesIO(body))))
                elif opcode == Opcode.FOOTER:
                    seen_footer = True
        except (McapError, EOFError, ValueError, OSError, struct.error, RuntimeError):
            # A record cut by the end of the file, or a chunk that does not decompress.
            bag.truncated = True
    bag.truncated = bag.truncated or not seen_footer
    bag.counts = {topic: scan.counts.get(cid, 0) for cid, (topic, _) in scan.channels.items()}
    for msgs in bag.messages.values():
        msgs.sort(key=lambda m: m[0])
    return bag

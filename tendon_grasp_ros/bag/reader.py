"""Read a recorded bag (rosbag2 MCAP) with no ROS graph: a struct scanner and rosbags' CDR.

A bag is one ``.mcap`` file or a directory of them (rosbag2 splits), read as one bag in
split order: the order of ``relative_file_paths`` in ``metadata.yaml``, else by name
(``bag_2`` before ``bag_10``). Each file is read front to back, record by record, so that:

- a file whose writer was killed (no footer, a cut final chunk) yields every message up to
  the cut, and :attr:`BagData.truncated` says so;
- a chunk whose CRC does not match, or that does not decompress or parse, is *corrupt*: it
  is skipped, listed in :attr:`BagData.corrupt_chunks`, and the reading goes on with the
  next record (the record framing around a damaged body still holds);
- a broken framing (an invalid opcode, a record running past the end of a complete file)
  ends the reading of the file there, or, when the file's summary is intact, resumes at the
  next chunk of its chunk index; what was left unread is listed as corrupt too.

:attr:`BagData.damage` says all of it in sentences a report can quote. :class:`McapScanner`
is the reader; :func:`read_bag` and :mod:`tendon_grasp_ros.bag.bag_repair` both use it.
"""

from __future__ import annotations

import io
import os
import re
import struct
import zlib
from bisect import bisect_right
from collections import defaultdict
from dataclasses import dataclass, field
from operator import itemgetter
from pathlib import Path
from typing import Any

import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, ChunkIndex, Header, Metadata, Schema

from tendon_grasp_ros.common.errors import TendonGraspError

MAGIC = b"\x89MCAP0\r\n"
#: Footer record (opcode, length, summary start, summary offset start, CRC) and closing magic.
_TAIL = 9 + 20 + 8
_HEAD = struct.Struct("<BQ")
#: A record header followed by a message's channel id, sequence and log time.
_HEAD_MSG = struct.Struct("<BQHxxxxQ")
_MSG = struct.Struct("<HIQQ")
_CHUNK_HEAD = struct.Struct("<QQQII")
_RECORD_NAMES = {op.value: op.name.lower().replace("_", " ") for op in Opcode}
#: What decoding a damaged record body raises.
_PARSE_ERRORS = (struct.error, ValueError, McapError, EOFError, IndexError)


class _Damaged(TendonGraspError, ValueError):
    """The body of a record is damaged (its framing holds)."""


@dataclass(frozen=True)
class CorruptChunk:
    """A damaged part of a bag file that was skipped.

    Attributes
    ----------
    file : the ``.mcap`` file.
    offset : byte offset of the chunk record in the file (of the damage, for other kinds).
    message_start_time_ns, message_end_time_ns : log-time range of the chunk's messages as
        its record or the chunk index gives it; None if unknown.
    message_count : messages in the chunk per its message index records; None if unknown.
    reason : what is wrong.
    kind : ``"chunk"`` (fails its CRC, does not decompress or parse, or was left unread by a
        broken framing), ``"record"`` (a record outside the chunks that does not decode,
        or a damaged footer or summary), ``"framing"`` (the record framing breaks at
        ``offset``: the bytes after it were skipped) or ``"file"`` (not MCAP at all).
    """

    file: Path
    offset: int
    message_start_time_ns: int | None
    message_end_time_ns: int | None
    message_count: int | None
    reason: str
    kind: str = "chunk"

    def statement(self) -> str:
        """One sentence for a report: where, how many messages, what is wrong."""
        name = self.file.name
        if self.kind == "file":
            return f"{name}: {self.reason}"
        if self.kind == "framing":
            return f"{name}: the record framing breaks at byte {self.offset:,}: {self.reason}"
        if self.kind == "record":
            return f"{name}: record at byte {self.offset:,}: {self.reason}"
        count = (
            "message count unknown"
            if self.message_count is None
            else f"{self.message_count} message{'s' * (self.message_count != 1)}"
        )
        times = (
            f", log time {self.message_start_time_ns}..{self.message_end_time_ns} ns"
            if self.message_start_time_ns is not None
            else ""
        )
        return f"{name}: chunk at byte {self.offset:,} ({count}{times}) skipped: {self.reason}"


@dataclass
class BagData:
    """Everything in one bag: topics, raw messages by topic, metadata records, damage.

    ``truncated`` is a file that ends early (its writer stopped: no footer);
    ``corrupt_chunks`` the damaged parts that were skipped; ``damage`` the sentences that
    say both (and any other defect found), empty for an intact bag.
    """

    path: Path
    topics: dict[str, str] = field(default_factory=dict)
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=lambda: defaultdict(list))
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    channel_metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    truncated: bool = False

    counts: dict[str, int] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)
    corrupt_chunks: list[CorruptChunk] = field(default_factory=list)
    damage: list[str] = field(default_factory=list)

    @property
    def damaged(self) -> bool:
        """True if anything at all is wrong with the bag (see :attr:`damage`)."""
        return bool(self.damage or self.truncated or self.corrupt_chunks)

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


# ----------------------------------------------------------------------------- bag files


def _split_order(path: Path) -> list:
    """Sort key of rosbag2 split names: ``bag_2.mcap`` before ``bag_10.mcap``."""
    return [int(s) if s.isdigit() else s for s in re.split(r"(\d+)", path.name)]


def _listed_files(bag_dir: Path) -> tuple[list[str] | None, list[str]]:
    """``relative_file_paths`` of ``metadata.yaml`` (None without one) and what is wrong."""
    meta = bag_dir / "metadata.yaml"
    if not meta.exists():
        return None, []
    try:
        names = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"][
            "relative_file_paths"
        ]
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise TypeError("relative_file_paths is not a list of names")
    except (OSError, UnicodeDecodeError, yaml.YAMLError, TypeError, KeyError) as err:
        why = f"{type(err).__name__}: {err}"
        return None, [
            f"{meta.name} is unreadable ({why}): the .mcap files were read in name order"
        ]
    return names, []


def _bag_files(path: str | Path) -> tuple[list[Path], list[str]]:
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such bag (give a bag directory or an .mcap file)")
    if not path.is_dir():
        return [path], []
    present = {p.name: p for p in path.glob("*.mcap") if p.is_file()}
    listed, notes = _listed_files(path)
    if listed is None:
        if not present:
            raise FileNotFoundError(f"{path}: no .mcap file in the bag directory")
        return sorted(present.values(), key=_split_order), notes
    files, missing = [], []
    for rel in listed:
        candidates = [path / rel, path / Path(rel).name]  # older rosbag2: "<bag>/<file>"
        found = next((c for c in candidates if c.is_file()), None)
        if found is None:
            missing.append(rel)
        elif found.suffix != ".mcap":
            raise ValueError(
                f"{path}: metadata.yaml lists {rel}, which is not an .mcap file; this reader "
                "reads rosbag2's MCAP storage only (convert the bag with `ros2 bag convert`)"
            )
        else:
            files.append(found)
    if missing:
        raise ValueError(
            f"{path}: metadata.yaml lists {missing}, which are not in the directory; put them "
            "back, or remove them from relative_file_paths in metadata.yaml"
        )
    extra = sorted(set(present) - {f.name for f in files}, key=lambda n: _split_order(Path(n)))
    if extra:
        raise ValueError(
            f"{path}: the directory holds {extra}, which metadata.yaml does not list (it lists "
            f"{listed}); move them out of the bag directory, or add them to "
            "relative_file_paths in metadata.yaml in split order, or delete metadata.yaml to "
            "read every .mcap file in name order"
        )
    if not files:
        raise FileNotFoundError(f"{path}: no .mcap file in the bag directory")
    return files, notes


def bag_files(path: str | Path) -> list[Path]:
    """The ``.mcap`` files of a bag in split order (a file path gives itself).

    Raises
    ------
    FileNotFoundError : no such path, or a directory without ``.mcap`` files.
    ValueError : ``metadata.yaml`` lists files that are missing, or the directory holds
        ``.mcap`` files it does not list.
    """
    return _bag_files(path)[0]


def mcap_file(path: str | Path) -> Path:
    """The one `.mcap` file of a bag; a bag split over several files is refused."""
    files = bag_files(path)
    if len(files) > 1:
        raise ValueError(
            f"{path}: the bag is split over {len(files)} files {[f.name for f in files]}; "
            "read it with read_bag() or take the list from bag_files()"
        )
    return files[0]


# ----------------------------------------------------------------------------- the reader


#: The largest chunk (its records, decompressed) a bag may hold: a writer's chunks are a
#: few MB (rosbag2's default 4 MiB). A header that says more, or compressed data that
#: expands past it (a decompression bomb, a damaged stream), is refused before the memory
#: is spent.
MAX_CHUNK_BYTES = 256 * 2**20


def _decompress(compression: str, data: bytes, limit: int = MAX_CHUNK_BYTES) -> bytes:
    """``data`` decompressed, never more than ``limit`` bytes of output (beyond: damaged)."""
    if compression == "lz4":
        import lz4.frame

        out = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=limit + 1)
    elif compression == "zstd":
        import io

        import zstandard

        # A stream read of at most limit + 1 bytes: no buffer sized by a header field.
        with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data)) as reader:
            out = reader.read(limit + 1)
    elif compression == "":
        out = data
    else:
        raise _Damaged(f"its compression '{compression}' is unknown (lz4, zstd or none)")
    if len(out) > limit:
        raise _Damaged(
            f"it decompresses to more than {limit:,} bytes (the largest chunk read; a"
            " damaged or hostile stream)"
        )
    return out


def _decode(cls, body: bytes):
    return cls.read(ReadDataStream(io.BytesIO(body)))


class McapScanner:
    """One MCAP file read front to back, its chunks checked; damage recorded, never raised.

    After :meth:`scan`: ``header``, ``complete`` (footer and closing magic in place),
    ``truncated`` (the file ends early), ``corrupt`` (:class:`CorruptChunk` of every skipped
    part) and ``damage`` (sentences). Subclasses take the records through the ``on_*``
    hooks; the summary's schemas and channels are given first when the summary is intact,
    so messages after a corrupt chunk that defined their channel are still known.

    A chunk's records go to :meth:`chunk_records` only after its CRC (CRC32 of the
    decompressed records, 0 = not set) matched; if they do not parse after all,
    :meth:`abort_chunk` undoes what :meth:`begin_chunk` saw start.
    """

    def __init__(self, file: str | Path) -> None:
        self.file = Path(file)
        self.header: Header | None = None
        self.complete = False
        self.truncated = False
        self.corrupt: list[CorruptChunk] = []
        self.damage: list[str] = []
        self.size = 0
        self._f: Any = None
        self._end = 0  # where the data may end: the footer of a complete file, else EOF
        self._index: dict[int, ChunkIndex] = {}  # intact chunk index, by chunk offset
        self._starts: list[int] = []
        self._seen_chunks: set[int] = set()
        self._tried: set[int] = set()  # where a framing broke
        self._pending: dict | None = None  # a corrupt chunk awaiting its message indexes

    # ----------------------------------------------------------------- hooks
    def on_header(self, header: Header) -> None:
        """The file's header record."""

    def on_schema(self, schema: Schema) -> None:
        """A schema record (also those of the summary)."""

    def on_channel(self, channel: Channel) -> None:
        """A channel record (also those of the summary)."""

    def on_message(
        self, channel_id: int, sequence: int, log_time_ns: int, publish_time_ns: int, data: bytes
    ) -> None:
        """One message."""

    def on_metadata(self, record: Metadata) -> None:
        """A metadata record."""

    def on_attachment(self, record: Attachment) -> None:
        """An attachment whose CRC matched (or is not set)."""

    def begin_chunk(self) -> Any:
        """A checked chunk is about to be parsed; returns what :meth:`abort_chunk` needs."""
        return None

    def abort_chunk(self, state: Any) -> None:
        """Undo what the records of a chunk that failed to parse gave since ``state``."""

    def chunk_records(self, data: bytes) -> None:
        """The decompressed records of one chunk; raise ``ValueError`` if they do not parse."""
        pos, end = 0, len(data)
        while pos < end:
            if pos + 9 > end:
                raise _Damaged("a record header is cut by the end of the chunk")
            opcode, length = _HEAD.unpack_from(data, pos)
            body, nxt = pos + 9, pos + 9 + length
            if nxt > end:
                raise _Damaged(f"a record at byte {pos:,} of the chunk runs past its end")
            if opcode == Opcode.MESSAGE:
                if length < 22:
                    raise _Damaged(f"a message record of {length} bytes is too short")
                cid, seq, log, pub = _MSG.unpack_from(data, body)
                self.on_message(cid, seq, log, pub, data[body + 22 : nxt])
            elif opcode == Opcode.SCHEMA:
                self.on_schema(_decode(Schema, data[body:nxt]))
            elif opcode == Opcode.CHANNEL:
                self.on_channel(_decode(Channel, data[body:nxt]))
            pos = nxt

    # ----------------------------------------------------------------- reading
    def scan(self) -> McapScanner:
        """Read the whole file; returns ``self``."""
        try:
            with self.file.open("rb") as f:
                self._f = f
                self.size = os.fstat(f.fileno()).st_size
                self._scan(f)
                self._flush_pending()
                self._unread_chunks()
        except OSError as err:
            self._flush_pending()
            self._damaged("file", 0, f"cannot be read ({err})")
        finally:
            self._f = None
        return self

    def _scan(self, f) -> None:
        head = f.read(8)
        if head != MAGIC:
            if not head:
                self._truncate("is empty (0 bytes): its writer stopped before writing anything")
            elif MAGIC.startswith(head):
                self._truncate(f"ends after {len(head)} bytes, inside the MCAP magic")
            else:
                why = "not an MCAP file (it does not start with the MCAP magic bytes)"
                self._damaged("file", 0, f"{why}; nothing in it was read")
            return
        self._read_summary(f)
        f.seek(8)
        pos = prev = 8
        end_data = self._end
        while True:
            if pos == end_data and self.complete:
                return  # at the footer
            if pos + 9 > self.size:
                self._flush_pending()
                if pos == self.size:
                    self._truncate(
                        f"ends at byte {self.size:,} after a complete record, with no footer "
                        "(its writer stopped early); every record up to there was read"
                    )
                else:
                    self._truncate(
                        f"ends at byte {self.size:,} inside a record header at byte {pos:,}, "
                        "with no footer (its writer stopped early); read up to that record"
                    )
                return
            raw = f.read(9)
            if len(raw) < 9:  # the file shrank while it was read
                self._truncate(f"ends inside a record header at byte {pos:,} (the file shrank)")
                return
            opcode, length = _HEAD.unpack(raw)
            end = pos + 9 + length
            problem = None
            if opcode == 0 or 0x10 <= opcode < 0x80:
                problem = f"invalid opcode 0x{opcode:02x}"
            elif end > end_data:
                name = _RECORD_NAMES.get(opcode, f"private (0x{opcode:02x})")
                if self.complete:
                    problem = (
                        f"a {name} record of {length:,} bytes runs past the footer at byte "
                        f"{end_data:,}"
                    )
                else:
                    problem = self._cut_record(f, pos, opcode, length, name)
                    if problem is None:
                        return
            if problem is not None:
                self._flush_pending()
                target = self._resync(pos, prev)
                rest = (
                    f"bytes {pos:,} to {target:,} were skipped; reading resumed at the next "
                    "chunk of the chunk index"
                    if target is not None
                    else f"the remaining {self.size - pos:,} bytes were not read"
                )
                self._damaged("framing", pos, f"{problem}; {rest}")
                if target is None:
                    return
                f.seek(target)
                pos = prev = target
                continue
            body = f.read(length)
            if len(body) < length:  # the file shrank while it was read
                self._truncate(f"ends inside a record at byte {pos:,} (the file shrank)")
                return
            if opcode == Opcode.DATA_END:
                self._flush_pending()
                if not self.complete:
                    self._truncate(
                        f"ends at byte {self.size:,} in its summary section, with no footer "
                        "(its writer stopped while closing it); every message was read"
                    )
                return
            if opcode == Opcode.FOOTER:
                self._flush_pending()
                why = (
                    "a footer without the closing magic after it (the end of the file is damaged)"
                )
                self._damaged("record", pos, why)
                return
            self._record(pos, opcode, body)
            prev, pos = pos, end

    def _cut_record(self, f, pos: int, opcode: int, length: int, name: str) -> str | None:
        """A record of a file without footer runs past the end: a cut, or a damaged length."""
        avail = self.size - pos - 9
        if opcode == Opcode.CHUNK and avail >= 40:
            head = f.read(min(avail, 4096))
            start, end, _, _, n = _CHUNK_HEAD.unpack_from(head, 0)
            if n > 255:
                return f"the chunk record there has a {n:,}-byte compression name: it is damaged"
            if 40 + n <= len(head):
                (records,) = struct.unpack_from("<Q", head, 32 + n)
                if 40 + n + records != length:
                    return (
                        f"the chunk record there says {length:,} bytes, its fields add up to "
                        f"{40 + n + records:,}: its length is damaged"
                    )
            self._flush_pending()
            self._truncate(
                f"ends at byte {self.size:,} inside the chunk at byte {pos:,} (log time "
                f"{start}..{end} ns), with no footer (its writer stopped early); its messages "
                "are lost, everything before it was read"
            )
            return None
        self._flush_pending()
        self._truncate(
            f"ends at byte {self.size:,} inside a {name} record at byte {pos:,}, with no footer "
            "(its writer stopped early); read up to that record"
        )
        return None

    def _resync(self, pos: int, prev: int) -> int | None:
        """The next chunk of the intact chunk index after a framing break at ``pos``."""
        self._tried.add(pos)
        k = bisect_right(self._starts, prev)
        while k < len(self._starts):
            s = self._starts[k]
            if s not in self._seen_chunks and s not in self._tried:
                return s
            k += 1
        return None

    def _record(self, pos: int, opcode: int, body: bytes) -> None:
        if opcode == Opcode.MESSAGE_INDEX:
            if self._pending is not None and len(body) >= 6:
                (n,) = struct.unpack_from("<I", body, 2)
                self._pending["count"] = (self._pending["count"] or 0) + n // 16
            return
        self._flush_pending()
        if opcode == Opcode.CHUNK:
            self._chunk(pos, body)
            return
        try:
            if opcode == Opcode.MESSAGE:
                if len(body) < 22:
                    raise _Damaged(f"a message record of {len(body)} bytes is too short")
                cid, seq, log, pub = _MSG.unpack_from(body, 0)
                self.on_message(cid, seq, log, pub, body[22:])
            elif opcode == Opcode.SCHEMA:
                self.on_schema(_decode(Schema, body))
            elif opcode == Opcode.CHANNEL:
                self.on_channel(_decode(Channel, body))
            elif opcode == Opcode.METADATA:
                self.on_metadata(_decode(Metadata, body))
            elif opcode == Opcode.ATTACHMENT:
                record = _decode(Attachment, body)
                (crc,) = struct.unpack_from("<I", body, len(body) - 4)
                if crc and zlib.crc32(memoryview(body)[:-4]) != crc:
                    raise _Damaged(f"attachment '{record.name}' fails its CRC")
                self.on_attachment(record)
            elif opcode == Opcode.HEADER:
                self.header = _decode(Header, body)
                self.on_header(self.header)
        except _PARSE_ERRORS as err:
            name = _RECORD_NAMES.get(opcode, "?")
            self._damaged("record", pos, f"a {name} record that does not decode ({err})")

    def _chunk(self, pos: int, body: bytes) -> None:
        self._seen_chunks.add(pos)
        start = end = None
        try:
            if len(body) < 40:
                raise _Damaged(f"the chunk record is {len(body)} bytes, too short for a chunk")
            start, end, size, crc, n = _CHUNK_HEAD.unpack_from(body, 0)
            if 40 + n > len(body):
                raise _Damaged(f"its compression name ({n:,} bytes) runs past the record")
            try:
                compression = body[32 : 32 + n].decode()
            except UnicodeDecodeError:
                raise _Damaged("its compression name is not text") from None
            (records,) = struct.unpack_from("<Q", body, 32 + n)
            if 40 + n + records > len(body):
                raise _Damaged(
                    f"its records ({records:,} bytes) run past the chunk record ({len(body):,})"
                )
            raw = body[40 + n : 40 + n + records]
            if size > MAX_CHUNK_BYTES:
                raise _Damaged(
                    f"its header says {size:,} bytes of records, more than the largest chunk"
                    f" read ({MAX_CHUNK_BYTES:,})"
                )
            try:
                data = _decompress(compression, raw)
            except _Damaged:
                raise
            except Exception as err:  # lz4 and zstd raise their own types
                raise _Damaged(f"it does not decompress ({compression}: {err})") from None
            if crc:
                actual = zlib.crc32(data)
                if actual != crc:
                    raise _Damaged(
                        f"CRC mismatch (stored 0x{crc:08x}, its data gives 0x{actual:08x})"
                    )
            elif len(data) != size:
                raise _Damaged(
                    f"its records are {len(data):,} bytes, its header says {size:,} (no CRC)"
                )
            state = self.begin_chunk()
            try:
                self.chunk_records(data)
            except _PARSE_ERRORS as err:
                self.abort_chunk(state)
                raise _Damaged(f"its records do not parse ({err})") from None
        except _Damaged as err:
            self._pending = {
                "offset": pos,
                "start": start,
                "end": end,
                "count": None,
                "reason": str(err),
            }

    def _flush_pending(self) -> None:
        p, self._pending = self._pending, None
        if p is None:
            return
        index = self._index.get(p["offset"])
        if index is not None:
            p["start"], p["end"] = index.message_start_time, index.message_end_time
            if p["count"] is None:
                p["count"] = self._index_count(index)
        self._damaged("chunk", p["offset"], p["reason"], p["start"], p["end"], p["count"])

    def _unread_chunks(self) -> None:
        """Chunks of the intact chunk index that a broken framing left unread."""
        for offset in self._starts:
            if offset not in self._seen_chunks:
                index = self._index[offset]
                self._damaged(
                    "chunk",
                    offset,
                    "not read: it lies in a stretch skipped for a broken framing",
                    index.message_start_time,
                    index.message_end_time,
                    self._index_count(index),
                )

    def _index_count(self, index: ChunkIndex) -> int | None:
        """Messages of a chunk per its message index records (read at their offsets)."""
        if not index.message_index_offsets:
            return None
        f, here, total = self._f, self._f.tell(), 0
        try:
            for offset in index.message_index_offsets.values():
                f.seek(offset)
                raw = f.read(15)
                if len(raw) < 15 or raw[0] != Opcode.MESSAGE_INDEX:
                    return None
                total += struct.unpack_from("<I", raw, 11)[0] // 16
        finally:
            f.seek(here)
        return total

    def _read_summary(self, f) -> None:
        """Footer and summary of a complete file: ``complete``, chunk index, channels."""
        if self.size < 8 + _TAIL:
            self._end = self.size
            return
        f.seek(self.size - _TAIL)
        tail = f.read(_TAIL)
        if tail[-8:] != MAGIC:
            self._end = self.size
            return
        self.complete = True
        self._end = footer = self.size - _TAIL
        opcode, length, start, _, crc = struct.unpack_from("<BQQQI", tail, 0)
        if opcode != Opcode.FOOTER or length != 20:
            self._damaged("record", footer, "the footer is damaged")
            return
        if start == 0:
            return  # no summary section
        if not 8 <= start <= footer:
            why = f"the footer's summary start {start:,} is outside the file"
            self._damaged("record", footer, f"{why}; the summary was not used")
            return
        f.seek(start)
        data = f.read(footer - start)
        if crc and zlib.crc32(tail[:25], zlib.crc32(data)) != crc:
            self._damaged("record", start, "the summary section fails its CRC; it was not used")
            return
        schemas, channels, index = [], [], {}
        pos = 0
        try:
            while pos < len(data):
                opcode, length = _HEAD.unpack_from(data, pos)
                body = data[pos + 9 : pos + 9 + length]
                if len(body) < length:
                    raise _Damaged("a summary record runs past the footer")
                if opcode == Opcode.SCHEMA:
                    schemas.append(_decode(Schema, body))
                elif opcode == Opcode.CHANNEL:
                    channels.append(_decode(Channel, body))
                elif opcode == Opcode.CHUNK_INDEX:
                    ci = _decode(ChunkIndex, body)
                    if not 8 <= ci.chunk_start_offset < start:
                        raise _Damaged(f"a chunk index points at byte {ci.chunk_start_offset:,}")
                    index[ci.chunk_start_offset] = ci
                pos += 9 + length
        except _PARSE_ERRORS as err:
            why = f"the summary section does not parse ({err})"
            self._damaged("record", start, f"{why}; it was not used")
            return
        for s in schemas:
            self.on_schema(s)
        for c in channels:
            self.on_channel(c)
        self._index, self._starts = index, sorted(index)

    def _truncate(self, what: str) -> None:
        self.truncated = True
        self.damage.append(f"{self.file.name}: truncated: the file {what}")

    def _damaged(
        self,
        kind: str,
        offset: int,
        reason: str,
        start_ns: int | None = None,
        end_ns: int | None = None,
        count: int | None = None,
    ) -> None:
        c = CorruptChunk(self.file, offset, start_ns, end_ns, count, reason, kind)
        self.corrupt.append(c)
        self.damage.append(c.statement())


class _Scan(McapScanner):
    """One file of a bag into :class:`BagData`; messages of unwanted topics are only counted."""

    def __init__(self, file: Path, bag: BagData, topics: set[str] | None) -> None:
        super().__init__(file)
        self.bag, self.topics = bag, topics
        self.schemas: dict[int, str] = {}
        self.channels: dict[int, str] = {}
        self.sinks: dict[int, list | None] = {}
        self.counts: dict[int, int] = defaultdict(int)

    def on_schema(self, schema: Schema) -> None:
        self.schemas[schema.id] = schema.name

    def on_channel(self, channel: Channel) -> None:
        bag = self.bag
        keep = self.topics is None or channel.topic in self.topics
        self.channels[channel.id] = channel.topic
        self.sinks[channel.id] = bag.messages[channel.topic] if keep else None
        type_name = self.schemas.get(channel.schema_id, "")
        if type_name or channel.topic not in bag.topics:
            bag.topics[channel.topic] = type_name
        bag.channel_metadata[channel.topic] = dict(channel.metadata)

    def on_message(self, channel_id, sequence, log_time_ns, publish_time_ns, data) -> None:
        self.counts[channel_id] += 1
        sink = self.sinks.get(channel_id)
        if sink is not None:
            sink.append((log_time_ns, data))

    def on_metadata(self, record: Metadata) -> None:
        self.bag.metadata[record.name] = dict(record.metadata)

    def begin_chunk(self):
        sinks = {id(s): s for s in self.sinks.values() if s is not None}
        return dict(self.counts), [(s, len(s)) for s in sinks.values()]

    def abort_chunk(self, state) -> None:
        counts, marks = state
        self.counts.clear()
        self.counts.update(counts)
        for sink, n in marks:
            del sink[n:]

    def chunk_records(self, data: bytes) -> None:
        """The records of a chunk, scanned with struct (fast) rather than parsed one by one."""
        pos, end = 0, len(data)
        stop = end - _HEAD_MSG.size
        head_msg, head = _HEAD_MSG.unpack_from, _HEAD.unpack_from
        counts, sink_of = self.counts, self.sinks.get
        while pos <= stop:  # a message header fits: one unpack for both
            opcode, length, cid, log_time = head_msg(data, pos)
            nxt = pos + 9 + length
            if nxt > end:
                raise _Damaged(f"a record at byte {pos:,} of the chunk runs past its end")
            if opcode == 5:  # Opcode.MESSAGE
                if length < 22:
                    raise _Damaged(f"a message record of {length} bytes is too short")
                counts[cid] += 1
                sink = sink_of(cid)
                if sink is not None:
                    sink.append((log_time, data[pos + 31 : nxt]))
            elif opcode == Opcode.SCHEMA:
                self.on_schema(_decode(Schema, data[pos + 9 : nxt]))
            elif opcode == Opcode.CHANNEL:
                self.on_channel(_decode(Channel, data[pos + 9 : nxt]))
            pos = nxt
        while pos < end:  # records too short to hold a message
            if pos + 9 > end:
                raise _Damaged("a record header is cut by the end of the chunk")
            opcode, length = head(data, pos)
            nxt = pos + 9 + length
            if nxt > end:
                raise _Damaged(f"a record at byte {pos:,} of the chunk runs past its end")
            if opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
                raise _Damaged(f"a {_RECORD_NAMES[opcode]} record of {length} bytes is too short")
            pos = nxt


def read_bag(path: str | Path, topics: list[str] | None = None) -> BagData:
    """Read a bag's topics, metadata records and messages (of ``topics``, default all).

    Messages of other topics are counted (:meth:`BagData.count`) but not kept. The files of
    a split bag are read in split order and their messages merged by log time. Index and
    summary records are used only to find a way past damage: one pass reads a complete
    bag, a cut one and a damaged one alike, and :attr:`BagData.damage` says what is missing.

    Raises
    ------
    FileNotFoundError : no such bag, or no ``.mcap`` file in it.
    ValueError : the bag directory and its ``metadata.yaml`` disagree on the files.
    """
    files, notes = _bag_files(path)
    bag = BagData(Path(path), files=files, damage=list(notes))
    keep = None if topics is None else set(topics)
    counts: dict[str, int] = defaultdict(int)
    for file in files:
        scan = _Scan(file, bag, keep).scan()
        bag.truncated = bag.truncated or scan.truncated
        bag.corrupt_chunks.extend(scan.corrupt)
        bag.damage.extend(scan.damage)
        orphans = {cid: n for cid, n in scan.counts.items() if cid not in scan.channels}
        for cid, n in scan.counts.items():
            if cid in scan.channels:
                counts[scan.channels[cid]] += n
        if orphans:
            bag.damage.append(
                f"{file.name}: {sum(orphans.values())} messages on channel id(s) "
                f"{sorted(orphans)} whose channel record is lost (in a damaged part): their "
                "topic is unknown, they were not read"
            )
    bag.counts = {topic: counts.get(topic, 0) for topic in bag.topics}
    by_time = itemgetter(0)
    for msgs in bag.messages.values():
        msgs.sort(key=by_time)
    return bag

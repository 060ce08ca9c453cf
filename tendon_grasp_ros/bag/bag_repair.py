"""Read and repair bags whose recording was interrupted (Ctrl-C, SIGKILL, power loss) or damaged.

An interrupted MCAP file has no summary or footer, and may end inside a record; a damaged
one has chunks whose data no longer matches their CRC. :func:`scan_mcap` reads either with
the package's one MCAP reader (:class:`~tendon_grasp_ros.bag.reader.McapScanner`,
the reader of the analysis too): every record up to a cut, every chunk that passes its
checks, and a list of what was skipped. :func:`repair_bag` writes what is readable into a
new complete file (chunks, indexes, summary, final ``rosbag2`` record, and a record of what
was skipped), keeps the original bytes as they are, and rewrites ``metadata.yaml`` with the
real counts, so rosbag2, rosbags and Foxglove read the bag like any other.
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from tendon_grasp_ros.bag.metadata import BagInfo, TopicRecord
from tendon_grasp_ros.bag.qos import parse_qos_yaml
from tendon_grasp_ros.bag.reader import CorruptChunk, McapScanner, bag_files

#: Name of the metadata record a repaired file carries: what the repair skipped, from where.
REPAIR_RECORD = "tendon_grasp_ros_repair"


@dataclass
class McapScan:
    """The readable records of an MCAP file in file order, and what was wrong with it.

    ``complete``: the file has its footer and closing magic. ``truncated``: it ends early.
    ``corrupt_chunks`` and ``damage``: what was skipped, as for
    :class:`~tendon_grasp_ros.bag.reader.BagData`.
    """

    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    complete: bool = False
    truncated: bool = False
    corrupt_chunks: list[CorruptChunk] = field(default_factory=list)
    damage: list[str] = field(default_factory=list)

    @property
    def intact(self) -> bool:
        """Complete and nothing skipped: the file needs no rewrite."""
        return self.complete and not self.truncated and not self.corrupt_chunks

    @property
    def error(self) -> str:
        """What was wrong, in one line (empty for an intact file)."""
        return "; ".join(self.damage)


class _Salvage(McapScanner):
    """Every readable record of one file into a :class:`McapScan`."""

    def __init__(self, file: Path) -> None:
        super().__init__(file)
        self.out = McapScan()

    def on_header(self, header: Header) -> None:
        self.out.header = header

    def on_schema(self, schema: Schema) -> None:
        self.out.schemas.setdefault(schema.id, schema)

    def on_channel(self, channel: Channel) -> None:
        self.out.channels.setdefault(channel.id, channel)

    def on_message(self, channel_id, sequence, log_time_ns, publish_time_ns, data) -> None:
        self.out.messages.append(
            Message(
                channel_id=channel_id,
                sequence=sequence,
                log_time=log_time_ns,
                publish_time=publish_time_ns,
                data=data,
            )
        )

    def on_metadata(self, record: Metadata) -> None:
        self.out.metadata.append(record)

    def on_attachment(self, record: Attachment) -> None:
        self.out.attachments.append(record)

    def begin_chunk(self):
        return len(self.out.messages), set(self.out.schemas), set(self.out.channels)

    def abort_chunk(self, state) -> None:
        n, schemas, channels = state
        del self.out.messages[n:]
        for sid in set(self.out.schemas) - schemas:
            del self.out.schemas[sid]
        for cid in set(self.out.channels) - channels:
            del self.out.channels[cid]


def scan_mcap(path: str | Path) -> McapScan:
    """Every readable record of ``path`` in file order; a cut or damage is reported, not raised.

    A file that is empty, not MCAP or unreadable gives a scan with ``header`` None and
    nothing in it.
    """
    s = _Salvage(Path(path)).scan()
    out = s.out
    out.complete, out.truncated = s.complete, s.truncated
    out.corrupt_chunks, out.damage = s.corrupt, s.damage
    return out


def _rosbag2_custom_data(scan: McapScan) -> dict[str, str]:
    custom: dict[str, str] = {}
    for record in scan.metadata:
        if record.name == "rosbag2":
            try:
                stored = yaml.safe_load(record.metadata.get("serialized_metadata", "")) or {}
            except yaml.YAMLError:
                continue
            if isinstance(stored, dict) and isinstance(stored.get("custom_data"), dict):
                custom = stored["custom_data"]
    return {str(k): str(v) for k, v in custom.items()}


def _bag_info(scan: McapScan, file_name: str) -> BagInfo:
    info = BagInfo(file_name, custom_data=_rosbag2_custom_data(scan))
    by_channel: dict[int, TopicRecord] = {}
    for cid, ch in sorted(scan.channels.items()):
        schema = scan.schemas.get(ch.schema_id)
        rec = TopicRecord(
            ch.topic,
            schema.name if schema else "",
            parse_qos_yaml(ch.metadata.get("offered_qos_profiles", "")),
            ch.metadata.get("topic_type_hash", ""),
        )
        by_channel[cid] = rec
        info.topics.append(rec)
    for m in scan.messages:
        rec = by_channel.get(m.channel_id)
        if rec is None:
            continue  # its channel record is lost: not written
        rec.message_count += 1
        if info.start_ns is None or m.log_time < info.start_ns:
            info.start_ns = m.log_time
        if info.end_ns is None or m.log_time > info.end_ns:
            info.end_ns = m.log_time
    return info


@dataclass(frozen=True)
class FileRepair:
    """What :func:`repair_bag` did with one ``.mcap`` file of a bag.

    Attributes
    ----------
    source : the file as found.
    path : the file of the repaired bag (of a source with nothing readable: the file of no
        message that carries the repair record in its place).
    was_complete : the source was complete and undamaged; it was not rewritten.
    message_count : messages in ``path``.
    backup_path : where the original bytes are kept (None if not moved).
    skipped : the damaged parts that were not salvaged.
    damage : what was wrong, in sentences (cut, corrupt chunks, messages without channel).
    """

    source: Path
    path: Path | None
    was_complete: bool
    message_count: int
    backup_path: Path | None
    skipped: tuple[CorruptChunk, ...] = ()
    damage: tuple[str, ...] = ()


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair_bag` found and did, file by file."""

    bag_dir: Path
    out_dir: Path
    files: tuple[FileRepair, ...]

    @property
    def was_complete(self) -> bool:
        return all(f.was_complete for f in self.files)

    @property
    def message_count(self) -> int:
        return sum(f.message_count for f in self.files)

    @property
    def mcap_path(self) -> Path | None:
        """The (first) repaired file."""
        return next((f.path for f in self.files if f.path is not None), None)

    @property
    def backup_path(self) -> Path | None:
        """Where the (first) original kept aside is."""
        return next((f.backup_path for f in self.files if f.backup_path is not None), None)

    @property
    def skipped(self) -> list[CorruptChunk]:
        return [c for f in self.files for c in f.skipped]

    @property
    def skipped_message_count(self) -> int:
        """Messages of the skipped chunks, as far as their indexes tell (a lower bound)."""
        return sum(c.message_count or 0 for c in self.skipped)

    @property
    def damage(self) -> list[str]:
        return [d for f in self.files for d in f.damage]

    @property
    def error(self) -> str:
        """What was wrong, in one line (empty for an intact bag)."""
        return "; ".join(self.damage)


def _write_mcap(scan: McapScan, info: BagInfo, target: Path, source: Path) -> int:
    """The readable records of ``scan`` as a complete file; the number of messages written."""
    written = 0
    with target.open("wb") as out:
        writer = Writer(out, compression=CompressionType.LZ4)
        header = scan.header or Header("ros2", "")  # its header record was lost
        writer.start(header.profile, header.library)
        schema_ids = {
            sid: writer.register_schema(s.name, s.encoding, s.data)
            for sid, s in sorted(scan.schemas.items())
        }
        channel_ids = {
            cid: writer.register_channel(
                c.topic, c.message_encoding, schema_ids.get(c.schema_id, 0), c.metadata
            )
            for cid, c in sorted(scan.channels.items())
        }
        for record in scan.metadata:
            if record.name != "rosbag2":
                writer.add_metadata(record.name, record.metadata)
        for a in scan.attachments:
            writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        for m in scan.messages:
            cid = channel_ids.get(m.channel_id)
            if cid is not None:
                writer.add_message(cid, m.log_time, m.data, m.publish_time, m.sequence)
                written += 1
        if scan.damage:
            writer.add_metadata(
                REPAIR_RECORD,
                {
                    "source_file": source.name,
                    "repaired_ns": str(time.time_ns()),
                    "messages_written": str(written),
                    "damage_json": json.dumps(scan.damage),
                },
            )
        writer.add_metadata("rosbag2", {"serialized_metadata": info.serialized()})
        writer.finish()
    return written


def _free_name(path: Path) -> Path:
    """``path``, or ``path.1``, ``path.2``, ... whichever does not exist yet."""
    candidate, k = path, 0
    while candidate.exists():
        k += 1
        candidate = path.with_name(f"{path.name}.{k}")
    return candidate


def _repair_file(
    file: Path, scan: McapScan, dest_dir: Path, in_place: bool, keep_backup: bool
) -> tuple[FileRepair, BagInfo | None]:
    target = dest_dir / file.name
    lost = sum(1 for m in scan.messages if m.channel_id not in scan.channels)
    damage = list(scan.damage)
    if lost:
        damage.append(
            f"{file.name}: {lost} messages whose channel record is lost (in a damaged part) "
            "were not written"
        )
        scan.damage = damage
    if scan.intact:
        if not in_place:
            shutil.copy2(file, target)
        n = len(scan.messages)
        return FileRepair(file, target, True, n, None), _bag_info(scan, target.name)
    backup_suffix = ".truncated" if not scan.corrupt_chunks else ".damaged"
    if not _salvageable(scan):
        # Nothing readable: the bytes are kept aside, and in the file's place goes a file
        # of no message that carries the repair record, so that the bag still says a part
        # of it was lost (its other files may be intact, and would read as a whole bag).
        backup = None
        if in_place:
            backup = _free_name(file.with_name(file.name + backup_suffix))
            file.replace(backup)
        scan.damage = damage = [*damage, f"{file.name}: nothing in it was readable"]
        empty = McapScan(header=scan.header, damage=damage)
        info = _bag_info(empty, target.name)
        tmp = target.with_name(target.name + ".tmp")
        try:
            _write_mcap(empty, info, tmp, file)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        tmp.replace(target)
        repair = FileRepair(
            file, target, False, 0, backup, tuple(scan.corrupt_chunks), tuple(damage)
        )
        return repair, info
    info = _bag_info(scan, target.name)
    tmp = target.with_name(target.name + ".tmp")
    try:
        written = _write_mcap(scan, info, tmp, file)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    backup = None
    if in_place:
        if keep_backup or scan.corrupt_chunks:  # damaged bytes are always kept
            backup = _free_name(file.with_name(file.name + backup_suffix))
            file.replace(backup)
        tmp.replace(file)
    else:
        tmp.replace(target)
    repair = FileRepair(
        file, target, False, written, backup, tuple(scan.corrupt_chunks), tuple(damage)
    )
    return repair, info


def _write_metadata(dest_dir: Path, infos: list[BagInfo]) -> Path:
    """``metadata.yaml`` of the files of ``infos`` (in split order) with their real counts."""
    if len(infos) == 1:
        return infos[0].write_yaml(dest_dir)
    merged = BagInfo(infos[0].file_name, custom_data=dict(infos[0].custom_data))
    by_topic: dict[str, TopicRecord] = {}
    for info in infos:
        for t in info.topics:
            rec = by_topic.get(t.name)
            if rec is None:
                rec = by_topic[t.name] = TopicRecord(t.name, t.type, t.qos, t.type_hash)
                merged.topics.append(rec)
            rec.message_count += t.message_count
        for ns in (info.start_ns, info.end_ns):
            if ns is not None and info.message_count:
                merged.start_ns = ns if merged.start_ns is None else min(merged.start_ns, ns)
                merged.end_ns = ns if merged.end_ns is None else max(merged.end_ns, ns)
    data = merged.to_dict()
    data["relative_file_paths"] = [i.file_name for i in infos]
    data["files"] = [i.to_dict()["files"][0] for i in infos]
    path = dest_dir / "metadata.yaml"
    tmp = path.with_suffix(".yaml.tmp")
    text = yaml.safe_dump(
        {"rosbag2_bagfile_information": data},
        sort_keys=False,
        default_flow_style=False,
        width=1000,
    )
    tmp.write_text(text.strip() + "\n")
    tmp.replace(path)
    return path


class _Probe(McapScanner):
    """Whether a file holds anything to salvage (a channel or a message), nothing kept."""

    def __init__(self, file: Path) -> None:
        super().__init__(file)
        self.found = False

    def on_channel(self, channel: Channel) -> None:
        self.found = True

    def on_message(self, channel_id, sequence, log_time_ns, publish_time_ns, data) -> None:
        self.found = True


def _salvageable(scan: McapScan) -> bool:
    return bool(scan.channels or scan.messages)


def repair_bag(
    bag_dir: str | Path, keep_backup: bool = True, out_dir: str | Path | None = None
) -> RepairReport:
    """Make an interrupted or damaged bag complete; an intact one only gets ``metadata.yaml``.

    Each ``.mcap`` file of the bag (in split order) is read with the package's reader; one
    that is cut short or damaged is rewritten into a new complete file holding every
    message that can be read: all complete chunks before a cut, all chunks around a corrupt
    one. What was skipped is listed in the report and stored in the new file (a metadata
    record ``tendon_grasp_ros_repair``). A file of a split bag with nothing readable in
    it is replaced by a file of no message carrying that record, so that the repaired bag
    never reads as a whole one. The original bytes are never modified.

    Parameters
    ----------
    bag_dir : the bag directory (``metadata.yaml`` and its ``.mcap`` files).
    keep_backup : keep a merely truncated file as ``<name>.mcap.truncated`` (a damaged one
        is always kept, as ``<name>.mcap.damaged``).
    out_dir : write the repaired bag here (a new or empty directory) and leave ``bag_dir``
        untouched; default: repair in place.

    Raises
    ------
    FileNotFoundError : no such bag directory, or no ``.mcap`` file in it.
    ValueError : ``metadata.yaml`` and the directory disagree on the files, no file of the
        bag holds anything readable, or ``out_dir`` is not empty.
    """
    bag_dir = Path(bag_dir)
    if not bag_dir.is_dir():
        raise FileNotFoundError(f"{bag_dir}: not a bag directory (metadata.yaml and .mcap files)")
    files = bag_files(bag_dir)
    probes = [_Probe(f).scan() for f in files]
    if not any(p.found for p in probes):
        why = "; ".join(d for p in probes for d in p.damage) or "no channel and no message"
        raise ValueError(f"{bag_dir}: nothing readable to salvage ({why}); the bag is left as is")
    if out_dir is None:
        dest, in_place = bag_dir, True
    else:
        dest, in_place = Path(out_dir), False
        if dest.exists() and any(dest.iterdir()):
            raise ValueError(
                f"{dest} exists and is not empty; choose a new directory for the repair"
            )
        dest.mkdir(parents=True, exist_ok=True)
    done = [_repair_file(f, scan_mcap(f), dest, in_place, keep_backup) for f in files]
    _write_metadata(dest, [info for _, info in done if info is not None])
    return RepairReport(bag_dir, dest, tuple(r for r, _ in done))

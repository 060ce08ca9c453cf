"""Small bags of many chunks and the mcap library's account of them, for the tests of damaged
bags (``test_bag_damage``, ``test_repair``, ``test_replay``; the ``intact`` fixture of
``conftest.py`` records them): the expected counts come from
the intact file, read with the mcap library itself; a message is readable from a damaged
file if its chunk is whole (before a cut) and intact (not the one flipped).

:func:`rewrite_bag` copies a bag with its metadata records or messages changed (a record
dropped, repeated or corrupted, messages dropped, repeated or altered), for the tests of
what a judgement makes of such a bag (``test_analysis``, ``test_hazard_judgement``)."""

import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import yaml
from mcap.reader import make_reader
from mcap.records import Message, Metadata
from mcap.stream_reader import StreamReader, breakup_chunk

from tendon_grasp_ros.bag.bag_repair import REPAIR_RECORD, repair_bag
from tendon_grasp_ros.bag.reader import bag_files, read_bag
from tendon_grasp_ros.bag.recorder import BagRecorder
from tendon_grasp_ros.bag.run_info import PHASE_TOPIC, WRENCH_TOPIC, phase_marker
from tendon_grasp_ros.experiment.synthetic import string_msg, wrench_msg

SEED = 12
T0_NS = 7 * 10**9
STEP_NS = 10_000_000
TOPICS = {
    WRENCH_TOPIC: ("geometry_msgs/msg/WrenchStamped", "reliable"),
    PHASE_TOPIC: ("std_msgs/msg/String", "latched"),
}


def record_bag(
    bag_dir: Path,
    n: int = 1200,
    first: int = 0,
    compression: str = "lz4",
    order: tuple[str, ...] = (WRENCH_TOPIC, PHASE_TOPIC),
) -> int:
    """A small bag of many chunks (4 KiB each); messages ``first`` to ``first + n``."""
    with BagRecorder(
        bag_dir,
        config={"test": "damage"},
        compression=compression,
        chunk_size_bytes=4096,
        flush_period_s=600.0,
    ) as rec:
        for topic in order:
            rec.add_topic(topic, *TOPICS[topic])
        for k in range(first, first + n):
            t = T0_NS + k * STEP_NS
            if k % 20 == 0:
                rec.write(PHASE_TOPIC, string_msg(phase_marker(k // 20, "hold", (k, 0))), t)
            rec.write(WRENCH_TOPIC, wrench_msg(t, np.full(6, float(k))), t)
        return rec.message_count


class Layout:
    """Chunks of an intact file per the mcap library: offset, length, messages, data span."""

    def __init__(self, path: Path) -> None:
        with path.open("rb") as f:
            summary = make_reader(f).get_summary()
        index = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        with path.open("rb") as f:
            chunks = [
                r for r in StreamReader(f, emit_chunks=True).records if type(r).__name__ == "Chunk"
            ]
        assert len(chunks) == len(index)
        self.size = path.stat().st_size
        self.offsets = [c.chunk_start_offset for c in index]
        self.ends = [c.chunk_start_offset + c.chunk_length for c in index]
        self.counts = [
            sum(isinstance(r, Message) for r in breakup_chunk(c, validate_crc=True))
            for c in chunks
        ]
        # the compressed records: after opcode, length, 3 x u64, u32 CRC, name, u64 length
        self.data_spans = [
            (o + 9 + 40 + len(c.compression), o + 9 + 40 + len(c.compression) + len(c.data))
            for o, c in zip(self.offsets, chunks)
        ]
        self.total = summary.statistics.message_count
        assert sum(self.counts) == self.total

    def readable_before(self, cut: int) -> int:
        """Messages of the chunks that lie whole before byte ``cut``."""
        return sum(n for end, n in zip(self.ends, self.counts) if end <= cut)


def damaged_copy(bag: Path, data: bytes, dest: Path) -> Path:
    """A copy of the bag directory ``bag`` whose .mcap file holds ``data``."""
    shutil.copytree(bag, dest)
    (dest / f"{bag.name}_0.mcap").unlink()
    file = dest / f"{dest.name}_0.mcap"
    file.write_bytes(data)
    meta = dest / "metadata.yaml"
    info = yaml.safe_load(meta.read_text())
    info["rosbag2_bagfile_information"]["relative_file_paths"] = [file.name]
    meta.write_text(yaml.safe_dump(info))
    return dest


def message_set(bag) -> set[tuple[str, int, bytes]]:
    return {(topic, t, d) for topic, msgs in bag.messages.items() for t, d in msgs}


def total(bag) -> int:
    return sum(bag.counts.values())


def mcap_library_count(path: Path) -> int:
    """Messages of a complete file as the mcap library's own reader sees them."""
    with path.open("rb") as f:
        return sum(1 for _ in make_reader(f).iter_messages())


def check_repaired(bag_dir: Path, damaged: bytes, expected: int, suffix: str) -> None:
    """Repair keeps the damaged bytes, and writes every readable message into a new file."""
    report = repair_bag(bag_dir)
    assert report.message_count == expected
    assert report.backup_path.name.endswith(suffix)
    assert report.backup_path.read_bytes() == damaged
    again = read_bag(bag_dir)
    assert not again.damaged, again.damage
    assert total(again) == expected == mcap_library_count(report.mcap_path)
    meta = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == expected
    assert REPAIR_RECORD in again.metadata
    assert again.metadata["tendon_grasp_ros"]["config_yaml"]  # records are carried over


def split_bag(tmp_path: Path, name: str, swap_ids: bool = False) -> tuple[Path, Path, Path]:
    """A bag directory holding two recordings as ``<name>_0.mcap`` and ``<name>_1.mcap``."""
    a, b = tmp_path / f"{name}_a", tmp_path / f"{name}_b"
    record_bag(a, n=400, first=0)
    order = (PHASE_TOPIC, WRENCH_TOPIC) if swap_ids else (WRENCH_TOPIC, PHASE_TOPIC)
    record_bag(b, n=400, first=400, order=order)
    bag = tmp_path / name
    bag.mkdir()
    first, second = bag / f"{name}_0.mcap", bag / f"{name}_1.mcap"
    (a / f"{a.name}_0.mcap").replace(first)
    (b / f"{b.name}_0.mcap").replace(second)
    return bag, first, second


def write_listing(bag: Path, names: list[str]) -> None:
    info = {"rosbag2_bagfile_information": {"version": 9, "relative_file_paths": names}}
    (bag / "metadata.yaml").write_text(yaml.safe_dump(info))


def intact_bags(root: Path) -> dict[str, tuple[Path, Path, Layout, object]]:
    """An intact bag per compression: its directory, its file, its layout, its reading."""
    out = {}
    for compression in ("lz4", "none"):
        bag = root / compression
        n = record_bag(bag, compression=compression)
        file = bag / f"{compression}_0.mcap"
        layout = Layout(file)
        assert layout.total == n and len(layout.offsets) > 20
        out[compression] = (bag, file, layout, read_bag(bag))
    return out


#: One metadata record: its name and its key/value strings.
Record = tuple[str, dict[str, str]]
#: One message: its topic, log time (ns) and CDR bytes.
Msg = tuple[str, int, bytes]


def rewrite_bag(
    bag: Path,
    dest: Path,
    records: Callable[[list[Record]], list[Record]] | None = None,
    messages: Callable[[list[Msg]], list[Msg]] | None = None,
) -> Path:
    """A copy of the one-file bag ``bag`` in the new directory ``dest``, a complete file of
    its records and messages, ``records`` applied to its metadata records (all but the
    ``rosbag2`` one, in file order) and ``messages`` to its messages (in file order; a
    message of a topic the bag does not have is refused). No repair record is written:
    the copy reads as an intact bag."""
    from tendon_grasp_ros.bag.bag_repair import _bag_info, _write_mcap, _write_metadata, scan_mcap

    (file,) = bag_files(bag)
    scan = scan_mcap(file)
    assert scan.intact, scan.damage
    if records is not None:
        kept = [(m.name, dict(m.metadata)) for m in scan.metadata if m.name != "rosbag2"]
        scan.metadata = [Metadata(name=n, metadata=dict(v)) for n, v in records(kept)]
    if messages is not None:
        topic_of = {cid: c.topic for cid, c in scan.channels.items()}
        channel_of = {c.topic: cid for cid, c in scan.channels.items()}
        given = [(topic_of[m.channel_id], m.log_time, m.data) for m in scan.messages]
        scan.messages = [
            Message(channel_id=channel_of[t], sequence=k, log_time=lt, publish_time=lt, data=d)
            for k, (t, lt, d) in enumerate(messages(given))
        ]
    dest.mkdir(parents=True)
    target = dest / f"{dest.name}_0.mcap"
    info = _bag_info(scan, target.name)
    _write_mcap(scan, info, target, file)
    _write_metadata(dest, [info])
    return dest

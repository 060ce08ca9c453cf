"""Damaged bags: cut, flipped bytes, empty, random, split over files; read, repaired, replayed.

The expected counts come from the intact file, read with the mcap library itself: a
message is readable from a damaged file if its chunk is whole (before a cut) and intact
(not the one flipped).
"""

import os
import random
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader, breakup_chunk

from tendon_grasp_ros.analysis.replay import replay_check, replay_schedule
from tendon_grasp_ros.bag.reader import bag_files, mcap_file, read_bag
from tendon_grasp_ros.bag.recorder import BagRecorder
from tendon_grasp_ros.bag.repair import REPAIR_RECORD, repair_bag, scan_mcap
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


@pytest.fixture(scope="module")
def intact(tmp_path_factory):
    root = tmp_path_factory.mktemp("intact")
    out = {}
    for compression in ("lz4", "none"):
        bag = root / compression
        n = record_bag(bag, compression=compression)
        file = bag / f"{compression}_0.mcap"
        layout = Layout(file)
        assert layout.total == n and len(layout.offsets) > 20
        out[compression] = (bag, file, layout, read_bag(bag))
    return out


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


# ----------------------------------------------------------------------------- cuts


def test_cut_at_random_points_is_truncation_and_repair_keeps_every_whole_chunk(intact, tmp_path):
    bag, file, layout, full = intact["lz4"]
    data = file.read_bytes()
    rng = random.Random(SEED)
    cuts = sorted(rng.sample(range(1, layout.size), 22))
    cuts += [layout.offsets[5], layout.ends[5], layout.size - 1]  # on record boundaries too
    everything = message_set(full)
    for k, cut in enumerate(cuts):
        damaged = data[:cut]
        copy = damaged_copy(bag, damaged, tmp_path / f"cut{k}")
        got = read_bag(copy)
        assert got.truncated, cut
        assert got.corrupt_chunks == [], (cut, got.damage)
        expected = layout.readable_before(cut)
        assert total(got) == expected, cut
        assert message_set(got) <= everything
        assert any("truncated" in d and f"{cut:,}" in d for d in got.damage), got.damage
        if expected:
            check_repaired(copy, damaged, expected, ".truncated")


def test_empty_and_random_files_are_reported_not_raised(tmp_path):
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    got = read_bag(empty)
    assert got.truncated and not got.corrupt_chunks and total(got) == 0
    assert "empty" in got.damage[0]
    noise = tmp_path / "noise.mcap"
    noise.write_bytes(random.Random(SEED).randbytes(5000))
    got = read_bag(noise)
    assert not got.truncated and total(got) == 0
    assert [c.kind for c in got.corrupt_chunks] == ["file"]
    assert "not an MCAP file" in got.damage[0]
    framed = tmp_path / "framed.mcap"  # the magic, then noise
    framed.write_bytes(b"\x89MCAP0\r\n" + random.Random(SEED + 1).randbytes(5000))
    got = read_bag(framed)
    assert got.damaged and total(got) == 0
    assert got.corrupt_chunks or got.truncated


# ----------------------------------------------------------------------------- flips


@pytest.mark.parametrize("compression", ["lz4", "none"])
def test_flipped_bytes_in_chunk_data_are_corrupt_chunks_and_the_rest_is_read(
    intact, tmp_path, compression
):
    bag, file, layout, full = intact[compression]
    data = file.read_bytes()
    rng = random.Random(SEED + len(compression))
    everything = message_set(full)
    for k in range(20 if compression == "lz4" else 8):
        chunk = rng.randrange(len(layout.offsets))
        lo, hi = layout.data_spans[chunk]
        at = rng.randrange(lo, hi)
        damaged = bytearray(data)
        damaged[at] ^= rng.randrange(1, 256)
        damaged = bytes(damaged)
        copy = damaged_copy(bag, damaged, tmp_path / f"flip{k}")
        got = read_bag(copy)
        assert not got.truncated, got.damage
        assert len(got.corrupt_chunks) == 1, got.damage
        bad = got.corrupt_chunks[0]
        assert (bad.kind, bad.offset) == ("chunk", layout.offsets[chunk])
        assert bad.message_count == layout.counts[chunk]
        assert f"byte {layout.offsets[chunk]:,}" in got.damage[0]
        assert f"{layout.counts[chunk]} messages" in got.damage[0]
        expected = layout.total - layout.counts[chunk]
        assert total(got) == expected
        assert message_set(got) <= everything
        if k < 6:
            check_repaired(copy, damaged, expected, ".damaged")


def test_a_flip_anywhere_never_raises_never_invents_and_repair_keeps_what_reads(intact, tmp_path):
    bag, file, layout, full = intact["lz4"]
    data = file.read_bytes()
    everything = message_set(full)
    rng = random.Random(SEED + 7)
    for k in range(40):
        at = rng.randrange(layout.size)
        damaged = bytearray(data)
        damaged[at] ^= 1 << rng.randrange(8)
        copy = damaged_copy(bag, bytes(damaged), tmp_path / f"any{k}")
        got = read_bag(copy)
        readable = message_set(got)
        assert readable <= everything, at
        assert total(got) == len(readable)
        if not got.damaged:  # nothing said: nothing lost
            assert readable == everything, at
        if not got.topics:
            with pytest.raises(ValueError, match="nothing readable"):
                repair_bag(copy, out_dir=tmp_path / f"fixed{k}")
            continue
        report = repair_bag(copy, out_dir=tmp_path / f"fixed{k}")
        assert report.message_count == len(readable), (at, got.damage)
        fixed = read_bag(tmp_path / f"fixed{k}")
        assert not fixed.damaged and message_set(fixed) == readable


def test_damaged_chunk_lengths_resume_at_the_chunk_index(intact, tmp_path):
    bag, file, layout, _ = intact["lz4"]
    data = file.read_bytes()
    rng = random.Random(SEED)
    # past the footer: the chunk is unread; too short: corrupt; 3 bytes too long: the chunk's
    # own fields still frame its data, which passes its CRC, and the framing breaks after it
    for k, (new_length, chunk_lost) in enumerate(((2**62, True), (5, True), (None, False))):
        chunk = rng.randrange(1, len(layout.offsets) - 1)
        offset = layout.offsets[chunk]
        length = layout.ends[chunk] - offset - 9
        damaged = bytearray(data)
        value = length + 3 if new_length is None else new_length
        damaged[offset + 1 : offset + 9] = value.to_bytes(8, "little")
        damaged = bytes(damaged)
        copy = damaged_copy(bag, damaged, tmp_path / f"length{k}")
        got = read_bag(copy)
        assert not got.truncated
        assert any(c.kind == "framing" for c in got.corrupt_chunks), got.damage
        lost = [c for c in got.corrupt_chunks if c.kind == "chunk"]
        assert [c.offset for c in lost] == ([offset] if chunk_lost else []), got.damage
        expected = layout.total - layout.counts[chunk] * chunk_lost
        if chunk_lost:
            assert lost[0].message_count == layout.counts[chunk]
        assert total(got) == expected
        check_repaired(copy, damaged, expected, ".damaged")


def test_chunk_without_crc_that_does_not_parse_gives_none_of_its_messages(tmp_path):
    from mcap.writer import CompressionType, Writer

    path = tmp_path / "nocrc.mcap"
    with path.open("wb") as f:
        writer = Writer(f, chunk_size=4096, compression=CompressionType.NONE, enable_crcs=False)
        writer.start("ros2", "test")
        schema = writer.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        channel = writer.register_channel(PHASE_TOPIC, "cdr", schema)
        for k in range(600):
            writer.add_message(channel, T0_NS + k, string_msg(f"message {k:04d}"), T0_NS + k)
        writer.finish()
    layout = Layout(path)
    chunk = 4
    lo, _ = layout.data_spans[chunk]
    data = bytearray(path.read_bytes())
    first = int.from_bytes(data[lo + 1 : lo + 9], "little")
    second = lo + 9 + first  # the chunk's second message: its length runs past the chunk
    data[second + 1 : second + 9] = (10**6).to_bytes(8, "little")
    path.write_bytes(bytes(data))
    got = read_bag(path)
    assert [(c.kind, c.offset) for c in got.corrupt_chunks] == [("chunk", layout.offsets[chunk])]
    assert "do not parse" in got.corrupt_chunks[0].reason
    assert total(got) == layout.total - layout.counts[chunk]
    assert len(got.messages[PHASE_TOPIC]) == total(got)  # none of the chunk's first message
    assert len(scan_mcap(path).messages) == total(got)


def test_cut_file_with_a_damaged_chunk_length_stops_there(intact, tmp_path):
    bag, file, layout, _ = intact["lz4"]
    damaged = bytearray(file.read_bytes()[: layout.ends[-3]])  # no summary: no index
    offset = layout.offsets[10]
    damaged[offset + 1 : offset + 9] = (2**40).to_bytes(8, "little")
    got = read_bag(damaged_copy(bag, bytes(damaged), tmp_path / "cut_length"))
    assert [c.kind for c in got.corrupt_chunks] == ["framing"]
    assert got.corrupt_chunks[0].offset == offset
    assert total(got) == sum(layout.counts[:10])


# ----------------------------------------------------------------------------- split bags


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


@pytest.mark.parametrize("swap_ids", [False, True])
def test_split_bag_reads_every_file_in_split_order(tmp_path, swap_ids):
    bag, first, second = split_bag(tmp_path, "split", swap_ids)
    one, two = read_bag(first), read_bag(second)
    expected = {t: sorted(one.messages[t] + two.messages[t]) for t in TOPICS}
    listings = (None, [first.name, second.name], [second.name, first.name])
    for listing in listings:
        if listing is not None:
            write_listing(bag, listing)
        got = read_bag(bag)
        assert [f.name for f in got.files] == (listing or [first.name, second.name])
        assert not got.damaged
        assert {t: got.messages[t] for t in TOPICS} == expected
        assert got.counts == {t: one.count(t) + two.count(t) for t in TOPICS}
        assert got.topics == one.topics
    with pytest.raises(ValueError, match="split over 2 files"):
        mcap_file(bag)


def test_split_bag_and_its_metadata_must_agree(tmp_path):
    bag, first, second = split_bag(tmp_path, "disagree")
    write_listing(bag, [first.name])
    with pytest.raises(ValueError, match=rf"holds \['{second.name}'\].*does not list"):
        read_bag(bag)
    write_listing(bag, [first.name, second.name, "disagree_2.mcap"])
    with pytest.raises(ValueError, match=r"lists \['disagree_2.mcap'\].*not in the directory"):
        read_bag(bag)
    write_listing(bag, [second.name])
    with pytest.raises(ValueError, match="does not list"):
        repair_bag(bag)
    (bag / "metadata.yaml").unlink()
    (bag / "disagree_10.mcap").write_bytes(second.read_bytes())
    (bag / "disagree_2.mcap").write_bytes(second.read_bytes())
    assert [f.name for f in bag_files(bag)] == [
        "disagree_0.mcap",
        "disagree_1.mcap",
        "disagree_2.mcap",
        "disagree_10.mcap",
    ]


def test_split_bag_with_a_cut_file_is_repaired_file_by_file(tmp_path):
    bag, first, second = split_bag(tmp_path, "cutsplit")
    layout = Layout(second)
    cut = layout.ends[7] + 5
    second.write_bytes(second.read_bytes()[:cut])
    write_listing(bag, [first.name, second.name])
    got = read_bag(bag)
    assert got.truncated and not got.corrupt_chunks
    expected = read_bag(first).count(WRENCH_TOPIC) + read_bag(first).count(PHASE_TOPIC)
    expected += layout.readable_before(cut)
    assert total(got) == expected
    report = repair_bag(bag)
    assert report.message_count == expected
    assert [f.was_complete for f in report.files] == [True, False]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["relative_file_paths"] == [first.name, second.name]
    assert meta["message_count"] == expected
    again = read_bag(bag)
    assert not again.damaged and total(again) == expected


# ----------------------------------------------------------------------------- repair


def test_repair_into_a_new_directory_leaves_the_bag_untouched(intact, tmp_path):
    bag, file, layout, _ = intact["lz4"]
    damaged = bytearray(file.read_bytes())
    lo, hi = layout.data_spans[3]
    damaged[(lo + hi) // 2] ^= 0x55
    copy = damaged_copy(bag, bytes(damaged), tmp_path / "orig")
    before = {p.name: p.read_bytes() for p in copy.iterdir()}
    report = repair_bag(copy, out_dir=tmp_path / "fixed")
    assert {p.name: p.read_bytes() for p in copy.iterdir()} == before
    assert report.message_count == layout.total - layout.counts[3]
    assert [c.offset for c in report.skipped] == [layout.offsets[3]]
    fixed = read_bag(tmp_path / "fixed")
    assert not fixed.damaged and total(fixed) == report.message_count
    with pytest.raises(ValueError, match="not empty"):
        repair_bag(copy, out_dir=tmp_path / "fixed")


def test_scan_mcap_reports_damage_without_raising(intact, tmp_path):
    _, file, layout, _ = intact["lz4"]
    damaged = bytearray(file.read_bytes())
    lo, _ = layout.data_spans[0]
    damaged[lo + 10] ^= 0xFF
    path = tmp_path / "x.mcap"
    path.write_bytes(bytes(damaged))
    scan = scan_mcap(path)
    assert scan.complete and not scan.intact and not scan.truncated
    assert len(scan.messages) == layout.total - layout.counts[0]
    assert scan.channels  # the summary gives them though chunk 0 defined them
    path.write_bytes(b"")
    assert scan_mcap(path).header is None


def run_cli(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "tendon_grasp_ros.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        env=os.environ.copy(),
    )


def test_repair_command_never_shows_a_traceback(intact, tmp_path):
    bag, file, layout, _ = intact["lz4"]
    data = file.read_bytes()
    flipped = bytearray(data)
    flipped[layout.data_spans[7][0] + 1] ^= 0x80
    corrupt = damaged_copy(bag, bytes(flipped), tmp_path / "corrupt")
    cut = damaged_copy(bag, data[: layout.ends[9] + 100], tmp_path / "cut")
    empty = damaged_copy(bag, b"", tmp_path / "empty")
    noise = damaged_copy(bag, random.Random(SEED).randbytes(3000), tmp_path / "noise")
    proc = run_cli("repair", str(corrupt), str(cut))
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    assert f"chunk at byte {layout.offsets[7]:,} ({layout.counts[7]} messages" in proc.stdout
    assert f"{layout.total - layout.counts[7]} messages" in proc.stdout
    assert f"{layout.readable_before(layout.ends[9] + 100)} messages" in proc.stdout
    proc = run_cli("repair", str(empty), str(noise), str(tmp_path / "nowhere"))
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr + proc.stdout
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 3 and all(
        line.startswith("tendon-grasp repair: error:") for line in lines
    )
    assert "nothing readable" in lines[0] and "not an MCAP file" in lines[1]
    assert (empty / "empty_0.mcap").read_bytes() == b""  # left as it is


# ----------------------------------------------------------------------------- replay


def test_replay_check_refuses_damaged_and_empty_bags(intact, tmp_path):
    _, file, layout, full = intact["lz4"]
    assert replay_check(full) == []
    data = file.read_bytes()
    flipped = bytearray(data)
    flipped[layout.data_spans[2][0] + 3] ^= 0x01
    cases = {
        "damaged bag": bytes(flipped),
        "cut before its first message": data[:200],
        "not a readable bag": random.Random(SEED).randbytes(2000),
    }
    for words, content in cases.items():
        path = tmp_path / f"{len(words)}.mcap"
        path.write_bytes(content)
        with pytest.raises(ValueError, match=words) as err:
            replay_check(read_bag(path))
        assert "\n" not in str(err.value)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: layout.ends[4] + 1])
    warnings = replay_check(read_bag(cut))
    assert len(warnings) == 1 and "truncated" in warnings[0]
    assert len(replay_schedule(read_bag(cut))) == layout.readable_before(layout.ends[4] + 1)
    nothing = tmp_path / "nothing"
    BagRecorder(nothing).close()
    with pytest.raises(ValueError, match="no topics"):
        replay_check(read_bag(nothing))


def run_replay(bag: Path, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "tendon_grasp_ros.nodes.replay_node",
            "--ros-args",
            "-p",
            f"bag:={bag}",
            "-p",
            "rate:=50.0",
        ],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        env=os.environ.copy(),
    )


def test_replay_node_refuses_unreadable_bags_and_replays_a_cut_one(intact, tmp_path):
    pytest.importorskip("rclpy")
    bag, file, layout, _ = intact["lz4"]
    data = file.read_bytes()
    flipped = bytearray(data)
    flipped[layout.data_spans[1][0] + 7] ^= 0x10
    for name, content in {
        "empty": b"",
        "noise": random.Random(SEED).randbytes(4000),
        "corrupt": bytes(flipped),
        "header_only": data[:100],
    }.items():
        path = damaged_copy(bag, content, tmp_path / name)
        proc = run_replay(path)
        assert proc.returncode == 2, (name, proc.stderr)
        assert "Traceback" not in proc.stderr, proc.stderr
        errors = [line for line in proc.stderr.splitlines() if "error" in line]
        assert len(errors) == 1 and errors[0].startswith("replay_node: error:"), proc.stderr
        assert "replaying" not in proc.stderr  # refused before publishing
    cut = damaged_copy(bag, data[: layout.ends[2] + 10], tmp_path / "cut")
    proc = run_replay(cut)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "truncated bag, replayed up to the cut" in proc.stderr
    assert f"replay finished: {layout.readable_before(layout.ends[2] + 10)} messages" in (
        proc.stderr
    )

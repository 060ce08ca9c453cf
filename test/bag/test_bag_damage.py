"""Damaged bags read: cut, flipped bytes, empty, random, split over files (repaired too
where the reading decides what repair keeps; the repair itself: ``test_repair``;
replayed: ``test_replay``).

The expected counts come from the intact file, read with the mcap library itself: a
message is readable from a damaged file if its chunk is whole (before a cut) and intact
(not the one flipped).
"""

import random

import pytest
from damaged_bags import (
    SEED,
    T0_NS,
    TOPICS,
    Layout,
    check_repaired,
    damaged_copy,
    message_set,
    split_bag,
    total,
    write_listing,
)

from tendon_grasp_ros.bag.bag_repair import repair_bag, scan_mcap
from tendon_grasp_ros.bag.reader import bag_files, mcap_file, read_bag
from tendon_grasp_ros.bag.run_info import PHASE_TOPIC
from tendon_grasp_ros.experiment.synthetic import string_msg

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


# ----------------------------------------------------------------------------- repair


# ----------------------------------------------------------------------------- replay

"""Repair of damaged bags (``bag/bag_repair.py``) and the ``tendon-grasp repair`` command: every
readable message kept in a new file, the damaged one kept beside it, what was skipped
reported, and never a traceback."""

import os
import random
import subprocess
import sys

import pytest
import yaml
from damaged_bags import (
    PHASE_TOPIC,
    SEED,
    WRENCH_TOPIC,
    Layout,
    damaged_copy,
    split_bag,
    total,
    write_listing,
)

from tendon_grasp_ros.bag.bag_repair import repair_bag, scan_mcap
from tendon_grasp_ros.bag.reader import read_bag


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

"""Bounded inputs: every input a node or command reads costs a bounded amount of memory and
time, checked before the work, and beyond the bound is one clear refusal.

Properties over generated inputs: YAML whose aliases nest (a few lines standing for
billions of values), scalars and numbers of any length, files of any size, and compressed
bag chunks that expand without end (a decompression bomb) in both codecs MCAP uses.
"""

from __future__ import annotations

import io
import tracemalloc

import lz4.frame
import pytest
import zstandard
from hypothesis import given, settings
from hypothesis import strategies as st

from tendon_grasp_ros.bag import reader
from tendon_grasp_ros.common.config_loader import (
    MAX_CONFIG_BYTES,
    MAX_EXPANDED_VALUES,
    MAX_NUMBER_CHARS,
    MAX_SCALAR_CHARS,
    ConfigError,
    load_yaml,
)

FAST = settings(max_examples=60, deadline=None, derandomize=True)


def alias_bomb(width: int, depth: int) -> tuple[str, int]:
    """A document of ``depth`` levels, each a list of ``width`` aliases of the one before,
    and the number of values it stands for once expanded (an independent count)."""
    lines = ["l0: &l0 [" + ", ".join(["x"] * width) + "]"]
    for k in range(1, depth + 1):
        lines.append(f"l{k}: &l{k} [" + ", ".join([f"*l{k - 1}"] * width) + "]")
    # level k expands to 1 + width * (size of level k-1); l0 is 1 + width scalars
    size, total = 1 + width, 1 + width
    for _ in range(depth):
        size = 1 + width * size
        total += size
    # the top mapping: itself, its keys, and every level's expansion
    return "\n".join(lines) + "\n", 1 + (depth + 1) + total


@FAST
@given(width=st.integers(1, 12), depth=st.integers(0, 9))
def test_an_alias_bomb_is_refused_before_it_expands(tmp_path_factory, width, depth) -> None:
    text, expanded = alias_bomb(width, depth)
    path = tmp_path_factory.mktemp("yaml") / "bomb.yaml"
    path.write_text(text)
    if expanded > MAX_EXPANDED_VALUES:
        with pytest.raises(ConfigError, match="expands to more than"):
            load_yaml(path)
    else:
        data = load_yaml(path)
        assert len(data) == depth + 1


@FAST
@given(
    digits=st.integers(1, 20_000),
    kind=st.sampled_from(["int", "float", "exp", "string"]),
)
def test_a_scalar_of_any_length_is_read_or_refused_in_one_line(
    tmp_path_factory, digits, kind
) -> None:
    body = {
        "int": "7" * digits,
        "float": "1." + "5" * digits,
        "exp": "2." + "5" * digits + "e3",
        "string": "'" + "s" * digits + "'",
    }[kind]
    path = tmp_path_factory.mktemp("yaml") / "long.yaml"
    path.write_text(f"value: {body}\n")
    limit = MAX_SCALAR_CHARS if kind == "string" else MAX_NUMBER_CHARS
    length = len(body) - (2 if kind == "string" else 0)
    if length > limit:
        with pytest.raises(ConfigError, match=f"of {length:,} characters"):
            load_yaml(path)
    else:
        value = load_yaml(path)["value"]
        assert isinstance(value, str if kind == "string" else (int, float))


def test_a_recursive_alias_and_a_huge_file_are_refused(tmp_path) -> None:
    loop = tmp_path / "loop.yaml"
    loop.write_text("limits: &a {current_limit_a: 1.0, again: *a}\n")
    with pytest.raises(ConfigError, match="holds itself through an alias"):
        load_yaml(loop)
    big = tmp_path / "big.yaml"
    with big.open("w") as f:
        f.write("# " + "x" * (MAX_CONFIG_BYTES + 1) + "\na: 1\n")
    with pytest.raises(ConfigError, match="more than a configuration file may be"):
        load_yaml(big)


def zstd_bomb(size: int) -> bytes:
    out = io.BytesIO()
    with zstandard.ZstdCompressor().stream_writer(out, closefd=False) as w:
        block = b"\0" * 2**20
        for _ in range(size // len(block)):
            w.write(block)
    return out.getvalue()


def lz4_bomb(size: int) -> bytes:
    c = lz4.frame.LZ4FrameCompressor()
    parts = [c.begin()]
    block = b"\0" * 2**20
    parts += [c.compress(block) for _ in range(size // len(block))]
    parts.append(c.flush())
    return b"".join(parts)


@pytest.mark.parametrize("codec", ["zstd", "lz4"])
def test_a_decompression_bomb_is_refused_within_its_bound(codec) -> None:
    """64 MiB of zeros in a few kB: the reader stops at its bound (here 4 MiB) and calls
    the chunk damaged; the memory spent stays near the bound, not the 64 MiB."""
    bomb = (zstd_bomb if codec == "zstd" else lz4_bomb)(64 * 2**20)
    assert len(bomb) < 2**20
    limit = 4 * 2**20
    tracemalloc.start()
    try:
        with pytest.raises(reader._Damaged, match="decompresses to more than"):
            reader._decompress(codec, bomb, limit)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 4 * limit, f"{peak:,} bytes spent on a {limit:,}-byte bound"


@FAST
@given(size=st.integers(0, 3 * 2**16), codec=st.sampled_from(["zstd", "lz4", ""]))
def test_a_chunk_within_the_bound_decompresses_whole(size, codec) -> None:
    data = bytes(range(256)) * (size // 256) + b"\1" * (size % 256)
    packed = {
        "zstd": lambda d: zstandard.ZstdCompressor().compress(d),
        "lz4": lz4.frame.compress,
        "": lambda d: d,
    }[codec](data)
    limit = 2**16
    if size > limit:
        with pytest.raises(reader._Damaged, match="decompresses to more than"):
            reader._decompress(codec, packed, limit)
    else:
        assert reader._decompress(codec, packed, limit) == data


def test_the_chunk_bound_is_far_above_a_writers_chunks() -> None:
    # rosbag2 writes 4 MiB chunks by default; the bound refuses nothing a writer makes
    assert reader.MAX_CHUNK_BYTES >= 16 * 4 * 2**20
    assert reader.MAX_CHUNK_BYTES <= 512 * 2**20  # and costs at most a few hundred MB

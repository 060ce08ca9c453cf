"""Replay schedule of a recorded bag: which message goes out when (no ROS here).

The replay node publishes these items with their original spacing, so `ros2 topic echo`,
RViz or Foxglove see a recorded run as if it were live.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterator
from dataclasses import dataclass

from tendon_grasp_ros.bag.reader import BagData


@dataclass(frozen=True)
class ReplayItem:
    """One message: when to send it after the replay starts (s), its topic and CDR bytes."""

    offset_s: float
    topic: str
    data: bytes
    log_time_ns: int


#: Damage statements quoted in one refusal; the rest are counted.
_QUOTED = 3


def _quote(statements: list[str]) -> str:
    shown = "; ".join(s.replace("\n", " ") for s in statements[:_QUOTED])
    more = len(statements) - _QUOTED
    return shown + (f"; and {more} more" if more > 0 else "")


def replay_check(bag: BagData, topics: list[str] | None = None) -> list[str]:
    """Refuse a bag that cannot be replayed as recorded; the warnings of one that can.

    A corrupt or unreadable bag, or one with no message on the chosen ``topics`` (default
    all), raises; a truncated bag is replayed up to its cut, with a warning.

    Raises
    ------
    ValueError : one line saying what is wrong and what to do.
    """
    unreadable = [c for c in bag.corrupt_chunks if c.kind == "file"]
    if unreadable and len(unreadable) == len(bag.files):
        raise ValueError(f"{bag.path}: not a readable bag: {_quote(bag.damage)}")
    if bag.corrupt_chunks:
        bag_dir = bag.path if bag.path.is_dir() else bag.path.parent
        raise ValueError(
            f"{bag.path}: damaged bag, not replayed: {_quote(bag.damage)}. "
            f"`tendon-grasp repair {bag_dir} --out DIR` salvages every readable chunk into a "
            "new bag (the original is left untouched); replay that one"
        )
    chosen = sorted(bag.topics) if not topics else list(topics)
    missing = [t for t in chosen if t not in bag.topics]
    if missing:
        raise ValueError(f"{bag.path}: no topic(s) {missing}; the bag has {sorted(bag.topics)}")
    if not any(bag.messages.get(t) for t in chosen):
        if bag.truncated:
            why = f"it was cut before its first message ({_quote(bag.damage)})"
        elif not bag.topics:
            why = "it holds no topics"
        elif topics:
            why = f"no message on {chosen}"
        else:
            why = "it holds no messages"
        raise ValueError(f"{bag.path}: nothing to replay: {why}")
    if bag.truncated:
        return [f"{bag.path}: truncated bag, replayed up to the cut: {_quote(bag.damage)}"]
    return []


def replay_schedule(
    bag: BagData,
    rate: float = 1.0,
    start_offset_s: float = 0.0,
    topics: list[str] | None = None,
) -> list[ReplayItem]:
    """Messages of ``topics`` (default all) in log-time order, spaced by ``1 / rate``.

    Messages in the first ``start_offset_s`` of the recording are skipped.
    """
    if not rate > 0:
        raise ValueError(f"rate must be > 0 (1 = recorded speed), got {rate}")
    if start_offset_s < 0:
        raise ValueError(f"start offset must be >= 0 s, got {start_offset_s}")
    chosen = sorted(bag.topics) if not topics else list(topics)
    missing = [t for t in chosen if t not in bag.topics]
    if missing:
        raise ValueError(f"{bag.path}: no topic(s) {missing}; the bag has {sorted(bag.topics)}")
    streams = [[(t, topic, d) for t, d in bag.messages.get(topic, [])] for topic in chosen]
    merged = list(heapq.merge(*streams, key=lambda m: m[0]))
    if not merged:
        return []
    t0 = merged[0][0] + int(start_offset_s * 1e9)
    return [
        ReplayItem((t - t0) / 1e9 / rate, topic, data, t) for t, topic, data in merged if t >= t0
    ]


def loop_schedule(items: list[ReplayItem], loop: bool) -> Iterator[tuple[int, ReplayItem]]:
    """``(pass_index, item)`` once, or forever when ``loop``."""
    k = 0
    while True:
        for item in items:
            yield k, item
        k += 1
        if not loop or not items:
            return

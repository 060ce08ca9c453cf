"""Replay schedule of a recorded bag: which message goes out when (no ROS here).

The replay node publishes these items with their original spacing, so `ros2 topic echo`,
RViz or Foxglove see a recorded run as if it were live.

The spacing is the log times' (the recorder's clock), and a schedule is only as sound as
they are. Messages of log time 0 ahead of a jump to the rest go out at the recording's start,
with a warning, as the recorder now writes them (:mod:`tendon_grasp_ros.bag.recorder`): a
recorder on simulated time reads 0 until its first ``/clock``, and replayed at 0 they would
put the rest of the recording its clock's whole count (decades since the epoch) after the
replay's start, a replay that announces its messages and sends none. Any other jump of the log
times longer than :data:`MAX_GAP_S` inside what is replayed is refused, in one line naming
it and the ``start_offset_s`` that replays from after it: a replay waiting that long for its
next message looks like one that sends nothing.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterator
from dataclasses import dataclass

from tendon_grasp_ros.bag.reader import BagData


@dataclass(frozen=True)
class ReplayItem:
    """One message: when to send it after the replay starts (s), its topic and CDR bytes,
    and its log time (for one recorded before its recorder's clock started, that clock's
    start: :func:`clock_start`)."""

    offset_s: float
    topic: str
    data: bytes
    log_time_ns: int


#: Damage statements quoted in one refusal; the rest are counted.
_QUOTED = 3
#: The longest gap (s) between two consecutive log times of a bag (all its topics) that a
#: replay reproduces. A trial's bag has none near it (the experiment node records its
#: set-points at 100 Hz from its start to its end, the rig its states every second): a
#: longer one is the recorder's clock jumping, or two clocks in one bag.
MAX_GAP_S = 600.0


def _log_times(bag: BagData, topics: list[str] | None = None) -> list[tuple[int, str]]:
    """(log time, topic) of every message of ``topics`` (default all), in log-time order."""
    chosen = sorted(bag.topics) if not topics else list(topics)
    streams = [[(t, topic) for t, _ in bag.messages.get(topic, [])] for topic in chosen]
    return list(heapq.merge(*streams))


def clock_start(bag: BagData) -> int | None:
    """The log time (ns) that ``bag``'s messages of log time 0 were recorded before: the
    first other one when it is more than :data:`MAX_GAP_S` from 0 (a ROS clock on simulated
    time reads 0 until its first ``/clock``); None when there is none such, or no message of
    log time 0 (a recording whose clock counts from 0 keeps its times)."""
    times = _log_times(bag)
    n = next((k for k, (t, _) in enumerate(times) if t != 0), len(times))
    if 0 < n < len(times) and times[n][0] > MAX_GAP_S * 1e9:
        return times[n][0]
    return None


def _duration(s: float) -> str:
    for unit, length in (("years", 365.25 * 86400), ("days", 86400), ("h", 3600), ("min", 60)):
        if s >= 2 * length:
            return f"{s / length:.1f} {unit}"
    return f"{s:.1f} s"


def _quote(statements: list[str]) -> str:
    shown = "; ".join(s.replace("\n", " ") for s in statements[:_QUOTED])
    more = len(statements) - _QUOTED
    return shown + (f"; and {more} more" if more > 0 else "")


def replay_check(bag: BagData, topics: list[str] | None = None) -> list[str]:
    """Refuse a bag that cannot be replayed as recorded; the warnings of one that can.

    A corrupt or unreadable bag, or one with no message on the chosen ``topics`` (default
    all), raises; a truncated bag is replayed up to its cut, with a warning, and so are the
    messages recorded before the recorder's clock started (:func:`clock_start`), at the
    recording's start.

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
    warnings = []
    if bag.truncated:
        warnings.append(f"{bag.path}: truncated bag, replayed up to the cut: {_quote(bag.damage)}")
    start_ns = clock_start(bag)
    unstamped = [topic for t, topic in _log_times(bag, chosen) if t == 0] if start_ns else []
    if unstamped:
        warnings.append(
            f"{bag.path}: {len(unstamped)} messages of log time 0 on {sorted(set(unstamped))}"
            f" replayed at the recording's start ({start_ns / 1e9:.3f} s): recorded before"
            " its recorder's clock started (simulated time before the first /clock)"
        )
    return warnings


def replay_schedule(
    bag: BagData,
    rate: float = 1.0,
    start_offset_s: float = 0.0,
    topics: list[str] | None = None,
) -> list[ReplayItem]:
    """Messages of ``topics`` (default all) in log-time order, spaced by ``1 / rate``.

    Messages recorded before the recorder's clock started (:func:`clock_start`) go at its
    start; those in the first ``start_offset_s`` are skipped.

    Raises
    ------
    ValueError : a bad rate or offset, an unknown topic, or log times that jump by more than
        :data:`MAX_GAP_S` within what would be replayed (one line: where, and the
        ``start_offset_s`` that replays from after the jump).
    """
    if not rate > 0:
        raise ValueError(f"rate must be > 0 (1 = recorded speed), got {rate}")
    if start_offset_s < 0:
        raise ValueError(f"start offset must be >= 0 s, got {start_offset_s}")
    chosen = sorted(bag.topics) if not topics else list(topics)
    missing = [t for t in chosen if t not in bag.topics]
    if missing:
        raise ValueError(f"{bag.path}: no topic(s) {missing}; the bag has {sorted(bag.topics)}")
    start_ns = clock_start(bag) or 0  # (what log time 0 was)
    streams = [
        [(t or start_ns, topic, d) for t, d in bag.messages.get(topic, [])] for topic in chosen
    ]
    merged = list(heapq.merge(*streams, key=lambda m: m[0]))
    if not merged:
        return []
    t0 = merged[0][0] + int(start_offset_s * 1e9)
    items = [
        ReplayItem((t - t0) / 1e9 / rate, topic, data, t) for t, topic, data in merged if t >= t0
    ]
    if items:
        _refuse_jump(bag, items, t0, merged[0][0])
    return items


def _refuse_jump(bag: BagData, items: list[ReplayItem], t0: int, first_ns: int) -> None:
    """ValueError at the first gap longer than :data:`MAX_GAP_S` between the replay's start
    (log time ``t0``) and its last item, in the log times of the bag's every topic."""
    end = items[-1].log_time_ns
    start_ns = clock_start(bag) or 0
    times = [(t or start_ns, topic) for t, topic in _log_times(bag)]
    times = [(t0, "the replay's start"), *(m for m in times if t0 <= m[0] <= end)]
    for k, ((a, a_what), (b, b_what)) in enumerate(zip(times, times[1:])):
        gap_s = (b - a) / 1e9
        if gap_s > MAX_GAP_S:
            after_s = (b - first_ns) // 1_000_000 / 1e3  # (rounded down: b is replayed)
            raise ValueError(
                f"{bag.path}: not replayed: its log times jump by {gap_s:.3f} s"
                f" ({_duration(gap_s)}) from {a_what} at {a / 1e9:.3f} s to {b_what} at"
                f" {b / 1e9:.3f} s ({k} messages before it, {len(times) - k - 1} after), and"
                " the replay would publish nothing for that long: a recorder whose clock"
                f" jumped, or two clocks in one bag. start_offset_s:={after_s:.3f} replays"
                " from after the jump"
            )


def loop_schedule(items: list[ReplayItem], loop: bool) -> Iterator[tuple[int, ReplayItem]]:
    """``(pass_index, item)`` once, or forever when ``loop``."""
    k = 0
    while True:
        for item in items:
            yield k, item
        k += 1
        if not loop or not items:
            return

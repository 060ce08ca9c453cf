"""Messages of the rig's streams lost on their way into a bag, counted against the rig.

The rig nodes report in their ``~/state`` (JSON, recorded in every trial's bag) how many
messages they have published on each stream and the header stamp of the last
(``"published": {topic: [count, stamp_ns]}``). Between two such states of one rig the
publisher sent the difference of their counts, stamped after the first state's last stamp
and up to the second's: the bag holds exactly those, or it lost some. The first state used
is the first whose last stamp is not before the first recorded message of the stream (the
recorder was receiving the stream when the count was taken); the second, the last state
(of the rig that reported most often).
"""

from __future__ import annotations

import json
import struct
from bisect import bisect_right
from collections import Counter
from dataclasses import dataclass

from tendon_grasp_ros.bag.cdr import header_stamp_ns, string_value
from tendon_grasp_ros.bag.reader import BagData

#: Each stamped stream of the rig and the state topic of the node that publishes it.
STREAM_STATES = {
    "/tendons/tension": "/tension_controller/state",
    "/tendons/motor_command": "/tension_controller/state",
    "/jr3/wrench": "/jr3_node/state",
    "/jr3/wrench_saturated": "/jr3_node/state",
}


@dataclass(frozen=True)
class StreamLoss:
    topic: str
    published: int  # by the rig between the two states
    recorded: int  # in the bag, stamped in the same span

    @property
    def lost(self) -> int:
        return self.published - self.recorded


def _marks(bag: BagData, state_topic: str, stream: str) -> list[tuple[int, int]]:
    """(count, last stamp ns; -1 before the first) of ``stream`` in each recorded state of
    the rig that reported most often in the bag (a second rig on the graph is another
    publisher with counts of its own)."""
    states = []  # (rig id, mark): a state that is not of this form is skipped
    for _, data in bag.messages.get(state_topic, []):
        try:
            s = json.loads(string_value(data))
            mark = s.get("published", {}).get(stream)
            if mark is not None:
                mark = (int(mark[0]), -1 if mark[1] is None else int(mark[1]))
            states.append((s.get("rig_id"), mark))
        except (ValueError, TypeError, AttributeError, IndexError, struct.error):
            continue
    rigs = Counter(rig for rig, _ in states)
    rig = rigs.most_common(1)[0][0] if rigs else None
    return [mark for r, mark in states if r == rig and mark is not None]


def recording_losses(bag: BagData) -> dict[str, StreamLoss | None]:
    """For each of :data:`STREAM_STATES` present in ``bag``: what the rig published between
    two of its states and what the bag recorded of it; None where the bag does not hold two
    usable states (a rig that does not report its counts, a stream never received)."""
    out: dict[str, StreamLoss | None] = {}
    for stream, state_topic in STREAM_STATES.items():
        if stream not in bag.topics:
            continue
        try:
            stamps = sorted(header_stamp_ns(d) for _, d in bag.messages.get(stream, []))
        except struct.error:  # a message too short for a header: not a stream to count
            out[stream] = None
            continue
        marks = [m for m in _marks(bag, state_topic, stream) if not stamps or m[1] >= stamps[0]]
        if len(marks) < 2:
            out[stream] = None
            continue
        (n0, s0), (n1, s1) = marks[0], marks[-1]
        recorded = bisect_right(stamps, s1) - bisect_right(stamps, s0)
        out[stream] = StreamLoss(stream, n1 - n0, recorded)
    return out

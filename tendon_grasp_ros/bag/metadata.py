"""rosbag2 bag metadata (format version 9, ROS 2 Jazzy): ``metadata.yaml`` and the MCAP record.

The same information is written twice: as ``metadata.yaml`` in the bag directory (what
``ros2 bag info`` and rosbags read first) and as the ``serialized_metadata`` of the MCAP
metadata record named ``rosbag2`` (what the rosbag2 MCAP plugin reads back from the file).

Why not rosbags' writer, which writes ``metadata.yaml`` too: it writes it once, when the bag
is closed, and only for the file it wrote itself. The recorder rewrites it atomically at
every flush (a recording killed with SIGKILL leaves a directory rosbag2 and rosbags open,
with the counts of its last flush), and the repair writes it for the files it salvaged.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from tendon_grasp_ros.bag.qos import QosProfile

BAG_FORMAT_VERSION = 9
ROS_DISTRO = "jazzy"
#: rosbag2's starting time of a bag without messages.
NO_START_NS = 2**63 - 1


@dataclass
class TopicRecord:
    """One recorded topic: what rosbag2 calls topic metadata, plus its message count."""

    name: str
    type: str
    qos: list[QosProfile]
    type_hash: str
    message_count: int = 0

    def to_dict(self) -> dict:
        return {
            "topic_metadata": {
                "name": self.name,
                "type": self.type,
                "serialization_format": "cdr",
                "offered_qos_profiles": [q.to_dict() for q in self.qos],
                "type_description_hash": self.type_hash,
            },
            "message_count": int(self.message_count),
        }


@dataclass
class BagInfo:
    """Counts and times of a bag (one storage file)."""

    file_name: str
    topics: list[TopicRecord] = field(default_factory=list)
    start_ns: int | None = None
    end_ns: int | None = None
    custom_data: dict[str, str] = field(default_factory=dict)
    _template: tuple | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics)

    def _numbers(self) -> list[int]:
        """What changes as messages come: the count, starting time and duration of the bag,
        then each topic's count (rosbag2's values for a bag without messages)."""
        count = self.message_count
        timed = count and self.start_ns is not None
        start = self.start_ns if timed else NO_START_NS
        duration = (self.end_ns - self.start_ns) if timed else 0
        return [int(v) for v in (count, start, duration, *(t.message_count for t in self.topics))]

    def to_dict(self) -> dict:
        """The ``rosbag2_bagfile_information`` mapping."""
        count, start, duration, *counts = self._numbers()
        return self._mapping(count, start, duration, counts)

    def _mapping(self, count, start, duration, topic_counts) -> dict:
        topics = []
        for t, n in zip(self.topics, topic_counts):
            d = t.to_dict()
            d["message_count"] = n
            topics.append(d)
        return {
            "version": BAG_FORMAT_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file_name],
            "files": [
                {
                    "path": self.file_name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": {str(k): str(v) for k, v in self.custom_data.items()} or None,
            "ros_distro": ROS_DISTRO,
        }

    def serialized(self) -> str:
        """The YAML of :meth:`to_dict` (the MCAP ``rosbag2`` record's ``serialized_metadata``)."""
        return self._yaml(wrapped=False)

    def write_yaml(self, bag_dir: Path) -> Path:
        """Write ``metadata.yaml`` atomically (a reader never sees half a file)."""
        path = Path(bag_dir) / "metadata.yaml"
        tmp = path.with_suffix(".yaml.tmp")
        tmp.write_text(self._yaml(wrapped=True) + "\n")
        tmp.replace(path)
        return path

    def _yaml(self, wrapped: bool) -> str:
        """The YAML text of :meth:`to_dict` (``wrapped``: under ``rosbag2_bagfile_information``),
        the same text as dumping it, from a template of everything but the counts and times.

        A recorder rewrites ``metadata.yaml`` at every flush, and dumping the whole mapping
        (every topic's QoS profiles) each time costs about a hundred times what filling the
        template does, a share of the experiment node's CPU a profile of a trial shows; the
        template is dumped once per set of topics."""
        key = (
            wrapped,
            self.file_name,
            tuple((t.name, t.type, tuple(t.qos), t.type_hash) for t in self.topics),
            tuple(self.custom_data.items()),
        )
        if self._template is None or self._template[0] != key:
            marks = [f"ZQ{k}QZ" for k in range(3 + len(self.topics))]  # plain, unique scalars
            mapping = self._mapping(marks[0], marks[1], marks[2], marks[3:])
            text = _dump({"rosbag2_bagfile_information": mapping} if wrapped else mapping)
            # text, mark, text, mark, ..., text: each mark then stands for its number
            pieces = re.split(f"({'|'.join(marks)})", text)
            self._template = (key, pieces, {m: k for k, m in enumerate(marks)})
        _, pieces, slot = self._template
        values = [str(v) for v in self._numbers()]
        return "".join(values[slot[p]] if i % 2 else p for i, p in enumerate(pieces))


#: libyaml's emitter where PyYAML has it (the same text as the pure-Python one, about a
#: quarter of the CPU): a recorder rewrites ``metadata.yaml`` at every flush.
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def _dump(data: dict) -> str:
    text = yaml.dump(data, Dumper=_DUMPER, sort_keys=False, default_flow_style=False, width=1000)
    return text.strip()


def read_metadata_yaml(bag_dir: Path) -> dict:
    """The ``rosbag2_bagfile_information`` mapping of a bag directory."""
    path = Path(bag_dir) / "metadata.yaml"
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as err:
        raise FileNotFoundError(f"{path}: cannot read ({err.strerror}); is it a bag?") from err
    if not isinstance(data, dict) or "rosbag2_bagfile_information" not in data:
        raise ValueError(f"{path}: no rosbag2_bagfile_information mapping; not a rosbag2 bag")
    return data["rosbag2_bagfile_information"]

"""Offered QoS profiles as rosbag2 Jazzy stores them (bag format version 9).

rosbag2 keeps the QoS each publisher offered, per topic, in two places that must agree: the
MCAP channel metadata ``offered_qos_profiles`` (a YAML *string*, the sequence dumped the way
yaml-cpp dumps it) and ``metadata.yaml`` (the same sequence, as YAML nodes since version 9).
Version 9 writes the policies as names (``keep_last``, ``reliable``, ``transient_local``,
``automatic``) where version 8 wrote their integer values. Readers such as rosbags match a
``metadata.yaml`` topic to an MCAP channel by topic, type *and* parsed QoS: a mismatch makes
the topic's messages silently disappear, so both places are written from one profile here.

Why not rosbags' ``Qos`` with ``dump_qos_v9`` and ``parse_qos``: its parser turns a policy
it does not know (``keep_lost``) into ``unknown`` without a word, where a damaged or
hand-edited profile must be an error naming it (:func:`parse_qos_yaml`); and its writer
dumps the channel string with the keys sorted (``avoid_ros_namespace_conventions`` first),
not in rosbag2's order (:func:`qos_profiles_yaml`, checked against a bag rosbag2 wrote).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

import yaml

#: rmw's "infinite" duration as publishers report it (sec, nsec).
INFINITE_S_NS = (9223372036, 854775807)

HISTORY = ("system_default", "keep_last", "keep_all", "unknown")
RELIABILITY = ("system_default", "reliable", "best_effort", "unknown", "best_available")
DURABILITY = ("system_default", "transient_local", "volatile", "unknown", "best_available")
LIVELINESS = (
    "system_default",
    "automatic",
    "manual_by_node",
    "manual_by_topic",
    "unknown",
    "best_available",
)


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile; durations as (sec, nsec)."""

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline: tuple[int, int] = INFINITE_S_NS
    lifespan: tuple[int, int] = INFINITE_S_NS
    liveliness: str = "automatic"
    liveliness_lease_duration: tuple[int, int] = INFINITE_S_NS
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        for key, allowed in (
            ("history", HISTORY),
            ("reliability", RELIABILITY),
            ("durability", DURABILITY),
            ("liveliness", LIVELINESS),
        ):
            value = getattr(self, key)
            if value not in allowed:
                raise ValueError(f"QoS {key} '{value}' is not one of {', '.join(allowed)}")
        if int(self.depth) != self.depth or self.depth < 0:
            raise ValueError(f"QoS depth must be an integer >= 0, got {self.depth!r}")

    def to_dict(self) -> dict[str, Any]:
        """The profile as rosbag2 v9 writes it (key order as rosbag2)."""
        d = asdict(self)
        for key in ("deadline", "lifespan", "liveliness_lease_duration"):
            sec, nsec = d[key]
            d[key] = {"sec": int(sec), "nsec": int(nsec)}
        d["depth"] = int(d["depth"])
        return d


#: Small descriptions accepted by :func:`make_qos` and the recorder's ``add_topic``.
PRESETS = {
    "reliable": QosProfile(),
    "sensor_data": QosProfile(depth=5, reliability="best_effort"),
    "latched": QosProfile(depth=1, durability="transient_local"),
    "transient_local": QosProfile(depth=1, durability="transient_local"),
}


def make_qos(description: str | dict | QosProfile | None = None) -> QosProfile:
    """A profile from a preset name, a dict of fields, a profile, or ``None`` (reliable)."""
    if description is None:
        return PRESETS["reliable"]
    if isinstance(description, QosProfile):
        return description
    if isinstance(description, str):
        if description not in PRESETS:
            raise ValueError(
                f"unknown QoS preset '{description}'; use one of {', '.join(PRESETS)} or a dict"
            )
        return PRESETS[description]
    if isinstance(description, dict):
        fields = dict(description)
        for key in ("deadline", "lifespan", "liveliness_lease_duration"):
            if isinstance(fields.get(key), dict):
                fields[key] = (int(fields[key]["sec"]), int(fields[key]["nsec"]))
        unknown = set(fields) - set(QosProfile.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown QoS fields {sorted(unknown)}")
        return replace(QosProfile(), **fields)
    raise TypeError(f"cannot make a QoS profile from {type(description).__name__}")


def _scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def qos_profiles_yaml(profiles: list[QosProfile]) -> str:
    """The profiles as the YAML string rosbag2 puts in the MCAP channel metadata.

    The layout is yaml-cpp's block style: ``- history: keep_last\\n  depth: 10\\n ...``,
    nested durations indented by two more spaces, no trailing newline.
    """
    lines: list[str] = []
    for profile in profiles:
        first = True
        for key, value in profile.to_dict().items():
            lead = "- " if first else "  "
            first = False
            if isinstance(value, dict):
                lines.append(f"{lead}{key}:")
                lines.extend(f"    {k}: {_scalar(v)}" for k, v in value.items())
            else:
                lines.append(f"{lead}{key}: {_scalar(value)}")
    return "\n".join(lines)


def _policy(value: Any, names: tuple[str, ...], key: str) -> str:
    """A policy name from its v9 name or its v8 integer (rmw enum value)."""
    if isinstance(value, bool) or not isinstance(value, int | str):
        raise ValueError(f"QoS {key} {value!r} is neither a name nor an rmw enum value")
    if isinstance(value, int):
        if not 0 <= value < len(names):
            raise ValueError(f"QoS {key} value {value} is out of range 0..{len(names) - 1}")
        return names[value]
    return value.lower()


def parse_qos_yaml(text: str) -> list[QosProfile]:
    """Profiles from an ``offered_qos_profiles`` YAML string (bag version 8 or 9)."""
    items = yaml.safe_load(text) if text else []
    if not isinstance(items, list):
        raise ValueError(f"offered_qos_profiles is not a YAML sequence: {text[:80]!r}")
    out = []
    for item in items:
        fields = dict(item)
        for key, names in (
            ("history", HISTORY),
            ("reliability", RELIABILITY),
            ("durability", DURABILITY),
            ("liveliness", LIVELINESS),
        ):
            if key in fields:
                fields[key] = _policy(fields[key], names, key)
        out.append(make_qos(fields))
    return out

"""Typed, validated reading of YAML mappings into dataclass fields.

The reader lives in :mod:`tendon_grasp_ros.common.config_loader`, shared by every
configuration file of the package; this module re-exports it for the hardware layer. Each
getter takes the key and the range, so that every error names exactly where the bad value
is and what was expected, and :meth:`Section.done` refuses the keys no getter read.
"""

from __future__ import annotations

from tendon_grasp_ros.common.config_loader import (
    ConfigError,
    NumberLoader,
    Section,
    StrictLoader,
    load_yaml,
    load_yaml_mapping,
    range_text,
)

__all__ = [
    "ConfigError",
    "NumberLoader",
    "Section",
    "StrictLoader",
    "load_yaml",
    "load_yaml_mapping",
    "range_text",
]

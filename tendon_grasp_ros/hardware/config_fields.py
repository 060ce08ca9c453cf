"""Typed, validated reading of YAML mappings into dataclass fields.

Each reader takes the mapping, the key, the file name and the dotted prefix of the mapping, so
that every error names exactly where the bad value is and what was expected.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from tendon_grasp_ros.hardware.errors import ConfigError

_MISSING = object()


class NumberLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that reads every usual float spelling as a number.

    YAML 1.1 (PyYAML) makes a float only of a dotted mantissa with a signed exponent
    (``1.0e+12``) and leaves ``1.0e12`` or ``1e12`` a *string*; here all three are floats,
    as in YAML 1.2, so a value is validated as the number it was meant to be.
    """


#: Exponent forms YAML 1.1 misses: ``1e12``, ``1.0e12``, ``-2E-3``, ``.5e3``.
_EXPONENT_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$")
NumberLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", _EXPONENT_FLOAT, list("-+0123456789.")
)


def load_yaml_mapping(path: Path | str) -> dict[str, Any]:
    """Load a YAML file whose top level is a mapping; errors name the file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(str(path), "<file>", f"cannot be read ({err})") from err
    try:
        data = yaml.load(text, Loader=NumberLoader)  # a SafeLoader: no object tags
    except yaml.YAMLError as err:
        raise ConfigError(str(path), "<file>", f"is not valid YAML ({err})") from err
    if not isinstance(data, dict):
        raise ConfigError(str(path), "<top level>", "expected a mapping of keys to values")
    return data


class Section:
    """A mapping read from ``file`` at the dotted ``prefix``, with typed getters."""

    def __init__(self, data: Any, file: str, prefix: str = "") -> None:
        if not isinstance(data, Mapping):
            raise ConfigError(file, prefix or "<top level>", "expected a mapping of keys")
        self.data = data
        self.file = file
        self.prefix = prefix

    def key(self, name: str) -> str:
        """The dotted path of ``name`` in this section."""
        return f"{self.prefix}.{name}" if self.prefix else name

    def error(self, name: str, problem: str) -> ConfigError:
        """A :class:`ConfigError` for key ``name`` of this section."""
        return ConfigError(self.file, self.key(name), problem)

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        """The value of ``name``; missing keys without a default are an error."""
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            raise self.error(name, "is missing")
        return default

    def section(self, name: str) -> Section:
        """The nested mapping ``name``."""
        return Section(self.raw(name), self.file, self.key(name))

    def number(
        self,
        name: str,
        default: Any = _MISSING,
        *,
        minimum: float | None = None,
        maximum: float | None = None,
        exclusive_minimum: bool = False,
    ) -> float:
        """A finite float within ``[minimum, maximum]`` (or ``(minimum, ...`` if exclusive)."""
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f"expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(name, f"expected a finite number, got {value}")
        if minimum is not None:
            if exclusive_minimum and value <= minimum:
                raise self.error(name, f"expected a value > {minimum}, got {value}")
            if not exclusive_minimum and value < minimum:
                raise self.error(name, f"expected a value >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise self.error(name, f"expected a value <= {maximum}, got {value}")
        return value

    def integer(
        self,
        name: str,
        default: Any = _MISSING,
        *,
        minimum: int | None = None,
        maximum: int | None = None,
    ) -> int:
        """An integer within ``[minimum, maximum]``."""
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"expected an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.error(name, f"expected an integer >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise self.error(name, f"expected an integer <= {maximum}, got {value}")
        return value

    def string(self, name: str, default: Any = _MISSING, *, choices: Any = None) -> str:
        """A non-empty string, optionally one of ``choices``."""
        value = self.raw(name, default)
        if not isinstance(value, str) or not value:
            raise self.error(name, f"expected a non-empty string, got {value!r}")
        if choices is not None and value not in choices:
            raise self.error(name, f"expected one of {sorted(choices)}, got {value!r}")
        return value

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        """A YAML boolean (true/false)."""
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"expected true or false, got {value!r}")
        return value

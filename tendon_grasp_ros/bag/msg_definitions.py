"""ROS 2 message definitions and type hashes read from the ament share directories.

A rosbag2 MCAP file carries, for each message type, a ``ros2msg`` schema: the type's ``.msg``
text followed by the text of every type it depends on, recursively, each introduced by a
separator line and ``MSG: pkg/Name``. The files are read from
``<prefix>/share/<pkg>/msg/<Name>.msg``; no message package is imported. The RIHS01 type hash
(``topic_type_hash`` in the channel metadata, ``type_description_hash`` in ``metadata.yaml``)
is read from the ``<Name>.json`` type description installed beside the ``.msg`` file.

Why not rosbags' typestore (``generate_msgdef``, ``hash_rihs01``), which the reader uses to
decode: its definitions are generated from the parsed types, the ``.msg`` text without its
comments (12 characters for ``std_msgs/msg/String`` where rosbag2 writes the file's 263),
so a bag would carry schemas no rosbag2 recording has; and its store knows only the
message packages it bundles, where the installed files cover any package on the ament
path. Its hashes are the check: ``test/bag/test_msg_definitions.py`` compares every recorded
type's hash with rosbags' and the schemas with those of a bag rosbag2 wrote.
"""

from __future__ import annotations

import json
import os
import re
import sys
from functools import lru_cache
from pathlib import Path

#: The line rosbag2 puts between the definitions of a schema's types.
SEPARATOR = "=" * 80

#: Built-in field types of the ROS 2 interface definition language.
_INTS = (f"{sign}int{bits}" for sign in ("", "u") for bits in (8, 16, 32, 64))
PRIMITIVES = frozenset(("bool", "byte", "char", "float32", "float64", "string", "wstring", *_INTS))

_TYPE_NAME = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:msg/)?([A-Za-z][A-Za-z0-9_]*)$")


def split_type_name(type_name: str) -> tuple[str, str]:
    """``'sensor_msgs/msg/JointState'`` (or ``'sensor_msgs/JointState'``) -> (package, name)."""
    match = _TYPE_NAME.match(type_name.strip())
    if match is None:
        raise ValueError(
            f"message type '{type_name}' is not of the form 'package/msg/Name'; "
            "give e.g. 'sensor_msgs/msg/JointState'"
        )
    return match.group(1), match.group(2)


def ament_prefixes() -> list[Path]:
    """Where message packages are looked for: each prefix of ``$AMENT_PREFIX_PATH``, then
    this interpreter's own prefix (``sys.prefix``: the ROS wheels of a venv install their
    ``share/`` there), so a node started without the environment script finds them too."""
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    own = Path(sys.prefix)
    return prefixes if own in prefixes else [*prefixes, own]


def share_directory(package: str) -> Path:
    """The ament share directory of ``package``: ``<prefix>/share/<package>`` of the first of
    :func:`ament_prefixes` that has it (what ament_index finds, and the venv's own).

    Raises
    ------
    LookupError
        One line naming the prefixes looked in and the fix.
    """
    if os.environ.get("AMENT_PREFIX_PATH"):
        try:
            from ament_index_python.packages import get_package_share_directory

            return Path(get_package_share_directory(package))
        except Exception:  # not importable, or PackageNotFoundError: the prefixes below
            pass
    prefixes = ament_prefixes()
    for prefix in prefixes:
        path = prefix / "share" / package
        if path.is_dir():
            return path
    raise LookupError(
        f"message package '{package}' is not installed in any ament prefix (looked in "
        f"{', '.join(map(str, prefixes))}); install it, or source the ROS environment "
        "(AMENT_PREFIX_PATH: scripts/env.sh in a checkout)"
    )


def _msg_file(package: str, name: str, suffix: str) -> Path:
    path = share_directory(package) / "msg" / f"{name}{suffix}"
    if not path.is_file():
        raise LookupError(f"{path} does not exist: is '{package}/msg/{name}' a message type?")
    return path


@lru_cache(maxsize=256)
def msg_text(type_name: str) -> str:
    """The text of the ``.msg`` file of ``type_name``."""
    return _msg_file(*split_type_name(type_name), ".msg").read_text()


def field_types(text: str, package: str) -> list[str]:
    """Fully qualified names ('pkg/Name') of the non-primitive field types of a .msg text."""
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2 or "=" in parts[1]:  # constants are primitive
            continue
        base = re.sub(r"\[.*\]$", "", parts[0])
        base = re.sub(r"<=\d+$", "", base)
        if base in PRIMITIVES:
            continue
        if "/" not in base:
            base = "std_msgs/Header" if base == "Header" else f"{package}/{base}"
        pkg, name = split_type_name(base)
        out.append(f"{pkg}/{name}")
    return out


@lru_cache(maxsize=256)
def message_definition(type_name: str) -> str:
    """The rosbag2 ``ros2msg`` schema text of ``type_name`` with all its dependencies.

    Dependencies appear depth-first in field order, each once, as rosbag2 writes them.
    """
    package, name = split_type_name(type_name)
    parts = [msg_text(type_name)]
    seen: set[str] = set()

    def visit(pkg: str, text: str) -> None:
        for dep in field_types(text, pkg):
            if dep in seen:
                continue
            seen.add(dep)
            dep_pkg, dep_name = split_type_name(dep)
            dep_text = msg_text(f"{dep_pkg}/msg/{dep_name}")
            parts.append(f"MSG: {dep}\n{dep_text}")
            visit(dep_pkg, dep_text)

    seen.add(f"{package}/{name}")
    visit(package, parts[0])
    return f"\n{SEPARATOR}\n".join(p if p.endswith("\n") else p + "\n" for p in parts)


@lru_cache(maxsize=256)
def type_hash(type_name: str) -> str:
    """The RIHS01 type description hash of ``type_name`` ('' if none is installed)."""
    package, name = split_type_name(type_name)
    try:
        data = json.loads(_msg_file(package, name, ".json").read_text())
    except LookupError:
        return ""
    full = f"{package}/msg/{name}"
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == full:
            return str(entry["hash_string"])
    return ""


def normalize_type_name(type_name: str) -> str:
    """'pkg/Name' or 'pkg/msg/Name' -> 'pkg/msg/Name'."""
    package, name = split_type_name(type_name)
    return f"{package}/msg/{name}"

"""Check ROS params files against the nodes' parameter tables before rclpy reads them.

rclpy parses a ``--params-file`` in ``rclpy.init`` and checks its values only when a node
declares them: a bad file ends in ``RCLError: Couldn't parse params file`` or an
``InvalidParameterValueException`` traceback, neither naming the file. Here each file is
read with the package's strict YAML loader (:mod:`tendon_grasp_ros.common.config_loader`)
and every parameter of a node this package knows (``tension_controller``, ``jr3_node``,
``theory_node``, ``experiment_node``, ``sim_rig``, ``replay_node``) is checked against the
node's table (:mod:`~tendon_grasp_ros.nodes.params`, which imports no node): its type
(a double is written with a dot: ``100.0``), its range, its choices, finite numbers, and a
name the node declares (unknown names with a did-you-mean). Sections ``<node>:``,
``/<node>:``, ``/<ns>/<node>:``, nested namespaces and the wildcards ``/**:`` / ``/*:`` are
understood. Then the node's own consistency checks run on the values the file gives (the
rig config it names loads, tendon names and channels match, the PI settings are within the
rig's limits), so a refused file is one :class:`ConfigError` naming the file, the parameter
(``tension_controller.ros__parameters.rate_hz``), the value and what is expected.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import yaml

from tendon_grasp_ros.common.config_loader import ConfigError, load_yaml_mapping
from tendon_grasp_ros.common.errors import TendonGraspError
from tendon_grasp_ros.nodes.params import (
    NODE_TABLES,
    STANDARD_PARAMS,
    STANDARD_PREFIXES,
    NodeTable,
    Param,
    known_nodes,
    node_tables,
)

__all__ = [
    "STANDARD_PARAMS",
    "NodeTable",
    "check_param_overrides",
    "check_params_args",
    "check_params_file",
    "known_nodes",
    "node_tables",
    "param_overrides",
    "params_files",
]


class _Refused(TendonGraspError):
    """A node check refused ``(param, message)``."""


def _refuse(name: str, message: str) -> None:
    raise _Refused(name, message)


# --------------------------------------------------------------------------- values


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    if isinstance(value, str):
        return "str"
    if isinstance(value, list):
        return "list"
    return type(value).__name__


_WORDS = {
    "bool": "true or false",
    "int": "an integer",
    "float": "a floating-point number (with a dot: 100.0, not 100)",
    "str": "a string (quoted if it looks like a number)",
}


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _check_value(p: Param, value: Any, choices: Sequence[str] | None, non_empty: bool) -> str:
    """Why ``value`` is refused for parameter ``p`` ("" if it is fine)."""
    want = _kind(p.default)
    if want == "list":
        inner = _kind(p.default[0]) if p.default else "str"
        what = {
            "str": "a list of one or more strings",
            "int": "a list of one or more integers",
            "float": "a list of one or more floating-point numbers (100.0, not 100)",
            "bool": "a list of one or more true/false",
        }[inner]
        if not isinstance(value, list) or not value:
            return f"expected {what}, got {_show(value)}"
        for i, v in enumerate(value):
            if _kind(v) != inner:
                return f"[{i}] is {_show(v)}; expected {what}"
            if inner == "float" and not math.isfinite(v):
                return f"[{i}] is {v}; expected {what}, each finite"
        return ""
    if _kind(value) != want:
        return f"expected {_WORDS[want]}, got {_show(value)}"
    if want == "float" and not math.isfinite(value):
        return f"expected a finite number, got {value}"
    if want in ("int", "float") and p.low is not None:
        lo, hi = p.low, p.high
        if not lo <= value <= hi:
            return f"expected a value in [{lo:g}, {hi:g}], got {value:g}"
    if want == "str":
        if choices is not None and value not in choices:
            close = difflib.get_close_matches(value, [c for c in choices if c], n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            shown = ", ".join(repr(c) for c in choices)
            return f"expected one of {shown}, got {value!r}{hint}"
        if non_empty and not value:
            return "expected a non-empty string, got ''"
    return ""


# --------------------------------------------------------------------------- the file


def _flatten(params: Mapping, prefix: str = "") -> Iterable[tuple[str, Any]]:
    """Nested parameter mappings as dotted names (``qos_overrides./topic.depth``)."""
    for name, value in params.items():
        full = f"{prefix}{name}"
        if isinstance(value, Mapping):
            yield from _flatten(value, f"{full}.")
        else:
            yield full, value


def _sections(data: Mapping, file: str, path: tuple[str, ...] = ()):
    """``(node path, key path, parameters)`` of every ``ros__parameters`` of the file."""
    for key, value in data.items():
        here = (*path, str(key))
        if key == "ros__parameters":
            if not isinstance(value, Mapping):
                raise ConfigError(
                    file, ".".join(here), f"is {_show(value)}, not a mapping",
                    "parameter names mapped to values",
                )  # fmt: skip
            yield path, ".".join(here), value
        elif isinstance(value, Mapping):
            yield from _sections(value, file, here)
        else:
            raise ConfigError(
                file,
                ".".join(here),
                f"is {_show(value)} outside any ros__parameters",
                "<node>: {ros__parameters: {name: value}} (or '/**:' for every node)",
            )


def _node_name(path: tuple[str, ...]) -> str:
    parts = [p for seg in path for p in seg.split("/") if p]
    return parts[-1] if parts else ""


def check_params_file(file: str, nodes: Sequence[str] | None = None) -> dict[str, dict]:
    """Check the params file ``file`` for the package's nodes; returns node -> its values.

    ``nodes``: the nodes of the process that reads the file (default: every node the
    package knows); a wildcard section (``/**``, as ``ros2 launch`` writes a node's
    parameters) applies to each of them, and is left to the process when none of its nodes
    has a table here. A section for a node the package does not know
    is left to that node, unless its name is close to a known one (a typo: refused with a
    did-you-mean).

    Raises
    ------
    ConfigError
        Naming the file, ``<node>.ros__parameters.<param>``, the value and what is expected.
    """
    tables = NODE_TABLES
    mine = list(nodes) if nodes is not None else list(tables)
    data = load_yaml_mapping(file)
    given: dict[str, dict[str, Any]] = {}
    found = False
    for path, key, params in _sections(data, file):
        found = True
        node = _node_name(path)
        if not node:
            raise ConfigError(file, key, "is not under a node name", "<node>: ros__parameters")
        wildcard = "*" in node
        if wildcard:
            targets = [n for n in mine if n in tables]
            if not targets:
                continue  # none of the process's nodes has a table here: the nodes' own
        elif node in tables:
            targets = [node]
        else:
            close = difflib.get_close_matches(node, list(tables), n=1, cutoff=0.75)
            if close:
                raise ConfigError(
                    file,
                    ".".join(path),
                    f"names node {node!r}, which is not a node of this package; did you mean "
                    f"'{close[0]}'?",
                    "a node name: " + ", ".join(tables),
                )
            continue  # another node's section
        for name, value in _flatten(params):
            pkey = f"{key}.{name}"
            if name.startswith(STANDARD_PREFIXES):
                continue
            owners = [t for t in (tables[n] for n in targets) if t.param(name) is not None]
            if not owners:
                # a wildcard section is shared by every node: a parameter another node of
                # the package declares is that node's; only names no node knows are refused
                scope = list(tables) if wildcard else targets
                if wildcard and any(tables[n].param(name) for n in scope):
                    continue
                known = sorted({n for t in scope for n in tables[t].names})
                close = difflib.get_close_matches(name, known, n=1)
                hint = f"did you mean '{close[0]}'? " if close else ""
                raise ConfigError(
                    file,
                    pkey,
                    f"is not a parameter of {', '.join(scope)}; {hint}known: " + ", ".join(known),
                    "only declared parameters (check the spelling)",
                )
            for t in owners:
                p = t.param(name)
                why = _check_value(p, value, t.choices.get(name), name in t.non_empty)
                if why:
                    raise ConfigError(file, pkey, f"{why} ({p.description})")
                given.setdefault(t.node, {})[name] = (value, pkey)
    if not found:
        raise ConfigError(
            file, "<top level>", "has no ros__parameters", "<node>: {ros__parameters: {...}}"
        )
    out = {}
    for node, params in given.items():
        table = tables[node]
        values = {p.name: p.default for p in table.params}
        values.update({name: v for name, (v, _) in params.items()})
        if table.check is not None:
            try:
                table.check(values, _refuse)
            except _Refused as refused:
                name, message = refused.args
                key, value = f"{node}.ros__parameters.{name}", values.get(name)
                if name in params:
                    value, key = params[name]
                raise ConfigError(file, key, f"{_show(value)}: {message}") from None
        out[node] = values
    return out


def _ros_args(argv: Sequence[str], flags: tuple[str, ...]) -> list[str]:
    """The values of ``flags`` (``--params-file``, ``-p``) inside the ``--ros-args`` blocks
    of ``argv``."""
    values, in_ros, it = [], False, iter(argv)
    for arg in it:
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--":
            in_ros = False
        elif in_ros and arg in flags:
            value = next(it, None)
            if value is not None:
                values.append(value)
    return values


def params_files(argv: Sequence[str]) -> list[str]:
    """The ``--params-file`` arguments inside the ``--ros-args`` blocks of ``argv``."""
    return _ros_args(argv, ("--params-file",))


def param_overrides(argv: Sequence[str]) -> list[tuple[str | None, str, str]]:
    """The ``-p [node:]name:=value`` arguments inside the ``--ros-args`` blocks of ``argv``,
    as (node or None, name, value text)."""
    out = []
    for text in _ros_args(argv, ("-p", "--param")):
        if ":=" in text:
            target, value = text.split(":=", 1)
            node, _, name = target.rpartition(":")
            out.append((node.lstrip("/") or None, name, value))
    return out


def check_param_overrides(argv: Sequence[str], nodes: Sequence[str] | None = None) -> None:
    """Check every ``-p`` override of ``argv`` that a node of this process declares, as a
    params file is checked (type, range, choices, finite), before rclpy sees it.

    Raises
    ------
    ConfigError
        Naming the command line's ``-p name:=value``, and what is expected.
    """
    tables = NODE_TABLES
    mine = [n for n in (nodes if nodes is not None else tables) if n in tables]
    for node, name, text in param_overrides(argv):
        if name.startswith(STANDARD_PREFIXES):
            continue
        try:
            value = yaml.safe_load(text) if text.strip() else ""
        except yaml.YAMLError:
            value = text  # rcl takes it as a string
        targets = [node] if node in tables else ([] if node else mine)
        arg = f"-p {node + ':' if node else ''}{name}:={text}"
        for n in targets:
            p = tables[n].param(name)
            if p is None:
                if node is None and len(mine) > 1:
                    continue  # another node of the process may declare it
                known = tables[n].names
                close = difflib.get_close_matches(name, known, n=1)
                hint = f"did you mean '{close[0]}'? " if close else ""
                raise ConfigError(
                    "the command line", arg,
                    f"is not a parameter of {n}; {hint}known: " + ", ".join(known),
                )  # fmt: skip
            why = _check_value(p, value, tables[n].choices.get(name), name in tables[n].non_empty)
            if why:
                raise ConfigError("the command line", arg, f"{why} ({p.description})")


def check_params_args(argv: Sequence[str], nodes: Sequence[str] | None = None) -> None:
    """:func:`check_params_file` of every params file in ``argv``, then
    :func:`check_param_overrides` of its ``-p`` arguments, for ``nodes``."""
    for file in params_files(argv):
        check_params_file(file, nodes)
    check_param_overrides(argv, nodes)

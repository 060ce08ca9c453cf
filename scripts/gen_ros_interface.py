"""Generate docs/ros-interface.md: every node's topics, services and parameters, from the code.

The parameters come from each node's parameter table (what the node declares and what
params files are checked against), the topics and services from the nodes' interface table
(``tendon_grasp_ros/nodes/interface.py``, which ``test/nodes/test_ros_interface_doc.py`` holds to
the nodes' own calls), the QoS from the profiles the nodes use
(``tendon_grasp_ros/nodes/ros_common.py``). Nothing is started: no ROS graph is needed.

Usage::

    python scripts/gen_ros_interface.py           # write docs/ros-interface.md
    python scripts/gen_ros_interface.py --check   # exit 1 if the file is not what it makes
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

PAGE = ROOT / "docs" / "ros-interface.md"
COMMAND = "python scripts/gen_ros_interface.py"


# --------------------------------------------------------------------------- accessors
# The three places the page is read from. A table that moves (each node's parameter table
# next to its node, say) changes only its accessor here.


def parameter_tables() -> Mapping[str, Any]:
    """Node name -> its parameter table: ``.params`` (rows of ``nodes.params.Param``),
    ``.choices`` (string parameter -> its values) and ``.non_empty`` (strings that must
    not be empty)."""
    from tendon_grasp_ros.nodes.params import node_tables

    return node_tables()


def node_interfaces() -> Mapping[str, Any]:
    """Node name -> its ``NodeInterface`` (topics, services, clients)."""
    from tendon_grasp_ros.nodes.interface import interfaces

    return interfaces()


def standard_parameters() -> tuple:
    """The parameters rclpy declares on every node."""
    from tendon_grasp_ros.nodes.params import STANDARD_PARAMS

    return STANDARD_PARAMS


def qos_profiles() -> dict[str, tuple[Any, str]]:
    """Name -> (profile, its ``#:`` comment) of every QoS profile in ``ros_common``."""
    from rclpy.qos import QoSProfile

    from tendon_grasp_ros.nodes import ros_common

    comments = _constant_comments(Path(ros_common.__file__))
    return {
        name: (value, comments.get(name, ""))
        for name, value in vars(ros_common).items()
        if isinstance(value, QoSProfile) and name.isupper()
    }


def _constant_comments(path: Path) -> dict[str, str]:
    """Module-level ``NAME = ...`` -> the ``#:`` comment lines right above it."""
    lines = path.read_text().splitlines()
    out = {}
    for node in ast.parse("\n".join(lines)).body:
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name):
            k, said = node.lineno - 2, []
            while k >= 0 and lines[k].startswith("#:"):
                said.insert(0, lines[k][2:].strip())
                k -= 1
            if said:
                out[node.targets[0].id] = " ".join(said).replace("``", "`")
    return out


# --------------------------------------------------------------------------- values


def _cell(text: str) -> str:
    """Text safe in a Markdown table cell."""
    return " ".join(str(text).split()).replace("|", "\\|")


def _num(x: float) -> str:
    if float(x).is_integer() and abs(x) < 1e10:
        return str(int(x))
    return f"{x:g}"


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"' if v == "" else v
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, list):
        return "[" + ", ".join('""' if x == "" else _value(x) for x in v) + "]"
    return str(v)


def type_of(default: Any) -> str:
    """The ROS parameter type of a default."""
    kinds = {bool: "bool", int: "integer", float: "double", str: "string"}
    if isinstance(default, list):
        inner = type(default[0]) if default else str
        return f"{kinds[inner]}[]"
    return kinds[type(default)]


#: Units by the name's suffix (the package names its SI units in its keys), longest first.
SUFFIX_UNITS = (
    ("_a_per_n_s", "A/(N·s)"),
    ("_nm_per_a", "N·m/A"),
    ("_m_per_n", "m/N"),
    ("_a_per_n", "A/N"),
    ("_hz", "Hz"),
    ("_s", "s"),
    ("_n", "N"),
    ("_a", "A"),
    ("_m", "m"),
)
#: Units a name does not carry.
NAMED_UNITS = {
    "fault_external_wrench": "N, N·m",
    "liveness_periods": "control periods",
    "max_steps": "steps",
}


def unit_of(name: str) -> str:
    if name in NAMED_UNITS:
        return NAMED_UNITS[name]
    if name.endswith(("_fraction", "_probability")):
        return "1"
    for suffix, unit in SUFFIX_UNITS:
        if name.endswith(suffix):
            return unit
    return ""


def range_of(p: Any, table: Any) -> str:
    """The values a parameter takes, as its table checks them."""
    if p.name in table.choices:
        return "one of " + ", ".join(f"`{c}`" if c else '`""`' for c in table.choices[p.name])
    if p.low is not None:
        return f"[{_num(p.low)}, {_num(p.high)}]"
    if p.name in table.non_empty:
        return "not empty"
    return ""


def qos_text(name: str, profiles: Mapping[str, tuple[Any, str]]) -> str:
    """A QoS as the interface table names it, with its policies."""
    if name in profiles:
        return f"`{name}`: {policies(profiles[name][0])}"
    if name.startswith("depth "):
        return f"reliable, keep last {name.split()[1]}, volatile"
    if name == "services default":
        from rclpy.qos import qos_profile_services_default

        return policies(qos_profile_services_default)
    return name


def policies(profile: Any) -> str:
    history = profile.history.name.lower()
    kept = "keep all" if history == "keep_all" else f"keep last {profile.depth}"
    return f"{profile.reliability.name.lower()}, {kept}, {profile.durability.name.lower()}"


# --------------------------------------------------------------------------- the page

INTRO = """\
# ROS interface

<!-- Generated from the code by `{command}`; do not edit by hand: run it again. -->

Every node of the package: what it publishes and subscribes to, the services it offers and
calls, and its parameters. `{command}` writes this page from the nodes' parameter tables
(`tendon_grasp_ros/nodes/params.py`, `node_tables()`), their interface table
(`tendon_grasp_ros/nodes/interface.py`) and the QoS profiles of
`tendon_grasp_ros/nodes/ros_common.py`; `test/nodes/test_ros_interface_doc.py` fails when the page
is not what the code makes, and when the interface table is not what the nodes create.

SI units throughout; stamps are the sample times. `~/name` is a name under the node's own:
`/tension_controller/enable`. A latched topic (`LATCHED_QOS`) gives its last message to a
late subscriber of the same durability: `ros2 topic echo --qos-reliability reliable
--qos-durability transient_local /tension_controller/state`. `ros2 topic echo` cuts strings
after 128 characters; `--full-length` shows a long state whole.

Parameters: `ros2 param describe` shows each one's description and range; a read-only one is
set at start (a params file, `-p name:=value`), a writable one also with `ros2 param set`.
Every value is checked before rclpy reads it (type, range, choices, finite numbers); a
refused one ends the node with one line naming it and status 2. Every node also has rclpy's
{standard}. Unit 1: a fraction.
"""


def render() -> str:
    """The page, from the code."""
    tables = parameter_tables()
    nodes = node_interfaces()
    profiles = qos_profiles()
    standard = ", ".join(
        f"`{p.name}` ({type_of(p.default)}, default {_value(p.default)})"
        for p in standard_parameters()
    )
    out = [INTRO.format(command=COMMAND, standard=standard)]
    out.append("| node | executables | topics | services | parameters |")
    out.append("|---|---|---|---|---|")
    for name, node in nodes.items():
        topics = sum(e.kind in ("publishes", "subscribes") for e in node.endpoints)
        services = sum(e.kind in ("serves", "calls") for e in node.endpoints)
        params = len(tables[name].params) if name in tables else 0
        exes = ", ".join(f"`{x}`" for x in node.executables)
        out.append(f"| [`{name}`](#{name}) | {exes} | {topics} | {services} | {params} |")
    for name, node in nodes.items():
        out += ["", *node_section(node, tables.get(name), profiles)]
    out += ["", "## QoS profiles", ""]
    out.append("The profiles the nodes use (`tendon_grasp_ros/nodes/ros_common.py`).")
    out += ["", "| profile | policies | why |", "|---|---|---|"]
    for name, (profile, said) in profiles.items():
        out.append(f"| `{name}` | {policies(profile)} | {_cell(said)} |")
    return "\n".join(out) + "\n"


RULE = "|---|---|---|---|---|"


def node_section(node: Any, table: Any, profiles: Mapping) -> list[str]:
    out = [f"## {node.node}", "", _cell(node.summary), ""]
    exes = ", ".join(f"`{x}`" for x in node.executables)
    modules = ", ".join(f"`{m}`" for m in node.modules)
    out.append(f"Runs in: {exes} (code: {modules}).")
    if node.lifecycle:
        out += [
            "",
            "A managed (lifecycle) node: rclpy's lifecycle services `~/change_state`,"
            " `~/get_state`, `~/get_available_states`, `~/get_available_transitions`,"
            " `~/get_transition_graph` and the topic `~/transition_event`; `autostart`"
            " configures and activates it at start.",
        ]
    topics = [e for e in node.endpoints if e.kind in ("publishes", "subscribes")]
    services = [e for e in node.endpoints if e.kind in ("serves", "calls")]
    if topics:
        out += ["", "### Topics", "", "| topic | | type | QoS | content |", RULE]
        for e in topics:
            via = f" (through `{e.via}`)" if e.via else ""
            out.append(
                f"| `{e.name}` | {e.kind}{via} | `{e.type}` | {_cell(qos_text(e.qos, profiles))}"
                f" | {_cell(e.content)} |"
            )
    if services:
        out += ["", "### Services", "", "| service | | type | QoS | what |", RULE]
        for e in services:
            out.append(
                f"| `{e.name}` | {e.kind} | `{e.type}` | {_cell(qos_text(e.qos, profiles))}"
                f" | {_cell(e.content)} |"
            )
    if table is not None and table.params:
        out += [
            "",
            "### Parameters",
            "",
            "| parameter | type | default | range | unit | at run time | description |",
            "|---|---|---|---|---|---|---|",
        ]
        for p in table.params:
            when = "read-only" if p.read_only else "writable"
            out.append(
                f"| `{p.name}` | {type_of(p.default)} | `{_value(p.default)}` |"
                f" {_cell(range_of(p, table))} | {unit_of(p.name)} | {when} |"
                f" {_cell(p.description)} |"
            )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--check", action="store_true", help="exit 1 if docs/ros-interface.md is out of date"
    )
    args = parser.parse_args(argv)
    text = render()
    if args.check:
        if not PAGE.is_file() or PAGE.read_text() != text:
            print(f"{PAGE.relative_to(ROOT)} is out of date: run `{COMMAND}`", file=sys.stderr)
            return 1
        return 0
    PAGE.write_text(text)
    print(f"wrote {PAGE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

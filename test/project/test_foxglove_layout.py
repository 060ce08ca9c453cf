"""foxglove/grasp_trial_layout.json, the trial's view in Foxglove or Lichtblick: what
``scripts/gen_foxglove_layout.py`` makes, one tree of known panels, and every topic and
message path of its panels a field of a topic the package declares (unit tier) and of a
topic recorded in a trial bag of each engine (rig tier: a short trial on each).

Two topics of the layout may not be published yet: the measured set's marker and its
running quality (:data:`PENDING`). Each is checked like any other as soon as the package's
topic table (``nodes/interface.py``) declares it or a bag holds it; until then its paths
are left out of the checks, and nothing else may be.
"""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LAYOUT = ROOT / "foxglove" / "grasp_trial_layout.json"
#: Topics of the layout that the package may not declare yet, with their types.
PENDING = {
    "/experiment/measured_set_marker": "visualization_msgs/msg/MarkerArray",
    "/experiment/measured_quality": "std_msgs/msg/Float64MultiArray",
}
#: The classic layout's panel types this layout uses.
PANEL_TYPES = {
    "3D",
    "Plot",
    "StateTransitions",
    "DiagnosticSummary",
    "DiagnosticStatusPanel",
    "RawMessages",
    "Tab",
}
NUMBERS = {f"{s}int{b}" for s in ("", "u") for b in (8, 16, 32, 64)} | {"float32", "float64"}
SCRIPT_PREFIX = "/studio_script/"


def generator():
    path = ROOT / "scripts" / "gen_foxglove_layout.py"
    spec = importlib.util.spec_from_file_location("gen_foxglove_layout", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def layout() -> dict:
    return json.loads(LAYOUT.read_text())


def tree_ids(node) -> list[str]:
    """The panel ids of a split tree (a panel id, or first/second)."""
    if isinstance(node, str):
        return [node]
    return tree_ids(node["first"]) + tree_ids(node["second"])


def references(data: dict) -> list[tuple[str, str, str]]:
    """``(panel id, kind, topic or message path)`` of every panel: ``number`` a Plot
    series, ``state`` a state-transition path, ``raw`` a raw-message path, ``marker`` a 3-D
    topic, ``diagnostics`` a diagnostics panel's topic."""
    out = []
    for pid, cfg in data["configById"].items():
        kind = pid.split("!")[0]
        if kind == "Plot":
            out += [(pid, "number", p["value"]) for p in cfg["paths"]]
        elif kind == "StateTransitions":
            out += [(pid, "state", p["value"]) for p in cfg["paths"]]
        elif kind == "RawMessages":
            out.append((pid, "raw", cfg["topicPath"]))
        elif kind == "3D":
            out += [(pid, "marker", topic) for topic in cfg["topics"]]
        elif kind in ("DiagnosticSummary", "DiagnosticStatusPanel"):
            out.append((pid, "diagnostics", cfg["topicToRender"]))
    return out


_TOKEN = re.compile(r"\.([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


def split_path(path: str) -> tuple[str, list[str | int]]:
    """``/a/b.c[2].d`` -> (``/a/b``, ['c', 2, 'd']): the layout's paths are fields and
    indices only (no slices, filters or variables)."""
    topic = path.split(".", 1)[0].split("[", 1)[0]
    rest = path[len(topic) :]
    tokens, pos = [], 0
    for m in _TOKEN.finditer(rest):
        assert m.start() == pos, f"{path}: not a plain field path at {rest[pos:]!r}"
        tokens.append(m.group(1) if m.group(1) else int(m.group(2)))
        pos = m.end()
    assert pos == len(rest), f"{path}: not a plain field path at {rest[pos:]!r}"
    return topic, tokens


def leaf_type(type_name: str, tokens: list) -> str:
    """The type the field path ``tokens`` of a ``type_name`` message ends at (a primitive
    name, or a message type), from the message definitions; AssertionError if no such
    field."""
    from rosbags.typesys import Stores, get_typestore
    from rosbags.typesys.store import Nodetype

    store = get_typestore(Stores.ROS2_JAZZY)
    node = (Nodetype.NAME, type_name)
    for tok in tokens:
        if isinstance(tok, int):
            assert node[0] in (Nodetype.SEQUENCE, Nodetype.ARRAY), (type_name, tokens, tok)
            node = node[1][0]
            continue
        assert node[0] == Nodetype.NAME, f"{type_name}: .{tok} of a {node}"
        fields = dict(store.fielddefs[node[1]][1])
        assert tok in fields, f"{type_name}: {node[1]} has no field {tok} ({sorted(fields)})"
        node = fields[tok]
    if node[0] == Nodetype.BASE:
        return node[1][0]
    if node[0] == Nodetype.NAME:
        return node[1]
    return "sequence"


def script_outputs(data: dict) -> dict[str, tuple[list[str], str]]:
    """The layout's user scripts: output topic -> (input topics, source)."""
    out = {}
    for script in data["userNodes"].values():
        src = script["sourceCode"]
        output = re.search(r'export const output = "([^"]+)"', src).group(1)
        inputs = json.loads(re.search(r"export const inputs = (\[[^\]]*\])", src).group(1))
        out[output] = (inputs, src)
    return out


def check_kind(kind: str, leaf: str, path: str) -> None:
    if kind == "number":
        assert leaf in NUMBERS, f"{path}: a plot of {leaf}, not a number"
    elif kind == "state":
        assert leaf in NUMBERS | {"string", "bool"}, f"{path}: states of {leaf}"
    elif kind == "marker":
        assert leaf in ("visualization_msgs/msg/MarkerArray", "visualization_msgs/msg/Marker")
    elif kind == "diagnostics":
        assert leaf == "diagnostic_msgs/msg/DiagnosticArray", path


def declared_topics() -> list[tuple[re.Pattern, str]]:
    """The package's topic table (``nodes/interface.py``): a pattern of each topic name
    (``<grasp>``: a grasp, ``<k>``: a finger number) and its type."""
    from tendon_grasp_ros.nodes.interface import NODES

    out = []
    for node in NODES:
        for e in node.endpoints:
            if e.kind in ("publishes", "subscribes") and "/" in e.type:
                pattern = re.escape(e.name).replace("<grasp>", "[^/]+").replace("<k>", r"\d+")
                out.append((re.compile(pattern + "$"), e.type))
    return out


def declared_type(topic: str, table) -> str | None:
    types = {t for pattern, t in table if pattern.match(topic)}
    assert len(types) <= 1, (topic, types)
    return types.pop() if types else None


# ---------------------------------------------------------------------------------- unit


def test_the_layout_is_what_the_script_makes() -> None:
    gen = generator()
    assert gen.PAGE == LAYOUT
    assert LAYOUT.read_text() == gen.render(), f"stale: run `{gen.COMMAND}` and commit it"


def test_the_layout_is_one_tree_of_known_panels() -> None:
    data = layout()
    assert set(data) >= {"configById", "globalVariables", "userNodes", "layout"}
    panels = data["configById"]
    assert {pid.split("!")[0] for pid in panels} <= PANEL_TYPES
    placed = tree_ids(data["layout"])
    for pid in list(placed):
        if pid.startswith("Tab!"):
            for tab in panels[pid]["tabs"]:
                placed += tree_ids(tab["layout"])
    assert sorted(placed) == sorted(panels), "every panel placed once, and only panels"
    kinds = {kind for _, kind, _ in references(data)}
    assert kinds == {"number", "state", "raw", "marker", "diagnostics"}
    threed = next(cfg for pid, cfg in panels.items() if pid.startswith("3D!"))
    assert threed["followTf"] == "jr3_sensor"


def test_the_layout_shows_what_the_operator_needs() -> None:
    """Tension against set-point per tendon, the JR3 wrench, the phase, both force sets,
    the running quality ratio and the diagnostics."""
    paths = {path for _, _, path in references(layout())}
    for i in range(12):
        assert {f"/tendons/tension.effort[{i}]", f"/tendons/setpoint.effort[{i}]"} <= paths
    for part in ("force", "torque"):
        assert {f"/jr3/wrench.wrench.{part}.{a}" for a in "xyz"} <= paths
    assert "/experiment/phase.data" in paths
    assert {"/theory/grasp_1/force_set_marker", "/experiment/measured_set_marker"} <= paths
    assert "/experiment/measured_quality.data[2]" in paths
    assert "/diagnostics" in paths


def test_every_path_is_a_field_of_a_topic_the_package_declares() -> None:
    data = layout()
    table = declared_topics()
    scripts = script_outputs(data)
    left_out = set()
    for pid, kind, path in references(data):
        topic, tokens = split_path(path)
        if topic.startswith(SCRIPT_PREFIX):
            inputs, src = scripts[topic]
            assert all(declared_type(t, table) for t in inputs), (pid, inputs)
            assert len(tokens) == 1 and re.search(rf"\b{tokens[0]}: ", src), (pid, path)
            continue
        type_name = declared_type(topic, table)
        if type_name is None and topic in PENDING:
            left_out.add(topic)  # not declared yet: nothing to check it against
            continue
        assert type_name is not None, f"{pid}: {topic} is not a topic of the package"
        if topic in PENDING:
            assert type_name == PENDING[topic], (topic, type_name)
        check_kind(kind, leaf_type(type_name, tokens), path)
    assert left_out <= set(PENDING)


def test_a_path_that_is_no_field_is_refused() -> None:
    with pytest.raises(AssertionError, match="no field"):
        leaf_type("sensor_msgs/msg/JointState", ["efort", 0])
    with pytest.raises(AssertionError):
        split_path("/tendons/tension.effort[:]")
    assert split_path("/jr3/wrench.wrench.force.x") == ("/jr3/wrench", ["wrench", "force", "x"])
    assert leaf_type("std_msgs/msg/Float64MultiArray", ["data", 2]) == "float64"


# ---------------------------------------------------------------------------------- rig


ENGINES = ("lockstep", "nodes")


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    """A short trial (12 steps, short phases) on each engine: its bag."""
    from trial_config import CLOCK_LAG_LIMIT_S, PHASES, REAL_TIME_FACTOR, SETTLE_S

    from tendon_grasp_ros.bag.reader import read_bag
    from tendon_grasp_ros.experiment.request import TrialRequest
    from tendon_grasp_ros.trial_processes.trial import run_trial

    tmp = tmp_path_factory.mktemp("layout")
    out = {}
    for engine in ENGINES:
        result = run_trial(
            TrialRequest(
                max_steps=12,  # fewer do not hold the origin: no quality to compare
                real_time_factor=REAL_TIME_FACTOR,
                clock_lag_limit_s=CLOCK_LAG_LIMIT_S,
                output_dir=str(tmp),
                bag_name=engine,
                ramp_up_s=PHASES[0],
                hold_s=PHASES[1],
                ramp_down_s=PHASES[2],
                settle_s=SETTLE_S,
                timeout_s=180.0,
                engine=engine,
            )
        )
        out[engine] = read_bag(tmp / engine), result
    return out


def first_message(bag, topic: str):
    from rosbags.typesys import Stores, get_typestore

    _, data = bag.messages[topic][0]
    return get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(data, bag.topics[topic])


def value_at(msg, tokens: list):
    for tok in tokens:
        msg = msg[tok] if isinstance(tok, int) else getattr(msg, tok)
    return msg


@pytest.mark.rig
@pytest.mark.parametrize("engine", ENGINES)
def test_every_path_is_in_a_bag_of_each_engine(bags, engine) -> None:
    bag, result = bags[engine]
    assert result["valid"], result["reasons"]
    data = layout()
    table = declared_topics()
    scripts = script_outputs(data)
    grasp = next(t.split("/")[2] for t in bag.topics if t.startswith("/theory/"))
    for pid, kind, path in references(data):
        topic, tokens = split_path(path)
        if topic.startswith(SCRIPT_PREFIX):
            inputs, _ = scripts[topic]
            assert set(inputs) <= set(bag.topics), (pid, inputs)
            if topic.endswith("trial_phase"):  # the script reads the markers' JSON
                records = [json.loads(m.data) for _, m in bag.decode("/experiment/phase")]
                assert records and all(isinstance(r["phase"], str) for r in records)
            continue
        # a prediction of another grasp of the study: as the recorded grasp's
        topic = re.sub(r"^/theory/[^/]+/", f"/theory/{grasp}/", topic)
        if topic not in bag.topics:
            assert topic in PENDING, f"{engine}: {pid} shows {topic}, not in the bag"
            # not recorded yet: checked against the topic table, if it declares it
            # (test_every_path_is_a_field_of_a_topic_the_package_declares)
            continue
        type_name = bag.topics[topic]
        assert declared_type(topic, table) in (None, type_name), (topic, type_name)
        check_kind(kind, leaf_type(type_name, tokens), path)
        if topic in PENDING and bag.count(topic) == 0:
            continue  # recorded, never published in so short a trial: its type is checked
        assert bag.count(topic) > 0, f"{engine}: no message on {topic}"
        value = value_at(first_message(bag, topic), tokens)
        if kind == "number":
            assert isinstance(float(value), float), (path, value)

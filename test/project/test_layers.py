"""The package's house plan, read from its imports: every folder is a layer, a module
imports only from its own layer or the layers below it, and no modules import each other in
a circle (imports inside functions and ``importlib`` imports included; neither do the files
of one layer), and no two modules share a file name. Only ``nodes/`` imports rclpy or
message packages.

The layers, bottom to top (docs/architecture.md draws the same map):
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "tendon_grasp_ros"

#: bottom to top; a module of layer k may import from layers 0..k
LAYERS = (
    "<package>",  # tendon_grasp_ros/__init__.py: the version
    "common",  # strict YAML loader, paths, throttled logs, the ROS process environment
    "theory",  # the paper's model: kinematics, force sets, grasp quality, searches
    "design",  # the study, a rig's losses, the design optimization and its figures
    "hardware",  # drivers (motor array, JR3) and hardware/sim, the simulated rig
    "control",  # PI controller and the fixed-rate loop
    "bag",  # rosbag2 MCAP: writer, reader, repair, CDR, QoS, run records
    "analysis",  # recorded runs -> validated holds -> measured quality, regressions
    "experiment",  # plans, the one sequencer, the session, the trial request
    "nodes",  # rclpy nodes and the lockstep engine
    "trial_processes",  # a whole trial as processes (or lockstep)
    "commands",  # the tendon-grasp subcommands
    "cli",  # the entry point
)
ROS_LAYERS = ("nodes",)
ROS_PACKAGES = (
    "rclpy", "std_msgs", "geometry_msgs", "sensor_msgs", "visualization_msgs",
    "diagnostic_msgs", "std_srvs", "rosgraph_msgs", "builtin_interfaces", "rcl_interfaces",
    "rosidl_runtime_py", "rclpy_message_converter",
)  # fmt: skip


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def layer_of(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 1:
        return "<package>"
    return parts[1]


def _dynamic_import_target(node: ast.AST) -> str | None:
    """The module an ``importlib.import_module(...)`` / ``__import__(...)`` call names: its
    string, or the literal start of an f-string (``"?"`` where the name is computed)."""
    if not isinstance(node, ast.Call) or not node.args:
        return None
    f = node.func
    called = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
    if called not in ("import_module", "__import__"):
        return None
    arg = node.args[0]
    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
        return arg.value
    if isinstance(arg, ast.JoinedStr):
        head = arg.values[0] if arg.values else None
        if isinstance(head, ast.Constant) and isinstance(head.value, str):
            return head.value + "?"
        return "?"
    return "?"


def imports_in(source: str, module: str, is_package: bool = False) -> set[str]:
    """The package modules the code ``source`` of ``module`` imports: ``import`` and
    ``from`` statements at the top or inside functions, and ``importlib.import_module`` /
    ``__import__`` of a name written in the code. A name computed in a package module
    (``import_module(f"tendon_grasp_ros.nodes.{name}")``) cannot be read: it is an error."""
    package = module.split(".") if is_package else module.split(".")[:-1]
    found: set[str] = set()
    for node in ast.walk(ast.parse(source, module)):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package[: len(package) - (node.level - 1)]
                base = ".".join(up + ([node.module] if node.module else []))
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        elif (target := _dynamic_import_target(node)) is not None:
            if target.startswith("tendon_grasp_ros") and target.endswith("?"):
                raise AssertionError(
                    f"{module}:{node.lineno}: imports a package module by a computed name"
                    f" ({target[:-1]}...): name it, so its layer and circles can be read"
                )
            names = [target]
        for name in names:
            while name and name not in MODULES:
                name = name.rpartition(".")[0]
            if name and name != module and name.startswith("tendon_grasp_ros"):
                found.add(name)
    return found


def imports_of(module: str) -> set[str]:
    """The package modules ``module`` imports (at the top or inside functions)."""
    path = MODULES[module]
    return imports_in(path.read_text(), module, path.name == "__init__.py")


def external_roots(module: str) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(MODULES[module].read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            out.add(node.module.split(".")[0])
    return out


GRAPH = {m: imports_of(m) for m in MODULES}


def test_no_two_modules_share_a_file_name():
    """One name, one meaning: a module's file name says what it holds across the package
    (``analysis/recording_losses.py`` beside ``design/rig_losses.py``, not two
    ``losses.py``), so a name in a traceback, or a log is never two modules."""
    by_name: dict[str, list[str]] = {}
    for path in MODULES.values():
        if path.name != "__init__.py":
            by_name.setdefault(path.name, []).append(str(path.relative_to(PACKAGE)))
    shared = {name: paths for name, paths in sorted(by_name.items()) if len(paths) > 1}
    assert not shared, f"modules sharing a file name (rename one to say what it is): {shared}"


def test_every_module_is_in_a_layer():
    unknown = sorted(m for m in MODULES if layer_of(m) not in LAYERS)
    assert not unknown, f"modules outside every layer (add a layer or move them): {unknown}"


def test_the_graph_is_read_from_real_imports():
    # the test's own reading: a known import of each kind is found
    assert "tendon_grasp_ros.bag.recorder" in GRAPH["tendon_grasp_ros.experiment.trial_session"]
    assert "tendon_grasp_ros.theory.grasp" in GRAPH["tendon_grasp_ros.theory"]
    assert "rclpy" in external_roots("tendon_grasp_ros.nodes.ros_common")


@pytest.mark.parametrize("layer", LAYERS)
def test_no_module_imports_from_a_layer_above_its_own(layer):
    rank = LAYERS.index(layer)
    upward = sorted(
        f"{m} -> {t}"
        for m, targets in GRAPH.items()
        if layer_of(m) == layer
        for t in targets
        if LAYERS.index(layer_of(t)) > rank
    )
    assert not upward, "imports from a layer above:\n" + "\n".join(upward)


def circles_of(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components of ``graph`` with more than one module: the
    modules that import each other in a circle."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v] & graph.keys()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return circles


def test_no_import_circle():
    """Each strongly connected component of the module graph is one module."""
    circles = circles_of(GRAPH)
    assert not circles, f"modules that import each other in a circle: {circles}"


@pytest.mark.parametrize("layer", LAYERS)
def test_no_import_circle_within_a_layer(layer):
    """The files of one layer (folder) import each other without a circle: no module of
    ``nodes/`` imports a module that imports it back (at the top, inside a function or by
    ``importlib``)."""
    mine = {m: GRAPH[m] for m in MODULES if layer_of(m) == layer}
    circles = circles_of(mine)
    assert not circles, f"{layer}: modules that import each other in a circle: {circles}"


def test_a_circle_and_a_dynamic_import_are_seen():
    """The reading itself: an import inside a function and an ``importlib`` import of a
    literal name are edges; a circle of them is found; a computed package name is refused."""
    a, b = "tendon_grasp_ros.nodes.params_check", "tendon_grasp_ros.nodes.ros_common"
    inside = "def f():\n    from tendon_grasp_ros.nodes.ros_common import spin_node\n"
    dynamic = "import importlib\nimportlib.import_module('tendon_grasp_ros.nodes.params_check')\n"
    graph = {a: imports_in(inside, a), b: imports_in(dynamic, b)}
    assert graph == {a: {b}, b: {a}}
    assert circles_of(graph) == [sorted([a, b])]
    computed = "import importlib\nimportlib.import_module(f'tendon_grasp_ros.nodes.{x}')\n"
    with pytest.raises(AssertionError, match="computed name"):
        imports_in(computed, a)
    # a message package by a computed name (the replay node's) is not a package module
    assert imports_in("import importlib\nimportlib.import_module(f'{pkg}.msg')\n", a) == set()


def test_only_the_ros_layers_import_ros():
    offenders = sorted(
        f"{m} imports {sorted(external_roots(m) & set(ROS_PACKAGES))}"
        for m in MODULES
        if layer_of(m) not in ROS_LAYERS and external_roots(m) & set(ROS_PACKAGES)
    )
    assert not offenders, offenders

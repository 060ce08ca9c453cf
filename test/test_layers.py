"""The package's house plan, read from its imports: every folder is a layer, a module
imports only from its own layer or the layers below it, and no modules import each other in
a circle (imports inside functions included). Only ``nodes/`` imports rclpy or message
packages.

The layers, bottom to top (docs/architecture.md draws the same map):
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "tendon_grasp_ros"

#: bottom to top; a module of layer k may import from layers 0..k
LAYERS = (
    "<package>",  # tendon_grasp_ros/__init__.py: the version
    "common",  # strict YAML loader, paths, throttled logs, the ROS process environment
    "theory",  # the paper's model: kinematics, force sets, grasp quality, searches
    "design",  # the study file, the computational study, its plots
    "hardware",  # drivers (motor array, JR3) and hardware/sim, the simulated rig
    "control",  # PI controller and the fixed-rate loop
    "bag",  # rosbag2 MCAP: writer, reader, repair, CDR, QoS, run records
    "analysis",  # recorded runs -> validated holds -> measured quality, regressions
    "experiment",  # plans, the one sequencer, the session, the trial request
    "nodes",  # rclpy nodes and the lockstep engine
    "launch",  # a whole trial as processes (or lockstep)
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


def imports_of(module: str) -> set[str]:
    """The package modules ``module`` imports (at the top or inside functions)."""
    path = MODULES[module]
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package[: len(package) - (node.level - 1)]
                base = ".".join(up + ([node.module] if node.module else []))
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        for name in names:
            while name and name not in MODULES:
                name = name.rpartition(".")[0]
            if name and name != module and name.startswith("tendon_grasp_ros"):
                found.add(name)
    return found


def external_roots(module: str) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(MODULES[module].read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            out.add(node.module.split(".")[0])
    return out


GRAPH = {m: imports_of(m) for m in MODULES}


def test_every_module_is_in_a_layer():
    unknown = sorted(m for m in MODULES if layer_of(m) not in LAYERS)
    assert not unknown, f"modules outside every layer (add a layer or move them): {unknown}"


def test_the_graph_is_read_from_real_imports():
    # the test's own reading: a known import of each kind is found
    assert "tendon_grasp_ros.bag.recorder" in GRAPH["tendon_grasp_ros.experiment.session"]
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


def test_no_import_circle():
    """Tarjan's strongly connected components of the module graph: each must be one module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(GRAPH[v]):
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

    for v in sorted(GRAPH):
        if v not in index:
            visit(v)
    assert not circles, f"modules that import each other in a circle: {circles}"


def test_only_the_ros_layers_import_ros():
    offenders = sorted(
        f"{m} imports {sorted(external_roots(m) & set(ROS_PACKAGES))}"
        for m in MODULES
        if layer_of(m) not in ROS_LAYERS and external_roots(m) & set(ROS_PACKAGES)
    )
    assert not offenders, offenders

"""docs/ros-interface.md is what ``scripts/gen_ros_interface.py`` makes of the code, and the
interface table it reads (``tendon_grasp_ros/nodes/interface.py``) says what the nodes'
code creates: every ``create_publisher``, ``create_subscription``, ``create_service`` and
``create_client`` call of a node's modules, with its name, type and QoS. No node is
started."""

from __future__ import annotations

import ast
import difflib
import importlib
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CALLS = {
    "create_publisher": "publishes",
    "create_subscription": "subscribes",
    "create_service": "serves",
    "create_client": "calls",
}
#: Where each kind of call takes its QoS when given by position.
QOS_ARG = {"publishes": 2, "subscribes": 3, "serves": 3, "calls": 2}


def generator():
    path = ROOT / "scripts" / "gen_ros_interface.py"
    spec = importlib.util.spec_from_file_location("gen_ros_interface", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_page_is_what_the_code_makes() -> None:
    gen = generator()
    page = ROOT / "docs" / "ros-interface.md"
    made = gen.render()
    have = page.read_text() if page.is_file() else ""
    diff = "".join(
        list(
            difflib.unified_diff(have.splitlines(True), made.splitlines(True), "docs", "code", n=1)
        )[:40]
    )
    assert have == made, (
        f"docs/ros-interface.md is not what the code makes: run `{gen.COMMAND}` and commit"
        f" the page\n{diff}"
    )


def test_every_node_has_an_interface_and_a_parameter_table() -> None:
    gen = generator()
    assert set(gen.node_interfaces()) == set(gen.parameter_tables())
    for table in gen.parameter_tables().values():
        for p in table.params:
            assert p.description, (table.node, p.name)
            assert (p.low is None) == (p.high is None), (table.node, p.name)


def _evaluate(expr: ast.expr, namespace: dict):
    """The value of ``expr`` in the module's namespace, or None where it needs a local."""
    try:
        return eval(compile(ast.Expression(expr), "<call>", "eval"), dict(namespace))
    except Exception:
        return None


def _type_name(cls) -> str | None:
    if not isinstance(cls, type):
        return None
    package, kind = cls.__module__.split(".")[:2]
    return f"{package}/{kind}/{cls.__name__}"


def _qos_name(value, profiles: dict) -> str | None:
    if isinstance(value, int) and not isinstance(value, bool):
        return f"depth {value}"
    for name, (profile, _) in profiles.items():
        if value is profile:
            return name
    return None


def created(node, profiles: dict) -> tuple[list[tuple], list[str]]:
    """What the node's modules create: (kind, name, type, QoS) of each call whose name is
    known from the module alone (type and QoS None where they are not), and the kinds of the
    calls whose name is made at run time."""
    found, dynamic = [], []
    for module_name in node.modules:
        module = importlib.import_module(module_name)
        tree = ast.parse(Path(module.__file__).read_text())
        namespace = vars(module)
        for call in ast.walk(tree):
            if not (
                isinstance(call, ast.Call)
                and isinstance(call.func, ast.Attribute)
                and call.func.attr in CALLS
                and len(call.args) >= 2
            ):
                continue
            kind = CALLS[call.func.attr]
            name = _evaluate(call.args[1], namespace)
            if not isinstance(name, str):
                dynamic.append(kind)
                continue
            if name.startswith("~/"):
                name = f"/{node.node}/{name[2:]}"
            keywords = {k.arg: k.value for k in call.keywords}
            if "qos_profile" in keywords:
                qos = _qos_name(_evaluate(keywords["qos_profile"], namespace), profiles)
            elif len(call.args) > QOS_ARG[kind]:
                qos = _qos_name(_evaluate(call.args[QOS_ARG[kind]], namespace), profiles)
            elif None in keywords:  # **options: not known from the call
                qos = None
            else:
                qos = "services default" if kind in ("serves", "calls") else None
            type_name = _type_name(_evaluate(call.args[0], namespace))
            found.append((kind, name, type_name, qos))
    return found, dynamic


def made_at_run_time(node) -> set[tuple[str, str]]:
    """The endpoints a node names at run time, as the code that names them gives them."""
    from tendon_grasp_ros.nodes import experiment_node

    theory = {
        t.replace("finger_1", "finger_<k>").replace("finger_2", "finger_<k>")
        for t in experiment_node.theory_topics("<grasp>")
    }
    if node.node == "theory_node":
        return {("publishes", t) for t in theory}
    if node.node == "experiment_node":
        recorded = set(experiment_node.STREAMS) - set(experiment_node.OWN_TOPICS)
        return {("subscribes", t) for t in recorded | theory} | {
            ("calls", f"/{n}/change_state") for n in experiment_node.MANAGED_NODES
        }
    if node.node == "replay_node":
        return {("publishes", "<topic>")}
    return set()


def test_the_interface_table_is_what_the_nodes_create() -> None:
    gen = generator()
    profiles = gen.qos_profiles()
    for node in gen.node_interfaces().values():
        declared = {(e.kind, e.name): e for e in node.endpoints if not e.via}
        found, dynamic = created(node, profiles)
        literal = {(kind, name) for kind, name, _, _ in found}
        run_time = made_at_run_time(node)
        assert literal | run_time == set(declared), (
            f"{node.node}: the code creates {sorted(literal | run_time - set(declared))}"
            f" that nodes/interface.py does not list, and the table lists"
            f" {sorted(set(declared) - literal - run_time)} that the code does not create"
        )
        assert set(dynamic) == {kind for kind, _ in run_time}, (node.node, dynamic)
        for kind, name, type_name, qos in found:
            e = declared[(kind, name)]
            assert type_name in (None, e.type), (node.node, name, type_name, e.type)
            assert qos in (None, e.qos), (node.node, name, qos, e.qos)
        for e in declared.values():
            assert (
                e.qos in profiles
                or e.qos.startswith("depth ")
                or e.qos
                in (
                    "services default",
                    "as recorded",
                )
            ), (node.node, e.name, e.qos)


def test_the_experiment_node_records_what_the_table_says_it_subscribes_to() -> None:
    """The QoS of the recorded subscriptions (made in a loop over the recorded streams)."""
    from tendon_grasp_ros.nodes import experiment_node
    from tendon_grasp_ros.nodes.interface import interfaces

    node = interfaces()["experiment_node"]
    for e in node.endpoints:
        if e.kind == "subscribes" and not e.via:
            want = "LATCHED_QOS" if experiment_node.is_latched(e.name) else "EVENT_QOS"
            assert e.qos == want, (e.name, e.qos)


def test_the_generator_refuses_a_stale_page(tmp_path, monkeypatch, capsys) -> None:
    gen = generator()
    stale = tmp_path / "ros-interface.md"
    stale.write_text("# ROS interface\n")
    monkeypatch.setattr(gen, "PAGE", stale)
    monkeypatch.setattr(gen, "ROOT", tmp_path)
    assert gen.main(["--check"]) == 1
    assert gen.COMMAND in capsys.readouterr().err
    assert gen.main([]) == 0 and gen.main(["--check"]) == 0

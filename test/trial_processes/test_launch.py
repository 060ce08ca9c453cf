"""The launch files (``launch/``): installed where ``ros2 launch`` looks, their arguments, the
nodes they start and the arguments each node is given. The ROS launch packages are not on
PyPI: the tests that load a launch file skip without ``launch_ros`` (a venv of PyPI wheels)
and run on a ROS install."""

from __future__ import annotations

import importlib.util
import os
import time
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
LAUNCH_FILES = {
    "sim_trial.launch.py": {
        "arguments": {
            "study", "design", "grasp", "max_steps", "real_time_factor", "jr3_rate_hz",
            "rig_params_file", "theory_params_file", "experiment_params_file",
        },
        "executables": ["sim_rig", "theory_node", "experiment_node"],
    },
    "rig.launch.py": {
        "arguments": {
            "study", "design", "grasp", "max_steps", "autostart", "controller_params_file",
            "jr3_params_file", "theory_params_file", "experiment_params_file",
        },
        "executables": ["tension_controller", "jr3_node", "theory_node", "experiment_node"],
    },
}  # fmt: skip


def setup_distribution():
    """setup.py as setuptools reads it (data files, entry points), without installing."""
    from setuptools._distutils.core import run_setup

    cwd = os.getcwd()
    os.chdir(ROOT)  # setup.py globs relative to its folder
    try:
        return run_setup("setup.py", stop_after="init")
    finally:
        os.chdir(cwd)


def console_scripts() -> set[str]:
    scripts = setup_distribution().entry_points["console_scripts"]
    return {entry.split("=")[0].strip() for entry in scripts}


def test_setup_installs_every_launch_file_into_share():
    files = sorted(p.name for p in (ROOT / "launch").glob("*.launch.py"))
    assert files == sorted(LAUNCH_FILES)
    data = dict(setup_distribution().data_files)
    assert sorted(data["share/tendon_grasp_ros/launch"]) == [f"launch/{f}" for f in files]


def test_the_bootstrap_route_links_the_launch_files_into_share(tmp_path):
    """scripts/ament_index.py (run by scripts/bootstrap.sh) gives the venv prefix the
    ``share/tendon_grasp_ros/launch`` folder ``ros2 launch`` searches."""
    from importlib.metadata import distribution

    spec = importlib.util.spec_from_file_location("ament_index", ROOT / "scripts/ament_index.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    (tmp_path / "bin").mkdir()
    for ep in distribution("tendon_grasp_ros").entry_points:
        if ep.group == "console_scripts":
            (tmp_path / "bin" / ep.name).write_text("")  # where pip puts the scripts
    module.register(tmp_path, ROOT)
    share = tmp_path / "share" / "tendon_grasp_ros"

    def found() -> dict[str, str]:  # as ros2 launch looks: os.walk of the share folder
        return {f: Path(d, f).read_text() for d, _, files in os.walk(share) for f in files}

    want = {name: (ROOT / "launch" / name).read_text() for name in LAUNCH_FILES}
    assert {f: t for f, t in found().items() if f in want} == want
    assert (share / "config" / "study.yaml").is_file()
    module.register(tmp_path, ROOT)  # idempotent
    assert {f: t for f, t in found().items() if f in want} == want


def load_launch_file(name: str):
    spec = importlib.util.spec_from_file_location(name.split(".")[0], ROOT / "launch" / name)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def resolve(name: str, given: dict[str, str] | None = None, ready: bool = True):
    """The launch description of ``name`` with ``given`` launch arguments: (the names of
    its arguments, the nodes it starts, each node's command line after the executable).
    ``ready``: the nodes started once the simulated rig prints its ready line included, as
    the launch would start them then."""
    pytest.importorskip("launch_ros")
    from launch import LaunchContext
    from launch.actions import DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler
    from launch.event_handlers import OnProcessIO
    from launch.utilities import perform_substitutions
    from launch_ros.actions import Node

    description = load_launch_file(name).generate_launch_description()
    context = LaunchContext()
    context.launch_configurations.update(given or {})
    declared, nodes, on_output = [], [], []
    for entity in description.entities:
        if isinstance(entity, DeclareLaunchArgument):
            declared.append(entity.name)
            entity.execute(context)  # the default, unless given
        elif isinstance(entity, OpaqueFunction):
            for action in entity.execute(context):
                if isinstance(action, Node):
                    nodes.append(action)
                elif isinstance(action, RegisterEventHandler) and isinstance(
                    action.event_handler, OnProcessIO
                ):
                    on_output.append(action.event_handler)
    if ready:
        for node in list(nodes):
            if node.node_executable == "sim_rig":
                nodes += rig_ready(node, on_output, context)
    assert all(isinstance(n, Node) for n in nodes), nodes
    commands = {}
    for node in nodes:
        node._perform_substitutions(context)  # the parameters into --params-file arguments
        commands[node.node_executable] = [perform_substitutions(context, c) for c in node.cmd[1:]]
    return declared, nodes, commands


def rig_ready(rig, handlers, context, text: bytes = b"sim_rig ready: rig sim-x, 12 tendons\n"):
    """What the launch starts when the simulated rig prints ``text`` (its ready line)."""
    from launch.events.process import ProcessStdout

    event = ProcessStdout(
        action=rig, name="sim_rig-1", cmd=[], cwd=None, env=None, pid=1, text=text
    )
    out = []
    for handler in handlers:
        if handler.matches(event):
            out += handler.handle(event, context) or []
    return out


def params_of(command: list[str], node: str | None = None) -> dict:
    """The parameters the node ``node`` (default: any node of the process) is given by the
    ``--params-file`` and ``-p`` arguments of ``command``, later ones winning (as rcl reads
    them)."""
    out = {}
    for flag, value in zip(command, command[1:]):
        if flag == "--params-file":
            for name, section in yaml.safe_load(Path(value).read_text()).items():
                if node is None or name in ("/**", node):
                    out.update(section["ros__parameters"])
        elif flag == "-p":
            name, text = value.rsplit(":=", 1)
            target, _, name = name.rpartition(":")
            if node is None or target in ("", node):
                out[name] = yaml.safe_load(text)
    return out


@pytest.mark.parametrize("name", sorted(LAUNCH_FILES))
def test_a_launch_file_declares_its_arguments_and_starts_the_package_nodes(name):
    declared, nodes, _ = resolve(name)
    want = LAUNCH_FILES[name]
    assert set(declared) == want["arguments"]
    assert [n.node_executable for n in nodes] == want["executables"]
    assert {n.node_package for n in nodes} == {"tendon_grasp_ros"}
    assert set(want["executables"]) <= console_scripts()


def test_sim_trial_gives_the_study_design_and_grasp_to_every_node(tmp_path):
    rig_file = tmp_path / "rig.yaml"
    rig_file.write_text("jr3_node:\n  ros__parameters:\n    publish_rate_hz: 200.0\n")
    _, _, cmd = resolve(
        "sim_trial.launch.py",
        {"design": "best_n1_optimized", "grasp": "grasp_2", "max_steps": "12",
         "rig_params_file": str(rig_file)},
    )  # fmt: skip
    rig = cmd["sim_rig"]
    assert rig[: rig.index("--ros-args")] == [
        "--grasp", "grasp_2", "--design", "best_n1_optimized", "--real-time-factor", "1.0",
        "--telemetry-rate-hz", "100.0",
    ]  # fmt: skip
    ros = rig.index("--ros-args")
    assert rig[ros : ros + 3] == ["--ros-args", "--params-file", str(rig_file)]
    assert params_of(rig, "jr3_node") == {"publish_rate_hz": 100.0}  # the launch argument wins
    assert params_of(rig, "sim_rig") == {"clock_lag_limit_s": 0.05}
    theory = params_of(cmd["theory_node"])
    assert theory == {"study": "", "design": "best_n1_optimized", "grasp": "grasp_2"}
    experiment = params_of(cmd["experiment_node"])
    bag_name = experiment.pop("bag_name")
    assert bag_name.endswith("_grasp_2_best_n1_optimized")
    assert experiment == {
        "use_sim_time": True, "design": "best_n1_optimized", "grasp": "grasp_2",
        "max_steps": 12, "autostart": True, "exit_when_done": True,
    }  # fmt: skip


def test_sim_trial_starts_the_trial_nodes_once_the_rig_is_ready():
    """Only the rig at first; the theory and experiment nodes on its ready line (its /clock
    runs), once, as ``tendon-grasp demo`` starts them: an experiment node up before the
    rig's clock recorded the rig's first messages at time 0, and the bag replayed nothing."""
    pytest.importorskip("launch_ros")
    from launch import LaunchContext
    from launch.actions import OpaqueFunction, RegisterEventHandler, TimerAction
    from launch.event_handlers import OnProcessExit, OnProcessIO

    _, nodes, _ = resolve("sim_trial.launch.py", ready=False)
    assert [n.node_executable for n in nodes] == ["sim_rig"]
    description = load_launch_file("sim_trial.launch.py").generate_launch_description()
    context = LaunchContext()
    actions = []
    for entity in description.entities:
        got = entity.execute(context)
        if isinstance(entity, OpaqueFunction):
            actions = got
    rig = next(a for a in actions if getattr(a, "node_executable", None) == "sim_rig")
    handlers = [a.event_handler for a in actions if isinstance(a, RegisterEventHandler)]
    io = [h for h in handlers if isinstance(h, OnProcessIO)]
    assert rig_ready(rig, io, context, b"[INFO] [tension_controller]: configured\n") == []
    started = rig_ready(rig, io, context)
    assert [n.node_executable for n in started] == ["theory_node", "experiment_node"]
    assert rig_ready(rig, io, context) == []  # once
    # a rig that ends before it is ready, or is not ready in time, ends the launch
    assert any(isinstance(h, OnProcessExit) for h in handlers)
    (timer,) = [a for a in actions if isinstance(a, TimerAction)]
    assert float(timer.period) == 90.0


def test_sim_trial_passes_what_the_demo_passes(monkeypatch, tmp_path):
    """Each node's command line of the launch is the one ``tendon-grasp demo`` gives it for
    the same trial (the demo's own: its NodeProcess arguments), but for the params files and
    the experiment node's progress lines, which the demo reads."""
    from test_hazard_launch_params import demo_commands, without_progress_lines

    monkeypatch.setattr(time, "strftime", lambda *_: "20260101_000000")
    given = {"design": "best_n1_optimized", "grasp": "grasp_2", "max_steps": "30",
             "real_time_factor": "2.5"}  # fmt: skip
    _, _, launched = resolve("sim_trial.launch.py", given)
    for cmd in launched.values():  # (launch_ros ends every command line with one, empty)
        assert cmd.pop() == "--ros-args"
    demo = demo_commands(
        ["--design", "best_n1_optimized", "--grasp", "grasp_2", "--steps", "30",
         "--real-time-factor", "2.5"],
        tmp_path,
    )  # fmt: skip
    assert launched == without_progress_lines(demo)


def test_rig_launch_runs_the_real_drivers_whatever_the_params_file_says(tmp_path):
    f = tmp_path / "controller.yaml"
    f.write_text("tension_controller:\n  ros__parameters:\n    driver: sim\n    rate_hz: 200.0\n")
    _, _, cmd = resolve("rig.launch.py", {"controller_params_file": str(f), "design": "on"})
    controller = params_of(cmd["tension_controller"])
    assert controller == {"driver": "can", "rate_hz": 200.0}  # the file first, then the launch
    jr3 = params_of(cmd["jr3_node"])
    assert jr3["driver"] == "pci" and "publish_rate_hz" in jr3  # the package's config/jr3.yaml
    experiment = params_of(cmd["experiment_node"])
    assert experiment["design"] == "on" and experiment["autostart"] is False  # a string stays one


@pytest.mark.parametrize(
    ("name", "given", "said"),
    [
        ("sim_trial.launch.py", {"rig_params_file": "no/such.yaml"},
         "rig_params_file:=no/such.yaml: no such file"),
        ("sim_trial.launch.py", {"max_steps": "ten"}, "max_steps:=ten: not an integer"),
        ("sim_trial.launch.py", {"real_time_factor": "fast"},
         "real_time_factor:=fast: not a number"),
        ("sim_trial.launch.py", {"jr3_rate_hz": "1 kHz"}, "jr3_rate_hz:=1 kHz: not a number"),
        ("rig.launch.py", {"jr3_params_file": "no/jr3.yaml"},
         "jr3_params_file:=no/jr3.yaml: no such file"),
        ("rig.launch.py", {"autostart": "yes"}, "autostart:=yes: choose true or false"),
    ],
)  # fmt: skip
def test_a_bad_launch_argument_is_refused_by_name(name, given, said):
    with pytest.raises(ValueError) as info:
        resolve(name, given)
    assert said in str(info.value)

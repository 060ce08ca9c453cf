"""Hazard: a trial through ``launch/sim_trial.launch.py`` is not the trial of
``tendon-grasp demo`` (other parameters reach the nodes, or the nodes start in another
order), and its bag differs: an experiment node on simulated time up before the rig's
``/clock`` recorded the rig's first messages at log time 0, the rest decades later, and a
replay of the bag published nothing. Read without the ROS launch packages (not on PyPI):
the launch file imports them only where it builds its actions, so what it gives each node
(``trial_commands``) is compared here with what the demo's processes are given."""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path
from typing import ClassVar

import pytest

from tendon_grasp_ros.commands import demo
from tendon_grasp_ros.trial_processes import trial
from tendon_grasp_ros.trial_processes.trial import TRIAL_NODES

ROOT = Path(__file__).resolve().parents[2]
LAUNCH_FILE = ROOT / "launch" / "sim_trial.launch.py"
STAMP = "20260101_000000"


def load_launch_file(monkeypatch):
    """The launch file as a module, with the ROS launch packages made unimportable: it
    must not need them to say what it passes."""
    for name in ("launch", "launch_ros"):
        monkeypatch.setitem(sys.modules, name, None)
    spec = importlib.util.spec_from_file_location("sim_trial_launch", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def launch_values(module, **given: str) -> dict[str, str]:
    """The launch arguments: their defaults, then ``given``."""
    return {**{name: default for name, default, _ in module.ARGUMENTS}, **given}


class FakeProcess:
    """A :class:`~tendon_grasp_ros.trial_processes.trial.NodeProcess` that records its arguments
    and says what the real node says: the rig that it is ready, the experiment node its
    result."""

    started: ClassVar[list[tuple[str, list[str]]]] = []

    def __init__(self, name, args, env, log_path, on_line=None) -> None:
        self.name, self.lines = name, []
        self.reader = argparse.Namespace(join=lambda timeout=None: None)
        FakeProcess.started.append((name, list(args)))
        if on_line and name == "sim_rig":
            on_line("sim_rig ready: rig sim-x, 12 tendons")
        if on_line and name == "experiment_node":
            on_line('RESULT {"valid": true}')

    def alive(self) -> bool:
        return False

    def stop(self) -> int:
        return 0


def demo_commands(argv: list[str], tmp_path: Path) -> dict[str, list[str]]:
    """Each node's command line after its module, as ``tendon-grasp demo ARGV`` run in
    ``tmp_path`` starts it (its own processes, recorded), in the order it starts them."""
    FakeProcess.started = []
    mp = pytest.MonkeyPatch()
    try:
        mp.chdir(tmp_path)  # (its logs under runs/)
        mp.setattr(trial, "NodeProcess", FakeProcess)
        mp.setattr(trial, "ros_environment", lambda: {})
        trial._run_trial(demo.trial_request(demo_args(argv)), None)
    finally:
        mp.undo()
    assert [name for name, _ in FakeProcess.started] == list(TRIAL_NODES)
    for name, args in FakeProcess.started:
        assert args[0] == TRIAL_NODES[name]
    return {name: args[1:] for name, args in FakeProcess.started}


def demo_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    demo.register(parser.add_subparsers())
    return parser.parse_args(["demo", "--no-progress", *argv])


def without_progress_lines(commands: dict[str, list[str]]) -> dict[str, list[str]]:
    """``commands`` without the experiment node's ``progress_stdout`` (the demo reads its
    progress from the node's output; a launch prints it on the screen): not the trial's."""
    exp = commands["experiment_node"]
    assert exp[-2:] == ["-p", "progress_stdout:=true"]
    return {**commands, "experiment_node": exp[:-2]}


@pytest.mark.parametrize(
    ("given", "argv"),
    [
        ({}, []),
        ({"grasp": "grasp_2", "design": "best_n1_optimized", "max_steps": "30"},
         ["--grasp", "grasp_2", "--design", "best_n1_optimized", "--steps", "30"]),
        ({"max_steps": "0", "real_time_factor": "2.5", "study": str(ROOT / "config/study.yaml")},
         ["--full", "--real-time-factor", "2.5", "--study", str(ROOT / "config/study.yaml")]),
    ],
)  # fmt: skip
def test_the_launch_gives_every_node_what_the_demo_gives_it(monkeypatch, tmp_path, given, argv):
    """The same trial asked both ways: the same request, and each node the same command
    line (the rig's options and parameters, the theory node's, the experiment node's
    recording settings: use_sim_time, the subset, the bag's name), in the same order."""
    module = load_launch_file(monkeypatch)
    monkeypatch.setattr(time, "strftime", lambda *_: STAMP)
    values = launch_values(module, **given)
    assert module.trial_request(values) == demo.trial_request(demo_args(argv))
    launched = module.trial_commands(values)
    assert list(launched) == list(TRIAL_NODES)
    assert launched == without_progress_lines(demo_commands(argv, tmp_path))
    exp = launched["experiment_node"]
    assert exp[:3] == ["--ros-args", "-p", "use_sim_time:=true"]
    assert "-p" in exp and f"bag_name:='{STAMP}_{values['grasp']}_" in " ".join(exp)


def test_the_launch_reads_the_params_files_before_the_trials_parameters(monkeypatch, tmp_path):
    """A params file given to the launch comes first in its node's ROS arguments: the
    trial's parameters (the launch arguments) win over it, as the launch file says."""
    module = load_launch_file(monkeypatch)
    files = {}
    for name in module.PARAMS_FILES:
        files[name] = tmp_path / f"{name}.yaml"
        files[name].write_text("/**:\n  ros__parameters: {}\n")
    commands = module.trial_commands(
        launch_values(module, **{k: str(f) for k, f in files.items()})
    )
    for name, node in module.PARAMS_FILES.items():
        cmd = commands[node]
        ros = cmd.index("--ros-args")
        assert cmd[ros + 1 : ros + 3] == ["--params-file", str(files[name])]
        assert cmd.count("--params-file") == 1


@pytest.mark.parametrize(
    ("given", "said"),
    [
        ({"max_steps": "ten"}, "max_steps:=ten: not an integer"),
        ({"real_time_factor": "fast"}, "real_time_factor:=fast: not a number"),
        ({"jr3_rate_hz": "1 kHz"}, "jr3_rate_hz:=1 kHz: not a number"),
        ({"rig_params_file": "no/such.yaml"}, "rig_params_file:=no/such.yaml: no such file"),
        ({"real_time_factor": "0"}, "trial real_time_factor = 0.0"),
        ({"max_steps": "2"}, "a quick trial needs at least 6 steps"),
    ],
)
def test_the_launch_refuses_what_the_demo_refuses_before_any_node_starts(monkeypatch, given, said):
    module = load_launch_file(monkeypatch)
    with pytest.raises(ValueError, match=said):
        module.trial_commands(launch_values(module, **given))


def test_a_string_parameter_stays_a_string_on_the_command_line():
    """``-p design:=on`` would reach a node as a bool, ``1e3`` as a number: every string is
    quoted, as rcl and the package's own check read it."""
    import yaml

    for text in ("on", "1e3", "", "it's", "grasp_1"):
        assert yaml.safe_load(trial._param(text)) == text
    assert trial._param(True) == "true" and trial._param(24) == "24"

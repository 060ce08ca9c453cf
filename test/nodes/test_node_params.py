"""Node parameters besides the tension controller's (test_tension_controller.py) and the
experiment node's table (test_experiment_node.py): the JR3 node's loaded from jr3.yaml and
retunable, every package params file against its node's defaults, the one-line refusals of
a bad setting of the simulated rig, the experiment node and the theory node, and the JR3
rate of the simulated rig.

The JR3 node runs in this process against a simulated rig (``driver: sim``, the ``ctx``
fixture of conftest.py); the command-line cases start the node as a process.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
import rclpy
from node_fixtures import SIM, yaml_params
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from tendon_grasp_ros.hardware import config_file
from tendon_grasp_ros.nodes.jr3_node import Jr3Node
from tendon_grasp_ros.nodes.params_check import check_params_file

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS


def test_jr3_node_loads_yaml_and_sets_the_filter_stage(ctx: Context) -> None:
    node = Jr3Node(context=ctx, parameter_overrides=SIM)
    try:
        expected = yaml_params("jr3.yaml", "jr3_node")
        for name in ("frame_id", "publish_rate_hz", "filter_stage", "tare_samples"):
            assert node.get_parameter(name).value == expected[name], name
        assert node.jr3.filter_stage == expected["filter_stage"]
        assert node.set_parameters([Parameter("filter_stage", value=4)])[0].successful
        assert node.jr3.filter_stage == 4
        assert not node.set_parameters([Parameter("filter_stage", value=7)])[0].successful
        assert node.jr3.filter_stage == 4
        assert node.describe_parameter("filter_stage").integer_range[0].to_value == 6
    finally:
        node.destroy_node()


@pytest.mark.parametrize(
    ("module", "file", "node", "own"),
    [
        ("tension_controller", "tension_controller.yaml", "tension_controller", {"driver"}),
        ("jr3_node", "jr3.yaml", "jr3_node", {"driver"}),
        ("theory_node", "theory_node.yaml", "theory_node", set()),
        ("experiment_node", "experiment_node.yaml", "experiment_node", set()),
    ],
)
def test_the_params_file_documents_the_node_defaults(module, file, node, own) -> None:
    """Defaults are held once, in the node's table (the controller's from PiConfig): the
    package's params file gives the same value for every parameter it lists, except the
    ones that pick the real hardware (``driver``: the code's default is the rig too)."""
    import importlib

    from tendon_grasp_ros.control import PiConfig

    table = {p.name: p.default for p in importlib.import_module(
        f"tendon_grasp_ros.nodes.{module}").PARAMS}  # fmt: skip
    listed = yaml_params(file, node)
    assert set(listed) <= set(table), sorted(set(listed) - set(table))
    if module in ("theory_node", "experiment_node"):  # these files list every parameter
        assert set(listed) == set(table), sorted(set(table) - set(listed))
    check_params_file(str(config_file(file)), [node])  # and pass the node's own check
    differ = {k: (v, table[k]) for k, v in listed.items() if k not in own and v != table[k]}
    assert differ == {}, differ
    if module == "tension_controller":  # the table's PI defaults are PiConfig's
        pi = PiConfig()
        assert table["output_max_a"] == pi.output_max_a
        assert table["tension_ceiling_n"] == [pi.tension_ceiling_n]
        assert table["max_output_step_a"] == pi.max_output_step_a


@pytest.mark.parametrize(
    ("args", "said"),
    [
        (["-p", "sim_rig:real_time_factor:=0.0"], "real_time_factor"),
        (["-p", "sim_rig:grasp:=grasp_9"], "grasp_9"),
        (["-p", "sim_rig:grsp:=grasp_2"], "did you mean 'grasp'"),
        (["-p", "sim_rig:fault_broken_tendons:=[f9_t9]"], "f9_t9"),
    ],
)
def test_a_refused_sim_rig_setting_is_named_in_one_line(args: list[str], said: str) -> None:
    """The simulated rig's settings are ROS parameters of /sim_rig, checked like the nodes'."""
    done = subprocess.run(
        [sys.executable, "-m", "tendon_grasp_ros.nodes.sim_rig", "--ros-args", *args],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    line = done.stderr.strip().splitlines()[-1]
    assert line.startswith("sim_rig: cannot start: ") and said in line, line


@pytest.mark.parametrize(
    ("module", "args", "said"),
    [
        ("experiment_node", ["-p", "hold_s:=0.0"], "[0.01, 600]"),
        ("experiment_node", ["-p", "max_steps:=2.5"], "expected an integer"),
        ("experiment_node", ["-p", "subset:=all"], "'informative', 'first', 'random'"),
        ("experiment_node", ["-p", "hold:=1.0"], "did you mean 'hold_s'"),
        ("theory_node", ["-p", "marker_scale_m_per_n:=5.0"], "[1e-06, 1]"),
    ],
)
def test_the_experiment_and_theory_nodes_refuse_a_bad_parameter_in_one_line(
    module: str, args: list[str], said: str
) -> None:
    done = subprocess.run(
        [sys.executable, "-m", f"tendon_grasp_ros.nodes.{module}", "--ros-args", *args],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    line = done.stderr.strip().splitlines()[-1]
    assert line.startswith(f"{module}: cannot start: ") and said in line, line


@pytest.mark.parametrize("module", ["tension_controller", "jr3_node"])
def test_a_process_priority_not_below_the_threads_is_refused_in_one_line(module: str) -> None:
    """``process_priority`` (the process's other threads) must stay below ``thread_priority``
    (the loop's), or the loop would not preempt them: refused before any device opens."""
    done = subprocess.run(
        [sys.executable, "-m", f"tendon_grasp_ros.nodes.{module}", "--ros-args",
         "-p", "thread_priority:=10", "-p", "process_priority:=10"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    line = done.stderr.strip().splitlines()[-1]
    assert line.startswith(f"{module}: cannot start: "), line
    assert "process_priority 10 must be below thread_priority 10" in line, line


def test_the_jr3_node_puts_its_process_on_the_given_priority(ctx: Context, monkeypatch) -> None:
    """The node hands ``process_priority`` to the process-wide scheduling at configure (the
    call is recorded here, so this test process keeps its normal scheduling)."""
    from tendon_grasp_ros.common import realtime

    asked: list[int] = []
    monkeypatch.setattr(realtime, "raise_process_priority", lambda p, what, log: asked.append(p))
    node = Jr3Node(
        context=ctx,
        parameter_overrides=[*SIM, Parameter("thread_priority", value=0),
                             Parameter("process_priority", value=0)],
    )  # fmt: skip
    node.destroy_node()
    from tendon_grasp_ros.control import loop

    monkeypatch.setattr(loop, "raise_thread_priority", lambda *a: False)  # the loop: normal
    prio = [Parameter("thread_priority", value=9), Parameter("process_priority", value=7)]
    node = Jr3Node(context=ctx, parameter_overrides=[*SIM, *prio])
    node.destroy_node()
    assert asked == [0, 7]


@pytest.mark.parametrize(
    ("user_args", "expected_hz"),
    [
        ([], 250.0),  # sim_rig's own rate for the JR3 it runs beside the simulator
        (["--ros-args", "-p", "jr3_node:publish_rate_hz:=1000.0"], 1000.0),  # the caller's wins
    ],
)
def test_the_simulated_rigs_jr3_rate_is_its_own_unless_the_caller_gives_one(
    user_args, expected_hz
):
    from tendon_grasp_ros.nodes.sim_rig import SIM_JR3_RATE_HZ, ros_arguments

    assert SIM_JR3_RATE_HZ == 250.0
    assert yaml_params("jr3.yaml", "jr3_node")["publish_rate_hz"] == 250.0  # the real node's
    context = Context()
    rclpy.init(context=context, args=ros_arguments(["sim_rig", *user_args]))
    try:
        node = Node(
            "jr3_node", context=context, automatically_declare_parameters_from_overrides=True
        )
        try:
            assert node.get_parameter("publish_rate_hz").value == expected_hz
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)

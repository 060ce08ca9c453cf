"""A grasp trial on the simulated rig: ``sim_rig``, ``theory_node`` and ``experiment_node``.

    ros2 launch tendon_grasp_ros sim_trial.launch.py [grasp:=grasp_1] [design:=NAME]
        [study:=FILE] [max_steps:=24] [real_time_factor:=1.0] [jr3_rate_hz:=100.0]
        [rig_params_file:=FILE] [theory_params_file:=FILE] [experiment_params_file:=FILE]

The trial ``tendon-grasp demo`` runs, as a ROS launch: the same nodes with the same command
lines (:func:`tendon_grasp_ros.trial_processes.trial.trial_arguments` makes both), started in the
same order, so both write the same bag. First the simulated rig (motor array on a virtual
CAN bus, the tension controller and JR3 nodes, ``/clock``); once it says it is ready (its
``/clock`` runs), the theory node latching the prediction and the experiment node, which
starts the trial by itself (simulated time), records the bag under ``runs/`` and ends the
launch when the trial is over. A rig that ends or is not ready within 90 s ends the launch.
The study, design and grasp go to all three; the params files are read before them
(``rig_params_file`` by the rig's ``tension_controller`` and ``jr3_node``, after the
package's own files), so the launch arguments win. A trial the demo would refuse (a bad
argument, too few steps) is refused here, before any node starts. ``ros2 launch ...
--show-args`` lists the arguments.

The ROS launch packages are imported where they are used: what this file gives each node
(:func:`trial_commands`) is read without them
(``test/trial_processes/test_hazard_launch_params.py``).
"""

from pathlib import Path

from tendon_grasp_ros.experiment.request import QUICK_STEPS, TrialRequest
from tendon_grasp_ros.experiment.trial_session import plan_trial
from tendon_grasp_ros.trial_processes.trial import (
    READY_LINE,
    READY_TIMEOUT_S,
    trial_arguments,
    trial_tag,
)

PACKAGE = "tendon_grasp_ros"
R = TrialRequest
#: name, default, description: each default the trial request's (the demo's, the same trial)
ARGUMENTS = (
    ("study", R.study, "study YAML; empty: the package's config/study.yaml"),
    ("design", R.design, "design of the study; empty: the study's selected design"),
    ("grasp", R.grasp, "grasp of the study"),
    (
        "max_steps",
        str(QUICK_STEPS),
        "vertex pairs of a quick subset; 0: every pair (162 s by default)",
    ),
    ("real_time_factor", str(R.real_time_factor), "simulated s per wall s of the simulated rig"),
    (
        "jr3_rate_hz",
        str(R.jr3_rate_hz),
        "rate of /jr3/wrench (Hz; the paper's 100 Hz, as the demo)",
    ),
    ("rig_params_file", "", "params file of the rig's tension_controller and jr3_node"),
    ("theory_params_file", "", "params file of theory_node"),
    ("experiment_params_file", "", "params file of experiment_node"),
)
#: The node that reads each params file argument.
PARAMS_FILES = {
    "rig_params_file": "sim_rig",
    "theory_params_file": "theory_node",
    "experiment_params_file": "experiment_node",
}


def trial_request(values: dict[str, str]) -> TrialRequest:
    """The trial of the launch arguments ``values`` (name -> text), as ``tendon-grasp demo``
    asks for it; a params file that is not a file, a number that is not one, is refused
    here (``launch_ros`` would skip a missing file with a warning)."""
    for name in PARAMS_FILES:
        if values[name] and not Path(values[name]).is_file():
            raise ValueError(f"{name}:={values[name]}: no such file")
    numbers = {}
    for name, kind in (("max_steps", int), ("real_time_factor", float), ("jr3_rate_hz", float)):
        try:
            numbers[name] = kind(values[name])
        except ValueError:
            raise ValueError(
                f"{name}:={values[name]}: not {'an integer' if kind is int else 'a number'}"
            ) from None
    return TrialRequest(
        study=values["study"], design=values["design"], grasp=values["grasp"], **numbers
    )


def trial_commands(values: dict[str, str]) -> dict[str, list[str]]:
    """Each node's command line after its executable for the launch arguments ``values``:
    the demo's (:func:`~tendon_grasp_ros.trial_processes.trial.trial_arguments`) with the params
    files read first. A trial that cannot run is refused as the demo refuses it."""
    req = trial_request(values)
    req.check()
    design = plan_trial(req.settings()).study.selected.name
    files = {node: [values[name]] for name, node in PARAMS_FILES.items() if values[name]}
    return trial_arguments(req, trial_tag(req, design), params_files=files)


def trial_nodes(context) -> list:
    from launch.actions import OpaqueFunction, RegisterEventHandler, Shutdown, TimerAction
    from launch.event_handlers import OnProcessExit, OnProcessIO
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    values = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    commands = trial_commands(values)

    def node(name: str, **kwargs) -> Node:
        return Node(
            package=PACKAGE, executable=name, arguments=commands[name], output="screen", **kwargs
        )

    rig = node("sim_rig")
    trial = [
        node("theory_node"),
        node("experiment_node", on_exit=Shutdown(reason="the trial has ended")),
    ]
    started: list[bool] = []
    seen = [""]

    def on_rig_output(event):
        """The theory and experiment nodes once the rig is ready, as the demo starts them:
        an experiment node on simulated time before the rig's /clock would record the
        rig's first messages at time 0."""
        if started:
            return None
        seen[0] = (seen[0] + event.text.decode(errors="replace"))[-4096:]
        if READY_LINE not in seen[0]:
            return None
        started.append(True)
        return trial

    def unless_started(reason: str):
        """A launch event's answer: the launch ends when the rig did not become ready."""
        return lambda *_: None if started else [Shutdown(reason=reason)]

    return [
        RegisterEventHandler(OnProcessIO(target_action=rig, on_stdout=on_rig_output)),
        RegisterEventHandler(
            OnProcessExit(
                target_action=rig,
                on_exit=unless_started("the simulated rig ended before it was ready"),
            )
        ),
        rig,
        TimerAction(
            period=READY_TIMEOUT_S,
            actions=[
                OpaqueFunction(
                    function=unless_started(
                        f"the simulated rig was not ready within {READY_TIMEOUT_S:.0f} s"
                    )
                )
            ],
        ),
    ]


def generate_launch_description():
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    return LaunchDescription(
        [
            *(DeclareLaunchArgument(n, default_value=d, description=t) for n, d, t in ARGUMENTS),
            OpaqueFunction(function=trial_nodes),
        ]
    )

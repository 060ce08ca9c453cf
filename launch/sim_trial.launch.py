"""A grasp trial on the simulated rig: ``sim_rig``, ``theory_node`` and ``experiment_node``.

    ros2 launch tendon_grasp_ros sim_trial.launch.py [grasp:=grasp_1] [design:=NAME]
        [study:=FILE] [max_steps:=24] [real_time_factor:=1.0] [jr3_rate_hz:=100.0]
        [rig_params_file:=FILE] [theory_params_file:=FILE] [experiment_params_file:=FILE]

The nodes ``tendon-grasp demo`` runs, as a ROS launch: the simulated rig (motor array on a
virtual CAN bus, the tension controller and JR3 nodes, ``/clock``), the theory node latching
the prediction and the experiment node, which starts the trial by itself (simulated time),
records the bag under ``runs/`` and ends the launch when the trial is over. The study,
design and grasp go to all three; the params files are read before them (``rig_params_file``
by the rig's ``tension_controller`` and ``jr3_node``, after the package's own files), so the
launch arguments win. ``ros2 launch ... --show-args`` lists the arguments.
"""

from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

PACKAGE = "tendon_grasp_ros"
#: name, default, description
ARGUMENTS = (
    ("study", "", "study YAML; empty: the package's config/study.yaml"),
    ("design", "", "design of the study; empty: the study's selected design"),
    ("grasp", "grasp_1", "grasp of the study"),
    ("max_steps", "24", "vertex pairs of a quick subset; 0: every pair (162 s by default)"),
    ("real_time_factor", "1.0", "simulated s per wall s of the simulated rig"),
    ("jr3_rate_hz", "100.0", "rate of /jr3/wrench (Hz; the paper's 100 Hz, as the demo)"),
    ("rig_params_file", "", "params file of the rig's tension_controller and jr3_node"),
    ("theory_params_file", "", "params file of theory_node"),
    ("experiment_params_file", "", "params file of experiment_node"),
)


def launch_values(context) -> dict[str, str]:
    """The launch arguments as given; a params file that is not a file, a number that is
    not one, is refused here (``launch_ros`` would skip a missing file with a warning)."""
    values = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    for name, value in values.items():
        if name.endswith("_params_file") and value and not Path(value).is_file():
            raise ValueError(f"{name}:={value}: no such file")
    for name, kind in (("max_steps", int), ("real_time_factor", float), ("jr3_rate_hz", float)):
        try:
            kind(values[name])
        except ValueError:
            raise ValueError(
                f"{name}:={values[name]}: not {'an integer' if kind is int else 'a number'}"
            ) from None
    return values


def text(value: str) -> ParameterValue:
    """A string parameter as given (launch would read ``on`` or ``1e3`` as YAML)."""
    return ParameterValue(value, value_type=str)


def trial_nodes(context) -> list[Node]:
    v = launch_values(context)
    rig_args = ["--grasp", v["grasp"], "--real-time-factor", v["real_time_factor"]]
    for name in ("study", "design"):
        if v[name]:
            rig_args += [f"--{name}", v[name]]
    files = {k: [v[k]] if v[k] else [] for k in v if k.endswith("_params_file")}
    trial = {"study": text(v["study"]), "design": text(v["design"]), "grasp": text(v["grasp"])}
    return [
        Node(
            package=PACKAGE,
            executable="sim_rig",
            arguments=rig_args,
            parameters=[*files["rig_params_file"], {"publish_rate_hz": float(v["jr3_rate_hz"])}],
            output="screen",
        ),
        Node(
            package=PACKAGE,
            executable="theory_node",
            parameters=[*files["theory_params_file"], trial],
            output="screen",
        ),
        Node(
            package=PACKAGE,
            executable="experiment_node",
            parameters=[
                *files["experiment_params_file"],
                {
                    **trial,
                    "max_steps": int(v["max_steps"]),
                    # the rig's sample stamps and the phase markers share the rig's clock
                    "use_sim_time": True,
                    "autostart": True,
                    "exit_when_done": True,
                },
            ],
            output="screen",
            on_exit=Shutdown(reason="the trial has ended"),
        ),
    ]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription(
        [
            *(DeclareLaunchArgument(n, default_value=d, description=t) for n, d, t in ARGUMENTS),
            OpaqueFunction(function=trial_nodes),
        ]
    )

"""The real rig: ``tension_controller`` (``driver: can``), ``jr3_node`` (``driver: pci``),
``theory_node`` and ``experiment_node``.

    ros2 launch tendon_grasp_ros rig.launch.py [grasp:=grasp_1] [design:=NAME] [study:=FILE]
        [max_steps:=0] [autostart:=false] [controller_params_file:=FILE]
        [jr3_params_file:=FILE] [theory_params_file:=FILE] [experiment_params_file:=FILE]

The controller drives the motor array on SocketCAN (``rig.yaml``: ``can0``, the DBC, the
tendon-to-channel map) and starts disabled; the JR3 node reads the receiver card
(``/dev/jr3``). A device that cannot be opened ends its node with one line and status 2.
The theory node latches the prediction of the study's design and grasp; the experiment
node waits for ``ros2 service call /experiment_node/start std_srvs/srv/Trigger`` (or
``autostart:=true``) and records the trial under ``runs/``. The params files are read
first (the controller's and the JR3's default to the package's ``config/`` files), then
the launch arguments and the drivers, which win.
"""

from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from tendon_grasp_ros.common.paths import config_file

PACKAGE = "tendon_grasp_ros"
#: name, default, description
ARGUMENTS = (
    ("study", "", "study YAML; empty: the package's config/study.yaml"),
    ("design", "", "design of the study; empty: the study's selected design"),
    ("grasp", "grasp_1", "grasp of the study"),
    ("max_steps", "0", "vertex pairs of a quick subset; 0: every pair (162 s by default)"),
    ("autostart", "false", "true: the experiment node starts the trial by itself"),
    (
        "controller_params_file",
        str(config_file("tension_controller.yaml")),
        "params file of tension_controller",
    ),
    ("jr3_params_file", str(config_file("jr3.yaml")), "params file of jr3_node"),
    ("theory_params_file", "", "params file of theory_node"),
    ("experiment_params_file", "", "params file of experiment_node"),
)


def launch_values(context) -> dict[str, str]:
    """The launch arguments as given; a params file that is not a file, a value that is
    not of its kind, is refused here (``launch_ros`` would skip a missing file with a
    warning)."""
    values = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    for name, value in values.items():
        if name.endswith("_params_file") and value and not Path(value).is_file():
            raise ValueError(f"{name}:={value}: no such file")
    try:
        int(values["max_steps"])
    except ValueError:
        raise ValueError(f"max_steps:={values['max_steps']}: not an integer") from None
    if values["autostart"] not in ("true", "false"):
        raise ValueError(f"autostart:={values['autostart']}: choose true or false")
    return values


def text(value: str) -> ParameterValue:
    """A string parameter as given (launch would read ``on`` or ``1e3`` as YAML)."""
    return ParameterValue(value, value_type=str)


def rig_nodes(context) -> list[Node]:
    v = launch_values(context)
    files = {k: [v[k]] if v[k] else [] for k in v if k.endswith("_params_file")}
    trial = {"study": text(v["study"]), "design": text(v["design"]), "grasp": text(v["grasp"])}
    return [
        Node(
            package=PACKAGE,
            executable="tension_controller",
            parameters=[*files["controller_params_file"], {"driver": "can"}],
            output="screen",
        ),
        Node(
            package=PACKAGE,
            executable="jr3_node",
            parameters=[*files["jr3_params_file"], {"driver": "pci"}],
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
                    "autostart": v["autostart"] == "true",
                },
            ],
            output="screen",
        ),
    ]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription(
        [
            *(DeclareLaunchArgument(n, default_value=d, description=t) for n, d, t in ARGUMENTS),
            OpaqueFunction(function=rig_nodes),
        ]
    )

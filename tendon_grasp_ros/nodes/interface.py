"""What each node of the package offers on the ROS graph: its topics, services and clients,
each with its type, QoS profile and content.

The nodes create these endpoints in their constructors; this table says the same in one
place, for ``docs/ros-interface.md`` (``scripts/gen_ros_interface.py`` renders it with each
node's parameter table). ``test/nodes/test_ros_interface_doc.py`` holds the table to the nodes'
own ``create_publisher`` / ``create_subscription`` / ``create_service`` / ``create_client``
calls, so a node that gains, loses or changes an endpoint fails there until this table says
so. Pure data: importing it starts nothing and needs no ROS.

A QoS is named as the node's code names it: a profile of
:mod:`~tendon_grasp_ros.nodes.ros_common` (``STREAM_QOS``, ...), ``depth 10`` (rclpy's
default profile with that depth), ``services default`` (rclpy's service profile) or
``as recorded`` (the replay node's: the QoS the recorded publisher offered).
"""

from __future__ import annotations

from dataclasses import dataclass

#: The kinds of endpoint, in the order a node's table lists them.
KINDS = ("publishes", "subscribes", "serves", "calls")


@dataclass(frozen=True)
class Endpoint:
    """One topic or service of a node.

    ``name`` is absolute (a node's private ``~/x`` written out as ``/<node>/x``);
    ``<grasp>`` and ``<k>`` stand for a grasp of the study and a finger number, ``<topic>``
    for any recorded topic. ``via`` names what creates the endpoint when the node's own
    code does not (``use_sim_time``: rclpy's time source subscribes to ``/clock``)."""

    kind: str
    name: str
    type: str
    qos: str
    content: str
    via: str = ""


@dataclass(frozen=True)
class NodeInterface:
    """A node: its name, the modules whose code creates its endpoints, the executables it
    runs in, whether it is a managed (lifecycle) node, what it does, and its endpoints."""

    node: str
    modules: tuple[str, ...]
    executables: tuple[str, ...]
    summary: str
    endpoints: tuple[Endpoint, ...]
    lifecycle: bool = False


def _pub(name, type_, qos, content, via=""):
    return Endpoint("publishes", name, type_, qos, content, via)


def _sub(name, type_, qos, content, via=""):
    return Endpoint("subscribes", name, type_, qos, content, via)


def _srv(name, type_, qos, content):
    return Endpoint("serves", name, type_, qos, content)


def _cli(name, type_, qos, content):
    return Endpoint("calls", name, type_, qos, content)


JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH = "geometry_msgs/msg/WrenchStamped"
ARRAY = "std_msgs/msg/Float64MultiArray"
STRING = "std_msgs/msg/String"
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"
TRIGGER = "std_srvs/srv/Trigger"
SET_BOOL = "std_srvs/srv/SetBool"
CHANGE_STATE = "lifecycle_msgs/srv/ChangeState"

_THEORY = (
    _pub(
        "/theory/<grasp>/grasp_wrench_vertices",
        ARRAY,
        "LATCHED_QOS",
        "vertex x `[fx, fy, fz, tx/L, ty/L, tz/L]` (N) of the predicted grasp wrench set",
    ),
    _pub(
        "/theory/<grasp>/finger_<k>/force_vertices",
        ARRAY,
        "LATCHED_QOS",
        "vertex x force (N) of finger k's feasible object force set",
    ),
    _pub(
        "/theory/<grasp>/finger_<k>/vertex_tensions",
        ARRAY,
        "LATCHED_QOS",
        "vertex x tendon tensions (N) that produce each vertex; the tendon dimension's label"
        " lists the tendon names",
    ),
    _pub(
        "/theory/<grasp>/quality",
        ARRAY,
        "LATCHED_QOS",
        "`[quality N, volume N^d, dimension]`",
    ),
    _pub(
        "/theory/<grasp>/summary",
        STRING,
        "LATCHED_QOS",
        "JSON of the prediction: quality, volume, dimension, design, L, tendon names",
    ),
    _pub(
        "/theory/<grasp>/force_set_marker",
        "visualization_msgs/msg/MarkerArray",
        "LATCHED_QOS",
        "the 3-D force portion as a TRIANGLE_LIST in `jr3_sensor` (RViz, Foxglove)",
    ),
)

TENSION_CONTROLLER = NodeInterface(
    node="tension_controller",
    modules=("tendon_grasp_ros.nodes.tension_controller",),
    executables=("tension_controller", "sim_rig"),
    summary=(
        "The 100 Hz PI tension loop of the motor array over CAN (`driver: can`, SocketCAN),"
        " or of the simulated rig's drivers (`driver: sim`, inside `sim_rig`). It starts"
        " disabled and follows only the set-points of the session its `~/enable` opened."
    ),
    lifecycle=True,
    endpoints=(
        _pub(
            "/tendons/tension",
            JOINT_STATE,
            "STREAM_QOS",
            "effort = load-cell tension (N) per tendon, stamped with the telemetry's time;"
            " new telemetry only (about 100 Hz)",
        ),
        _pub(
            "/tendons/motor_command",
            JOINT_STATE,
            "STREAM_QOS",
            "effort = motor current command (A), 0 while disabled or faulted; each loop"
            " period, and once more when a fault latches (its zero, published at once by the"
            " thread that found it and stamped then)",
        ),
        _pub(
            "/tendons/controller_state",
            ARRAY,
            "STREAM_QOS",
            "rows `setpoint_n, error_n, integral_a, output_a, saturated` x tendons (labels in"
            " the layout), each loop period",
        ),
        _pub(
            "/diagnostics",
            DIAGNOSTICS,
            "DIAGNOSTICS_QOS",
            "loop period p50/p99/max, overruns, `exec_p99_s`, frame loss, CAN error frames,"
            " bus state, the latched fault in full (ERROR); each `diagnostics_period_s`",
        ),
        _pub(
            "/tension_controller/state",
            STRING,
            "LATCHED_QOS",
            "JSON `{node, rig_id, lifecycle, enabled, fault, session_open, refused_setpoints,"
            " rate_hz, achieved_rate_hz, setpoint_publishers, realtime, published, limits}`:"
            " `limits` every protective limit in force with rig.yaml's absolute limits and"
            " the files they came from, `published` `{topic: [count, stamp_ns]}` of its"
            " streams; at once on every lifecycle, enable or fault change, and each"
            " diagnostics period",
        ),
        _sub(
            "/tendons/setpoint",
            JOINT_STATE,
            "SETPOINT_QOS",
            "name = tendons, effort = tension set-point (N), `header.frame_id` = the session"
            " token `~/enable` answered; others are refused and counted. Stale set-points"
            " fall back to the pretension",
        ),
        _sub(
            "/emergency_stop",
            "std_msgs/msg/Empty",
            "ESTOP_QOS",
            "an e-stop from any node or button, acted on at once in every state:"
            " `ros2 topic pub --once /emergency_stop std_msgs/msg/Empty`",
        ),
        _srv(
            "/tension_controller/enable",
            SET_BOOL,
            "SERVICE_QOS",
            "true: enable, opening a set-point session (`enabled: session session-<16 hex"
            " digits> ...`); refused while a fault is latched or another session is in use."
            " false: disable",
        ),
        _srv(
            "/tension_controller/release",
            TRIGGER,
            "SERVICE_QOS",
            "end the session: the tendons hold the pretension, still enabled",
        ),
        _srv(
            "/tension_controller/emergency_stop",
            TRIGGER,
            "SERVICE_QOS",
            "every motor to zero, the fault latched until `~/clear_fault`",
        ),
        _srv(
            "/tension_controller/clear_fault",
            TRIGGER,
            "SERVICE_QOS",
            "release a latched fault; refused while the bus has not confirmed the safe state",
        ),
    ),
)

JR3_NODE = NodeInterface(
    node="jr3_node",
    modules=("tendon_grasp_ros.nodes.jr3_node",),
    executables=("jr3_node", "sim_rig"),
    summary=(
        "The JR3 6-axis force/torque sensor under the object: the receiver card"
        " (`driver: pci`, `/dev/jr3`) or the simulated rig's sensor (`driver: sim`)."
    ),
    lifecycle=True,
    endpoints=(
        _pub(
            "/jr3/wrench",
            WRENCH,
            "STREAM_QOS",
            "force (N), torque (N·m) in `jr3_sensor`, stamped with the sample's time, minus"
            " the bias of the last tare; valid samples only, at `publish_rate_hz`",
        ),
        _pub(
            "/jr3/wrench_saturated",
            WRENCH,
            "STREAM_QOS",
            "samples with an axis at full scale (never on `/jr3/wrench`)",
        ),
        _pub(
            "/diagnostics",
            DIAGNOSTICS,
            "DIAGNOSTICS_QOS",
            "saturation counts (ERROR when saturated, WARN near it), `sample_rate_hz` (WARN"
            " below 90 % of `publish_rate_hz`); each `diagnostics_period_s`",
        ),
        _pub(
            "/jr3_node/state",
            STRING,
            "LATCHED_QOS",
            "JSON `{node, rig_id, rate_hz, realtime, achieved_rate_hz, saturated, lifecycle,"
            " published, tares, tared_at_s, filter_stage}`, each diagnostics period",
        ),
        _srv(
            "/jr3_node/bias",
            TRIGGER,
            "services default",
            "tare: answers `bias: force [fx, fy, fz] N, torque [mx, my, mz] N m` and the"
            " number of samples averaged",
        ),
    ),
)

THEORY_NODE = NodeInterface(
    node="theory_node",
    modules=("tendon_grasp_ros.nodes.theory_node",),
    executables=("theory_node",),
    summary=(
        "The predicted grasp wrench sets of a design, per grasp of the study (every grasp,"
        " or the one named by `grasp`), latched for the rig and for RViz or Foxglove."
    ),
    endpoints=(
        *_THEORY,
        _srv(
            "/theory_node/recompute",
            TRIGGER,
            "services default",
            "reload the study and republish after `ros2 param set` (a design, a"
            " `losses_file` from `tendon-grasp calibrate --out`)",
        ),
    ),
)

_RECORDED = "recorded into the trial's bag"
EXPERIMENT_NODE = NodeInterface(
    node="experiment_node",
    modules=("tendon_grasp_ros.nodes.experiment_node",),
    executables=("experiment_node",),
    summary=(
        "Runs a grasp trial: waits for one rig, enables the controller, settles at the"
        " pretension, tares the JR3, walks the plan of vertex pairs at 100 Hz, supervises the"
        " rig and records every topic below to one bag, then analyses it."
    ),
    endpoints=(
        _pub(
            "/tendons/setpoint",
            JOINT_STATE,
            "EVENT_QOS",
            "the plan's tension set-points (N) at 100 Hz, carrying the session token as"
            " `header.frame_id`",
        ),
        _pub(
            "/experiment/phase",
            STRING,
            "EVENT_QOS",
            'JSON marker `{"step", "phase", "pair", "attempt", "t"}` when a phase begins (`t`'
            " on the stamps' base, s; `attempt` counts a step run again); an abort adds an"
            ' `aborted` marker with `"reasons"`',
        ),
        _pub(
            "/experiment/progress",
            STRING,
            "LATCHED_QOS",
            "JSON `{progress, state, phase, step, steps}` at 10 Hz and at the end (`state`"
            " `done` or `aborted`)",
        ),
        _pub(
            "/experiment/measured_vertex",
            STRING,
            "LATCHED_QOS",
            "JSON `{step, attempt, pair, wrench, samples, frame_id}` of each hold as it is"
            " accepted: its mean wrench (N, N·m, the JR3 frame), as the analysis takes it",
        ),
        _pub(
            "/experiment/measured_set",
            ARRAY,
            "LATCHED_QOS",
            "the measured vertices so far, k x 6 (N, N·m), in the order accepted",
        ),
        _pub(
            "/experiment/measured_quality",
            ARRAY,
            "LATCHED_QOS",
            "`[measured quality (N), predicted quality of the same pairs (N), ratio, measured"
            " volume, predicted volume (N^d), ratio, vertices]` after each accepted hold (NaN"
            " while the vertices span no hull); the last is the analysis's",
        ),
        _pub(
            "/experiment/measured_set_marker",
            "visualization_msgs/msg/MarkerArray",
            "LATCHED_QOS",
            "in `jr3_sensor`: the predicted force portion (ns `predicted`), the measured one"
            " so far (ns `measured`) and the measured vertices' forces (ns"
            " `measured_vertices`), for RViz and Foxglove",
        ),
        _sub("/tendons/tension", JOINT_STATE, "EVENT_QOS", f"supervised and {_RECORDED}"),
        _sub(
            "/tendons/motor_command",
            JOINT_STATE,
            "EVENT_QOS",
            f"the controller's rate is judged from its stamps; {_RECORDED}",
        ),
        _sub("/tendons/controller_state", ARRAY, "EVENT_QOS", _RECORDED),
        _sub("/jr3/wrench", WRENCH, "EVENT_QOS", f"supervised and {_RECORDED}"),
        _sub(
            "/jr3/wrench_saturated",
            WRENCH,
            "EVENT_QOS",
            f"a saturated sample aborts the trial at once (`saturation_abort_s` 0); {_RECORDED}",
        ),
        _sub("/diagnostics", DIAGNOSTICS, "EVENT_QOS", _RECORDED),
        _sub(
            "/tension_controller/state",
            STRING,
            "LATCHED_QOS",
            f"the rig's id, enable, fault, lifecycle and counts; {_RECORDED}",
        ),
        _sub("/jr3_node/state", STRING, "LATCHED_QOS", f"the JR3's id, tares; {_RECORDED}"),
        _sub(
            "/sim_rig/state",
            STRING,
            "LATCHED_QOS",
            f"the simulated clock's lag (a simulated rig only); {_RECORDED}",
        ),
        *(_sub(e.name, e.type, "LATCHED_QOS", f"the prediction; {_RECORDED}") for e in _THEORY),
        _sub(
            "/clock",
            "rosgraph_msgs/msg/Clock",
            "rclpy time source",
            "simulated time on a simulated rig (the node stops following it after its trial)",
            via="use_sim_time",
        ),
        _srv(
            "/experiment_node/start",
            TRIGGER,
            "services default",
            "start the trial (on simulated time before the rig's first `/clock`, it starts on"
            " the first tick)",
        ),
        _srv(
            "/experiment_node/preflight",
            TRIGGER,
            "services default",
            "the rig's pre-flight now (`tendon-grasp preflight`'s seven checks, one line each"
            " in the answer; success only when every check passes); refused while a trial"
            " runs, which runs its own before it enables the motors",
        ),
        _srv(
            "/experiment_node/pause",
            SET_BOOL,
            "services default",
            "true pauses, false resumes",
        ),
        _srv(
            "/experiment_node/abort",
            TRIGGER,
            "services default",
            "ramp every tendon back to the pretension and end the trial, invalid (refused"
            " once the trial has ended)",
        ),
        _cli("/tension_controller/enable", SET_BOOL, "services default", "enable, disable"),
        _cli(
            "/tension_controller/release",
            TRIGGER,
            "services default",
            "end its session when the trial ends done",
        ),
        _cli("/jr3_node/bias", TRIGGER, "services default", "tare at the pretension"),
        _cli(
            "/tension_controller/change_state",
            CHANGE_STATE,
            "services default",
            "bring an inactive or unconfigured controller of its rig to active",
        ),
        _cli(
            "/jr3_node/change_state",
            CHANGE_STATE,
            "services default",
            "bring an inactive or unconfigured JR3 node of its rig to active",
        ),
    ),
)

SIM_RIG = NodeInterface(
    node="sim_rig",
    modules=("tendon_grasp_ros.nodes.sim_rig", "tendon_grasp_ros.nodes.sim_faults"),
    executables=("sim_rig",),
    summary=(
        "The simulated rig in one process: its physics, the motor firmware on a virtual CAN"
        " bus, and the `tension_controller` and `jr3_node` nodes above (`driver: sim`). The"
        " node `sim_rig` holds the rig's build settings (read-only) and its fault injector"
        " (parameters applied when set), and publishes the simulated clock."
    ),
    endpoints=(
        _pub(
            "/clock",
            "rosgraph_msgs/msg/Clock",
            "depth 10",
            "simulated time, at every real-time factor: a tick each 5 ms of simulated time"
            " (10 ms above x5), published once the physics reaches it, its value exact",
        ),
        _pub(
            "/sim_rig/state",
            STRING,
            "LATCHED_QOS",
            "JSON `{rig_id, real_time_factor, behind_s, max_behind_s, given_up_s,"
            " achieved_factor, host_wait_s, recent_given_up_s, clock_lag_limit_s, lagging,"
            " faults, faults_changed_s, rig}` (`rig`: the simulated rig's record, its seed and"
            " a digest of its sim config), 4 Hz of wall time and at once when an injected"
            " fault changes",
        ),
        _pub(
            "/diagnostics",
            DIAGNOSTICS,
            "DIAGNOSTICS_QOS",
            "`sim_rig: clock`: ERROR while the simulated clock lags or gave time up within"
            " the last 10 s; each second",
        ),
        _srv(
            "/sim_rig/clear_faults",
            TRIGGER,
            "services default",
            "clear every injected fault and reset the fault parameters (the controller's"
            " latched fault stays until `/tension_controller/clear_fault`)",
        ),
    ),
)

REPLAY_NODE = NodeInterface(
    node="replay_node",
    modules=("tendon_grasp_ros.nodes.replay_node",),
    executables=("replay_node",),
    summary=(
        "Republishes a recorded bag with its recorded timing. It never commands a rig: the"
        " set-points and the e-stop are left out unless `actuator_topics`, and then only"
        " while no tension controller is on the graph."
    ),
    endpoints=(
        _pub(
            "<topic>",
            "as recorded",
            "as recorded",
            "every chosen topic of the bag (`topics`), latched topics latched again",
        ),
    ),
)

#: Every node of the package, in the order the reference lists them.
NODES: tuple[NodeInterface, ...] = (
    TENSION_CONTROLLER,
    JR3_NODE,
    SIM_RIG,
    THEORY_NODE,
    EXPERIMENT_NODE,
    REPLAY_NODE,
)


def interfaces() -> dict[str, NodeInterface]:
    """Node name -> its interface."""
    return {n.node: n for n in NODES}

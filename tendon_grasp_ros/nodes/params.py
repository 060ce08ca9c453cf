"""The parameter tables of the package's nodes: one row (:class:`Param`) per parameter,
each node's string choices and its consistency checks, held in one :class:`NodeTable` per
node (:func:`node_tables`).

Each node declares its table (:func:`~tendon_grasp_ros.nodes.ros_common.declare`), and
:mod:`~tendon_grasp_ros.nodes.params_check` holds params files and ``-p`` arguments to every
table before rclpy reads them: a process checks the sections of every node of the package,
not only its own, so the tables are here, below the nodes, where any node's process reads
them without importing another node (``test/project/test_layers.py`` keeps the nodes free of import
circles). ``docs/ros-interface.md`` lists them (``scripts/gen_ros_interface.py``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from tendon_grasp_ros.common.config_loader import ConfigError
from tendon_grasp_ros.control.pi import ANTIWINDUP_MODES, PiConfig
from tendon_grasp_ros.control.setpoint_session import SESSION_TIMEOUT_S
from tendon_grasp_ros.experiment.request import TrialRequest, TrialSettings
from tendon_grasp_ros.experiment.trial_session import SUBSETS
from tendon_grasp_ros.hardware.factory import JR3S, MOTOR_ARRAYS
from tendon_grasp_ros.hardware.rig_config import BUS_INTERFACES
from tendon_grasp_ros.hardware.rig_config import PHYSICAL_MAX_CURRENT_A as MAX_A


@dataclass(frozen=True)
class Param:
    """A parameter to declare: default, description, optional range (inclusive)."""

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = True


#: Parameters every rclpy node declares itself.
STANDARD_PARAMS = (
    Param("use_sim_time", False, "use the /clock topic"),
    Param("start_type_description_service", True, "offer the type description service"),
)
#: Parameter name prefixes rclpy handles itself (QoS overrides of publishers/subscriptions).
STANDARD_PREFIXES = ("qos_overrides.",)


@dataclass(frozen=True)
class NodeTable:
    """What a node accepts: its parameters, string choices and a consistency check.

    ``check(values, refuse)`` gets the node's values (defaults, then the file's) and calls
    ``refuse(param, message)`` (which raises) for a refused combination.
    """

    node: str
    params: tuple[Param, ...]
    choices: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    non_empty: tuple[str, ...] = ()
    check: Callable[[dict[str, Any], Callable[[str, str], None]], None] | None = None

    def param(self, name: str) -> Param | None:
        for p in (*self.params, *STANDARD_PARAMS):
            if p.name == name:
                return p
        return None

    @property
    def names(self) -> list[str]:
        return [p.name for p in (*self.params, *STANDARD_PARAMS)]


# --------------------------------------------------------------------------- tension_controller

LIVE = dict(read_only=False)
#: The controller's defaults are PiConfig's, held once (config/tension_controller.yaml
#: documents the same values)
PI = PiConfig()
# fmt: off
TENSION_CONTROLLER_PARAMS = (
    Param("driver", "can", "motor array driver: can (SocketCAN rig) | sim (simulated rig)"),
    Param("rig_config", "", "rig.yaml path; empty: the package's config/rig.yaml"),
    Param("can_interface", "", "python-can interface; empty: rig.yaml bus.interface"),
    Param("can_channel", "", "CAN channel, e.g. can0; empty: rig.yaml bus.channel"),
    Param("tendon_names", [""], "tendons to control; ['']: all of rig.yaml channels"),
    Param("motor_channels", [-1], "motor channel per tendon; [-1]: from rig.yaml"),
    Param("rate_hz", 100.0, "control loop rate (Hz)", 10.0, 1000.0),
    Param("spin_margin_s", 0.002, "wall clock: wake this early, poll to the deadline (s)",
          0.0, 0.005),
    Param("thread_priority", 0, "SCHED_FIFO priority of the control loop thread, 1-99 (50:"
          " ros2_control's); 0: normal scheduling; refused by the system: normal, warned",
          0, 99),
    Param("process_priority", 0, "SCHED_FIFO priority of the process's other threads, below"
          " thread_priority (10 beside 50), so no holder of Python's lock waits behind a"
          " normal process; 0: normal scheduling",
          0, 98),
    Param("kp_a_per_n", PI.kp_a_per_n, "proportional gain (A/N); finite", 0.0, 10.0, **LIVE),
    Param("ki_a_per_n_s", PI.ki_a_per_n_s, "integral gain (A/(N s)); finite", 0.0, 100.0, **LIVE),
    Param("antiwindup", PI.antiwindup, "back_calculation | conditional_integration | none",
          **LIVE),
    Param("tracking_time_constant_s", PI.tracking_time_constant_s,
          "back-calculation tracking time (s)", 1e-4, 10.0,
          **LIVE),
    Param("reference_time_constant_s", PI.reference_time_constant_s,
          "drive reference model for the P and I terms (s); "
          "0: raw error", 0.0, 1.0, **LIVE),
    Param("max_output_step_a", PI.max_output_step_a,
          "largest change of the current command per step (A;"
          " 0: any)", 0.0, 10.0, **LIVE),
    Param("output_min_a", PI.output_min_a, "lowest motor current command (A); >= 0 unless rig.yaml"
          " limits.drivers_can_push", -MAX_A, MAX_A, **LIVE),
    Param("output_max_a", PI.output_max_a, "highest motor current command (A); at most rig.yaml"
          " limits.current_limit_a", 0.0, MAX_A, **LIVE),
    Param("pretension_n", PI.pretension_n,
          "floor of every set-point (N); below every ceiling", 0.0, 10.0,
          **LIVE),
    Param("tension_ceiling_n", [PI.tension_ceiling_n],
          "set-point ceiling (N): one value or one per tendon,"
          " each finite, > 0 and at most rig.yaml limits.tension_ceiling_n", **LIVE),
    Param("max_dt_s", PI.max_dt_s,
          "longest step integrated (s); longer ones are clamped", 1e-3, 1.0,
          **LIVE),
    Param("torque_constant_nm_per_a", PI.motor.torque_constant_nm_per_a,
          "feed-forward motor k_t (N m/A)", 1e-4, 10.0,
          **LIVE),
    Param("spool_radius_m", PI.motor.spool_radius_m,
          "feed-forward spool radius (m)", 1e-4, 0.1, **LIVE),
    Param("setpoint_timeout_s", 0.5, "no set-point for this long: pretension (s; 0: never)",
          0.0, 60.0, **LIVE),
    Param("session_timeout_s", SESSION_TIMEOUT_S, "a set-point session with no set-point of it"
          " for this long ends; the tendons hold the pretension until a new ~/enable (s)",
          0.05, 60.0),
    Param("stale_telemetry_s", 0.05, "older telemetry trips the motors (s)", 0.005, 1.0),
    Param("telemetry_timeout_s", 0.0, "motor-array watchdog: telemetry older than this trips"
          " (s; 0: rig.yaml motor.telemetry_timeout_s)", 0.0, 10.0),
    Param("diagnostics_period_s", 1.0, "period of /diagnostics (s)", 0.1, 10.0),
    Param("rig_id", "tendon_rig", "identity of this rig, shared by its nodes; the experiment"
          " node checks it (sim_rig sets a unique one)"),
    Param("exclusive_setpoints", True, "refuse set-points while more than one node publishes"
          " /tendons/setpoint (they fall back to the pretension)"),
    Param("autostart", True, "configure and activate at start; false: wait, unconfigured,"
          " for the lifecycle transitions"),
)
# fmt: on


# --------------------------------------------------------------------------- jr3_node

JR3_NODE_PARAMS = (
    Param("driver", "pci", "JR3 driver: pci (receiver card) | sim (simulated rig)"),
    Param("rig_config", "", "rig.yaml path (jr3 section); empty: the package's config/rig.yaml"),
    Param("frame_id", "jr3_sensor", "frame of the wrenches (sensor = object frame)"),
    Param(
        "publish_rate_hz",
        250.0,
        "publish rate of /jr3/wrench (Hz); the default is one the node holds at normal"
        " priority, also beside busy processes; 1 kHz needs thread_priority and"
        " process_priority (e.g. 49 and 10)",
        1.0,
        1000.0,
    ),
    Param(
        "thread_priority",
        0,
        "SCHED_FIFO priority of the stream's thread, 1-99, below the control loop's; 0:"
        " normal scheduling; refused by the system: normal, warned",
        0,
        99,
    ),
    Param(
        "process_priority",
        0,
        "SCHED_FIFO priority of the process's other threads, below thread_priority; 0:"
        " normal scheduling (beside the controller in sim_rig, the controller's sets it)",
        0,
        98,
    ),
    Param(
        "filter_stage", 2, "JR3 low-pass stage: 0 none, n: 500/4^(n-1) Hz", 0, 6, read_only=False
    ),
    Param("tare_samples", 50, "readings averaged by ~/bias", 1, 10000, read_only=False),
    Param("tare_on_start", False, "tare once at start (object unloaded)"),
    Param("diagnostics_period_s", 1.0, "period of /diagnostics (s)", 0.1, 10.0),
    Param(
        "rig_id",
        "tendon_rig",
        "identity of this rig, shared by its nodes (sim_rig sets a unique one)",
    ),
    Param(
        "autostart",
        True,
        "configure and activate at start; false: wait, unconfigured, for the transitions",
    ),
)


# --------------------------------------------------------------------------- sim_rig

#: What the simulated rig is built from; read once, at start (read-only). The defaults of the
#: settings a trial gives are the trial request's (:class:`TrialRequest`); the telemetry
#: rate's 0 is the sim config's own (a trial asks for one).
SIM_RIG_SETTINGS = (
    Param("study", TrialRequest.study, "study YAML path; empty: the package's config/study.yaml"),
    Param("grasp", TrialRequest.grasp, "grasp of the study whose fingers are mounted"),
    Param("design", TrialRequest.design, "design of the study; empty: the study's own design"),
    Param(
        "sim_config",
        TrialRequest.sim_config,
        "sim YAML path; empty: the package's config/sim.yaml",
    ),
    Param("rig_config", "", "rig YAML path; empty: the package's config/rig.yaml"),
    Param(
        "real_time_factor",
        TrialRequest.real_time_factor,
        "simulated s per wall s: 1 real time, > 1 faster",
        0.01,
        1e3,
    ),
    Param(
        "telemetry_rate_hz",
        0.0,
        "load-cell telemetry rate of the simulated drivers (Hz); 0: the sim config's",
        0.0,
        10000.0,
    ),
    Param(
        "clock_lag_limit_s",
        TrialRequest.clock_lag_limit_s,
        "at a real-time factor <= 1, the simulated clock this far (wall s) behind the wall"
        " clock is a lag: diagnostics ERROR, /sim_rig/state lagging; a trial during which it"
        " lasts over a second, or time is given up, is invalid",
        0.001,
        10.0,
    ),
)
#: The fault parameters of the simulated rig (declared by the node once its rig is built,
#: read-write; :mod:`~tendon_grasp_ros.nodes.sim_faults` applies them).
SIM_RIG_FAULTS = (
    Param("fault_broken_tendons", [""], "tendons broken: tension zero, motor runs free",
          read_only=False),
    Param("fault_frozen_load_cells", [""], "load cells frozen at their reading",
          read_only=False),
    Param("fault_silent_tendons", [""], "tendons whose telemetry stops (drivers run on)",
          read_only=False),
    Param("fault_drop_probability", 0.0, "telemetry drop probability", 0.0, 1.0, read_only=False),
    Param("fault_bus_off", False, "the drivers go bus-off", read_only=False),
    Param("fault_external_wrench", [0.0] * 6, "external load on the object", read_only=False),
)  # fmt: skip


# --------------------------------------------------------------------------- theory_node

FRAME_ID = "jr3_sensor"  # default frame of the marker
MARKER_SCALE_M_PER_N = 0.005  # default marker length per newton
RW = {"read_only": False}
#: The theory node's parameters, writable: set them, then call ``~/recompute``.
THEORY_NODE_PARAMS = (
    Param("study", "", "study YAML path; empty: the package's config/study.yaml", **RW),
    Param("design", "", "design name; empty: the study's default design", **RW),
    Param("grasp", "", "grasp name; empty: every grasp of the study", **RW),
    Param("frame_id", FRAME_ID, "frame of the force-set marker", **RW),
    Param(
        "marker_scale_m_per_n",
        MARKER_SCALE_M_PER_N,
        "marker length per newton (m/N)",
        1e-6,
        1.0,
        **RW,
    ),
    Param("losses_file", "", "a rig's measured losses (calibrate --out); empty: none", **RW),
)


# --------------------------------------------------------------------------- experiment_node


def _settings_params() -> tuple[Param, ...]:
    defaults = TrialSettings()
    out = []
    for f in dataclasses.fields(TrialSettings):
        if f.name == "extra":
            continue
        low, high = TrialSettings.RANGES.get(f.name, (None, None))
        out.append(
            Param(f.name, getattr(defaults, f.name), TrialSettings.DESCRIPTIONS[f.name], low, high)
        )
    return tuple(out)


#: The experiment node's parameters: every :class:`TrialSettings` field (its default,
#: description and range held there), then the node's own.
EXPERIMENT_NODE_PARAMS = (
    *_settings_params(),
    Param("autostart", False, "start by itself (as ~/start)"),
    Param("exit_when_done", False, "exit after the trial"),
    Param("progress_stdout", False, "print progress lines on stdout"),
    Param(
        "liveness_wall_s",
        0.5,
        "no rig sample for this long in wall time (a stopped rig or clock) ends the trial at"
        " once (s)",
        0.05,
        60.0,
    ),
)
#: String parameters with a fixed set of values.
EXPERIMENT_NODE_CHOICES = {"subset": SUBSETS}


# --------------------------------------------------------------------------- replay_node

#: The replay node's parameters, read once at the start.
REPLAY_NODE_PARAMS = (
    Param("bag", "", "bag directory or .mcap file to replay (required)"),
    Param("rate", 1.0, "replay speed: 1.0 the recorded speed, 2.0 twice as fast; > 0"),
    Param("loop", False, "replay again from the start at the end"),
    Param("start_offset_s", 0.0, "skip this much of the recording's start (s); >= 0"),
    Param("topics", [""], "topics to replay; ['']: every recorded topic"),
    Param("exit_when_done", True, "exit when the replay has ended"),
    Param(
        "wait_for_subscribers_s",
        0.0,
        "wait up to this long for a subscriber on every topic before starting (s); 0: start"
        " at once",
    ),
    Param(
        "actuator_topics",
        False,
        "replay the set-points and the e-stop too, only while no tension controller is on"
        " the graph",
    ),
)


# --------------------------------------------------------------------------- checks


def _rig_check(values: dict[str, Any], problem: Callable[[str, str], None]):
    """The rig config named by ``rig_config`` ("" = the package's), or None if refused."""
    from tendon_grasp_ros.hardware import load_rig_config

    path = values.get("rig_config", "")
    try:
        return load_rig_config(path or None)
    except ConfigError as err:
        problem("rig_config", f"names a rig configuration that is refused ({err})")
    return None


def _controller_check(values: dict[str, Any], problem: Callable[[str, str], None]) -> None:
    from tendon_grasp_ros.control.pi import PiConfigError

    cfg = _rig_check(values, problem)
    if cfg is None:
        return
    if values["tendon_names"] != [""] and "" in values["tendon_names"]:
        problem("tendon_names", "mixes '' with names; expected [''] (every tendon) or names")
    if values["motor_channels"] != [-1] and not all(
        0 <= c <= 63 for c in values["motor_channels"]
    ):
        problem("motor_channels", "expected [-1] (channels from rig.yaml) or channels 0..63")
    names = [n for n in values["tendon_names"] if n]
    chans = [c for c in values["motor_channels"] if c >= 0]
    if chans and not names:
        problem(
            "motor_channels",
            "gives channels without tendon_names; expected [-1], or tendon_names as well",
        )
    if names and chans and len(names) != len(chans):
        problem(
            "motor_channels",
            f"gives {len(chans)} channels for {len(names)} tendon_names; expected one per name",
        )
    if len(set(names)) != len(names) or len(set(chans)) != len(chans):
        problem("tendon_names" if len(set(names)) != len(names) else "motor_channels",
                "repeats an entry; expected each tendon and channel once")  # fmt: skip
    if names and not chans:
        unknown = [n for n in names if n not in cfg.channels]
        if unknown:
            problem(
                "tendon_names",
                f"{unknown[0]!r} is not in {cfg.source} channels; expected names of "
                f"{', '.join(cfg.channels)} (or give motor_channels)",
            )
    tendons = len(names) if names else len(cfg.channels)
    ceiling = values["tension_ceiling_n"]
    if len(ceiling) not in (1, tendons):
        problem(
            "tension_ceiling_n",
            f"has {len(ceiling)} values for {tendons} tendons; expected one value or one per "
            "tendon",
        )
    try:
        PiConfig.from_flat(values, limits=cfg.limits)
    except PiConfigError as err:
        named = [p.name for p in TENSION_CONTROLLER_PARAMS if p.name in str(err)]
        problem(named[0] if named else "tension_ceiling_n", str(err))


def _jr3_check(values: dict[str, Any], problem: Callable[[str, str], None]) -> None:
    _rig_check(values, problem)


def _theory_check(values: dict[str, Any], problem: Callable[[str, str], None]) -> None:
    from tendon_grasp_ros.design.study import load_study

    try:
        study = load_study(values["study"] or None)
    except (ConfigError, ValueError) as err:
        problem("study", f"names a study that is refused ({err})")
        return
    if values["design"] and values["design"] not in study.designs:
        problem(
            "design",
            f"is not a design of {study.source}; expected one of " + ", ".join(study.designs),
        )
    grasps = [g.name for g in study.grasps]
    if values["grasp"] and values["grasp"] not in grasps:
        problem(
            "grasp",
            f"is not a grasp of {study.source}; expected one of " + ", ".join(grasps),
        )
    if values.get("losses_file"):
        from tendon_grasp_ros.design.rig_losses import load_losses

        try:
            load_losses(values["losses_file"])
        except (ConfigError, ValueError) as err:
            problem("losses_file", f"names a losses file that is refused ({err})")


# --------------------------------------------------------------------------- the tables

#: Node name -> its table, for every node of the package.
NODE_TABLES: dict[str, NodeTable] = {
    t.node: t
    for t in (
        NodeTable(
            "tension_controller",
            TENSION_CONTROLLER_PARAMS,
            {
                "driver": tuple(MOTOR_ARRAYS),
                "antiwindup": ANTIWINDUP_MODES,
                "can_interface": ("", *BUS_INTERFACES),
            },
            check=_controller_check,
        ),
        NodeTable(
            "jr3_node",
            JR3_NODE_PARAMS,
            {"driver": tuple(JR3S)},
            non_empty=("frame_id",),
            check=_jr3_check,
        ),
        NodeTable(
            "sim_rig",
            (*SIM_RIG_SETTINGS, Param("rig_id", "", "identity of this rig"), *SIM_RIG_FAULTS),
            non_empty=("grasp",),
        ),
        NodeTable("theory_node", THEORY_NODE_PARAMS, non_empty=("frame_id",), check=_theory_check),
        NodeTable(
            "experiment_node",
            EXPERIMENT_NODE_PARAMS,
            EXPERIMENT_NODE_CHOICES,
            non_empty=("grasp", "output_dir"),
        ),
        NodeTable("replay_node", REPLAY_NODE_PARAMS),
    )
}


def node_tables() -> dict[str, NodeTable]:
    """Node name -> its parameter table (:class:`NodeTable`), for every node of the package:
    what the params-file check holds files to, and what ``docs/ros-interface.md`` lists."""
    return dict(NODE_TABLES)


def known_nodes() -> list[str]:
    """Names of the nodes whose parameters are checked."""
    return list(NODE_TABLES)

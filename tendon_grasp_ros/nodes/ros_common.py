"""Small helpers shared by the rig nodes: QoS profiles, parameters, stamps, messages."""

from __future__ import annotations

import logging
import threading
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from tendon_grasp_ros.bag.cdr import (
    encode_float64_multi_array,
    encode_joint_state,
    encode_wrench_stamped,
)
from tendon_grasp_ros.bag.qos import INFINITE_S_NS, QosProfile
from tendon_grasp_ros.common import realtime
from tendon_grasp_ros.control import LoopTiming, TensionLoop
from tendon_grasp_ros.hardware import ConfigError, RigConfig, load_rig_config
from tendon_grasp_ros.nodes.params import Param

#: High-rate streams (tensions, commands, controller state, wrenches): reliable, so the
#: recorder and ``ros2 topic echo`` (both reliable by default) receive them; volatile.
STREAM_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST,
    depth=50,
    durability=DurabilityPolicy.VOLATILE,
)
#: Set-point subscription: best effort matches reliable and best-effort publishers alike;
#: only the newest set-point matters and stale ones fall back to the pretension.
SETPOINT_QOS = QoSProfile(
    reliability=ReliabilityPolicy.BEST_EFFORT,
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    durability=DurabilityPolicy.VOLATILE,
)
#: Predictions, plans and node states: the last one reaches late joiners (``ros2 topic echo
#: --qos-durability transient_local --qos-reliability reliable``).
LATCHED_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: The experiment node's set-points, phase markers and the subscriptions it records with:
#: reliable and deep enough that a burst (a machine holding the node up) is kept.
EVENT_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
#: /diagnostics, as diagnostic_updater publishes it.
DIAGNOSTICS_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=10
)


def offered_qos(profile: QoSProfile) -> QosProfile:
    """A publisher's ``profile`` as a bag records it (``offered_qos_profiles``): the same
    history, depth, reliability, durability and liveliness; durations left at rmw's default
    (infinite) stay so."""

    def duration(d) -> tuple[int, int]:
        return INFINITE_S_NS if d.nanoseconds == 0 else divmod(d.nanoseconds, 1_000_000_000)

    return QosProfile(
        history=profile.history.name.lower(),
        depth=profile.depth,
        reliability=profile.reliability.name.lower(),
        durability=profile.durability.name.lower(),
        deadline=duration(profile.deadline),
        lifespan=duration(profile.lifespan),
        liveliness=profile.liveliness.name.lower(),
        liveliness_lease_duration=duration(profile.liveliness_lease_duration),
    )


def declare(node: Node, params: Sequence[Param]) -> dict[str, Any]:
    """Declare ``params`` on ``node`` with descriptors; returns name -> value."""
    values = {}
    for p in params:
        d = ParameterDescriptor(description=p.description, read_only=p.read_only)
        if p.low is not None:
            if isinstance(p.default, int) and not isinstance(p.default, bool):
                d.integer_range = [IntegerRange(from_value=int(p.low), to_value=int(p.high))]
            else:
                d.floating_point_range = [
                    FloatingPointRange(from_value=float(p.low), to_value=float(p.high))
                ]
        values[p.name] = node.declare_parameter(p.name, p.default, d).value
    return values


def rig_params_files() -> list[str]:
    """ROS arguments (after ``--ros-args``) loading the rig nodes' parameter files."""
    from tendon_grasp_ros.hardware import config_file

    return [
        "--params-file",
        str(config_file("tension_controller.yaml")),
        "--params-file",
        str(config_file("jr3.yaml")),
    ]


def stamp_parts(t_s: float) -> tuple[int, int]:
    """(sec, nanosec) of a ROS time from seconds since the epoch."""
    sec = int(t_s // 1)
    return sec, min(round((t_s - sec) * 1e9), 999_999_999)


def stamp_ns(t_s: float) -> int:
    """The whole ns of the header stamp :func:`stamp_parts` gives ``t_s``."""
    sec, nanosec = stamp_parts(t_s)
    return sec * 1_000_000_000 + nanosec


class PublishedCounts:
    """How many messages a node has published on each of its streams, and the header stamp
    (ns) of the last, as its ``~/state`` reports them (``"published"``): between two of its
    states a recorder holds the difference of their counts, stamped after the first state's
    last stamp and up to the second's, or it lost messages (``bench/bench_experiment_cpu.py``
    counts them). Counted from every thread that publishes (the loop, a trip's zero); the
    stamp is kept as given and turned into the header's ns only for a state."""

    def __init__(self, topics: Sequence[str]) -> None:
        self._lock = threading.Lock()
        self._counts = {t: [0, None] for t in topics}

    def add(self, topic: str, t_s: float) -> None:
        with self._lock:
            entry = self._counts[topic]
            entry[0] += 1
            entry[1] = t_s

    def snapshot(self) -> dict[str, list]:
        """{topic: [count, last stamp in ns as its header carries it, or None]}."""
        with self._lock:
            counts = [(t, n, s) for t, (n, s) in self._counts.items()]
        return {t: [n, None if s is None else stamp_ns(s)] for t, n, s in counts}


def stamp(t_s: float) -> Time:
    """A ROS time from seconds since the epoch."""
    sec, nanosec = stamp_parts(t_s)
    return Time(sec=sec, nanosec=nanosec)


def joint_state(
    names: Sequence[str], effort: Sequence[float], t_s: float, frame_id: str = ""
) -> JointState:
    """A JointState carrying ``effort`` (tension N or current A) per name, stamped ``t_s``."""
    msg = JointState()
    msg.header.stamp = stamp(t_s)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.effort = [float(v) for v in effort]
    return msg


def joint_state_cdr(
    names: Sequence[str], effort: Sequence[float], t_s: float, frame_id: str = ""
) -> bytes:
    """The CDR bytes of :func:`joint_state` of the same arguments, as DDS carries them.

    The rig's streams publish these bytes (``Publisher.publish`` of ``bytes``): building
    the message object and rclpy's conversion of it cost more CPU than the publication
    itself (``bench/bench_publish.py`` measures both)."""
    sec, nanosec = stamp_parts(t_s)
    values = np.ascontiguousarray(effort, "<f8").tobytes()
    return encode_joint_state(sec, nanosec, frame_id, names, effort=values)


def wrench_stamped_cdr(
    force: Sequence[float], torque: Sequence[float], t_s: float, frame_id: str
) -> bytes:
    """The CDR bytes of a ``geometry_msgs/WrenchStamped`` stamped ``t_s``."""
    sec, nanosec = stamp_parts(t_s)
    return encode_wrench_stamped(sec, nanosec, frame_id, force, torque)


def serialize(msg) -> bytes:
    """CDR bytes of a ROS message as DDS carries them: bytes as they are, the rig's stream
    types by the exact encoders of :mod:`~tendon_grasp_ros.bag.cdr`, others by rclpy.

    (rclpy's ``serialize_message`` of this Jazzy build leaves stray bytes after an empty
    float64 sequence, as in a JointState carrying only ``effort``; readers such as rosbags
    refuse such a message.)"""
    if isinstance(msg, bytes):
        return msg
    encode = ENCODERS.get(type(msg))
    return encode(msg) if encode is not None else serialize_message(msg)


def _joint_state_bytes(msg) -> bytes:
    h = msg.header
    return encode_joint_state(
        h.stamp.sec, h.stamp.nanosec, h.frame_id, msg.name, msg.position, msg.velocity,
        msg.effort,
    )  # fmt: skip


def _wrench_stamped_bytes(msg) -> bytes:
    h, f, t = msg.header, msg.wrench.force, msg.wrench.torque
    return encode_wrench_stamped(
        h.stamp.sec, h.stamp.nanosec, h.frame_id, (f.x, f.y, f.z), (t.x, t.y, t.z)
    )


def _multi_array_bytes(msg) -> bytes:
    dims = [(d.label, d.size, d.stride) for d in msg.layout.dim]
    return encode_float64_multi_array(dims, msg.layout.data_offset, msg.data)


#: The exact encoders, by message type.
ENCODERS: dict[type, Any] = {
    JointState: _joint_state_bytes,
    WrenchStamped: _wrench_stamped_bytes,
    Float64MultiArray: _multi_array_bytes,
}


def diag_status(
    name: str, level: bytes, message: str, hardware_id: str, values: dict[str, Any]
) -> DiagnosticStatus:
    """A DiagnosticStatus with ``values`` as key/value strings."""
    return DiagnosticStatus(
        level=level,
        name=name,
        message=message,
        hardware_id=hardware_id,
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
    )


def rig_config(
    path: str,
    tendon_names: Sequence[str] = (),
    motor_channels: Sequence[int] = (),
    can_interface: str = "",
    can_channel: str = "",
) -> RigConfig:
    """The rig configuration of ``path`` ("" = the package's), with the overrides that are set.

    Raises
    ------
    ValueError
        If ``tendon_names`` and ``motor_channels`` differ in length or a name is unknown.
    """
    cfg = load_rig_config(path or None)
    names, channels = list(tendon_names), list(motor_channels)
    if names:
        if not channels:
            unknown = [n for n in names if n not in cfg.channels]
            if unknown:
                raise ValueError(
                    f"tendon_names {unknown} are not in {cfg.source} 'channels'; "
                    "add them there or give motor_channels"
                )
            channels = [cfg.channels[n] for n in names]
        if len(channels) != len(names):
            raise ValueError(
                f"tendon_names ({len(names)}) and motor_channels "
                f"({len(channels)}) must have the same length"
            )
        cfg = replace(cfg, channels=dict(zip(names, channels)))
    bus = replace(
        cfg.bus,
        interface=can_interface or cfg.bus.interface,
        channel=can_channel or cfg.bus.channel,
    )
    return replace(cfg, bus=bus)


def raise_process_priority(p: dict[str, Any], what: str, log: logging.Logger) -> int:
    """The node's ``process_priority`` for the threads of its process (below its
    ``thread_priority``; ConfigError naming both otherwise); returns the threads moved."""
    base, top = p["process_priority"], p["thread_priority"]
    if base and base >= top:
        raise ConfigError(
            f"{what} parameters",
            "process_priority",
            f"process_priority {base} must be below thread_priority {top} (the loop's thread"
            " must preempt the others)",
            "thread_priority above it (e.g. 50 with 10) or process_priority 0",
        )
    return realtime.raise_process_priority(base, what, log)


def std_logger(node: Node) -> logging.Logger:
    """A standard-library logger named after ``node``, for the driver libraries."""
    return logging.getLogger(f"tendon_grasp_ros.{node.get_name()}")


def state_array(
    rows: np.ndarray, fields: Sequence[str], names: Sequence[str]
) -> Float64MultiArray:
    """``rows`` (fields x tendons) as a Float64MultiArray; dim 0 is labelled with the field
    names joined by commas, dim 1 with ``tendon:`` and the tendon names."""
    msg = Float64MultiArray(data=np.asarray(rows, float).ravel().tolist())
    msg.layout.dim = [
        MultiArrayDimension(label=",".join(fields), size=len(fields), stride=rows.size),
        MultiArrayDimension(label="tendon:" + ",".join(names), size=len(names), stride=len(names)),
    ]
    return msg


def state_array_cdr(rows: np.ndarray, fields: Sequence[str], names: Sequence[str]) -> bytes:
    """The CDR bytes of :func:`state_array` of the same arguments."""
    rows = np.ascontiguousarray(rows, "<f8")
    dims = (
        (",".join(fields), len(fields), rows.size),
        ("tendon:" + ",".join(names), len(names), len(names)),
    )
    return encode_float64_multi_array(dims, 0, rows.tobytes())


def achieved_rate_hz(t: LoopTiming) -> float | None:
    """The loop's achieved rate from its median period (None before two iterations)."""
    p50 = t.period_p50_s
    return None if not p50 > 0 else round(1.0 / p50, 2)


def controller_diagnostics(t: LoopTiming, loop: TensionLoop) -> DiagnosticArray:
    """Loop timing (WARN once periods were missed) and motor-array health (ERROR on fault)."""
    ctrl, fault, stats = loop.controller, loop.fault, loop.array.stats().values()
    ok = DiagnosticStatus.OK
    timing = {
        "period_p50_s": t.period_p50_s,
        "period_p99_s": t.period_p99_s,
        "period_max_s": t.period_max_s,
        "overruns": t.overruns,
        "missed_periods": t.missed_periods,
        "exec_p99_s": t.exec_p99_s,
        "dt_clamped": ctrl.dt_clamped,
        "dt_nonpositive": ctrl.dt_nonpositive,
    }
    health = {
        "enabled": loop.enabled,
        "fault": fault,
        "bus_state": loop.array.bus_state.name,
        "frames_received": sum(s.received for s in stats),
        "frames_lost": sum(s.lost for s in stats),
        "frames_out_of_order": sum(s.out_of_order for s in stats),
        "can_error_frames": loop.array.error_frames,
    }
    return DiagnosticArray(
        status=[
            diag_status(
                "tension_controller: loop",
                ok if t.missed_periods == 0 else DiagnosticStatus.WARN,
                "timing",
                "tension_loop",
                timing,
            ),
            diag_status(
                "tension_controller: motor array",
                ok if fault is None else DiagnosticStatus.ERROR,
                fault or "ok",
                "motor_array",
                health,
            ),
        ]
    )


#: The layout of the Python-logging lines of a node process (the drivers, the simulated rig):
#: rclpy's console layout, ``[level] [time since the epoch, s] [logger]: message``, so every
#: line of a node's output carries its time.
LOG_FORMAT = "[%(levelname)s] [%(created).9f] [%(name)s]: %(message)s"


def configure_logging() -> None:
    """Python logging of a node process: INFO and above on stderr, in :data:`LOG_FORMAT`."""
    logging.basicConfig(level=logging.INFO, format=LOG_FORMAT)


def init_ros(args: Sequence[str] | None = None) -> None:
    """``rclpy.init`` with SIGINT and SIGTERM raising ``KeyboardInterrupt`` in the main thread,
    and the process's Python logging laid out as rclpy's (:func:`configure_logging`).

    rclpy's own handler shuts the context down at once, while loop threads may still be
    publishing; here ``main``'s ``finally`` stops the loops first and shuts down last. Only
    the first signal interrupts: a second one (Ctrl-C under ``ros2 launch`` reaches a node
    twice, from the terminal and from launch) must not cut the cleanup short (motors to
    zero, the bag closed); SIGKILL still ends a process that does not stop.
    While the executor spins, the interrupt is raised once its call returns (within
    :data:`SPIN_WAKE_S`), never inside a callback it runs: through the events executor's
    C++ loop an exception can leave it in a state its teardown crashes on (a segmentation
    fault of a process stopped right after it started).
    """
    import signal

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    configure_logging()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stopping = False
    _INTERRUPT["pending"] = False

    def interrupt(signum, frame):
        nonlocal stopping
        if not stopping:
            stopping = True
            if _INTERRUPT["spinning"]:
                # inside the executor (a callback it runs): an exception raised there would
                # unwind through its C++ loop; :func:`spin` raises it between its calls
                _INTERRUPT["pending"] = True
                return
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, interrupt)
    signal.signal(signal.SIGTERM, interrupt)


#: Longest wait of the executor (s): a signal's handler runs only when the wait returns, so
#: a node with nothing to wake it (the theory node, once it has published) still stops on
#: Ctrl-C or SIGTERM within this long.
SPIN_WAKE_S = 0.2


#: The process's interrupt (SIGINT, SIGTERM) while its executor spins: taken by the signal
#: handler of :func:`init_ros`, raised by :func:`spin` once the executor's call has returned.
_INTERRUPT = {"spinning": False, "pending": False}


def spin(executor, until=None) -> None:
    """Spin ``executor`` until shutdown (or ``until()`` is true), waking every
    :data:`SPIN_WAKE_S` for signals.

    The events executor runs its callbacks in C++ for up to that long per call (one Python
    call per wake, not one per message); the single-threaded one takes one callback per
    call."""
    import rclpy
    from rclpy.task import Future

    batched = is_events_executor(executor)
    while rclpy.ok(context=executor.context) and not (until is not None and until()):
        _INTERRUPT["spinning"] = True
        try:
            if batched:
                # a future that never completes: the call returns after SPIN_WAKE_S
                executor.spin_until_future_complete(Future(), timeout_sec=SPIN_WAKE_S)
            else:
                executor.spin_once(timeout_sec=SPIN_WAKE_S)
        finally:
            _INTERRUPT["spinning"] = False
        if _INTERRUPT["pending"]:
            raise KeyboardInterrupt


def is_events_executor(executor) -> bool:
    """True for rclpy's (C++) EventsExecutor."""
    return type(executor).__name__ == "EventsExecutor"


def release_executor(executor, nodes) -> None:
    """Take ``nodes`` off ``executor`` and shut it down before the nodes are destroyed.

    The events executor holds a callback of every subscription, timer and service of its
    nodes; shut down while the nodes still exist, it unregisters them all. Destroyed after
    its nodes (or collected at interpreter exit), it may still hold some, and then aborts
    the process ("Destroying callback manager with callbacks remaining"): a rig process must
    not crash on its way to zeroing the motors. The single-threaded executor gets the same
    order."""
    if executor is None:
        return
    for node in nodes:
        executor.remove_node(node)
    executor.shutdown(timeout_sec=SHUTDOWN_WAIT_S)


#: Longest wait for an executor's callback in progress at shutdown (s).
SHUTDOWN_WAIT_S = 1.0


def spin_node(
    factory,
    args: Sequence[str] | None = None,
    *,
    until=None,
    exit_status=None,
    run_errors: tuple[type[Exception], ...] = (),
    interrupted_status: int = 0,
) -> None:
    """The Jazzy ``main`` of every node: init, spin the node ``factory()`` makes, clean up on
    any exit (``destroy_node`` leaves what the node drives safe: motors at zero, a bag
    complete).

    A node that refuses its configuration (a parameter beyond its range or the rig's
    limits, a bad rig.yaml) ends the process with status 2 and the one-line reason on
    stderr, not a traceback. Every ``--params-file`` of the arguments is checked first
    (:mod:`tendon_grasp_ros.nodes.params_check`), so a bad file is named with the parameter
    before rclpy parses it.

    ``until(node)``: stop spinning once true; ``exit_status(node)``: the process's status
    then; ``run_errors``: errors of the node's own work that end it with ``<name>: error:``
    and status 2; ``interrupted_status``: the status after Ctrl-C or SIGTERM.
    """
    import sys

    import rclpy
    from rclpy.executors import ExternalShutdownException

    from tendon_grasp_ros.nodes.params_check import check_params_args

    name = node_name_of(factory)
    node = None
    executor = None
    status = 0
    try:
        check_params_args(sys.argv if args is None else args, [name])
        init_ros(args)
        node = factory()
        executor = make_executor()
        executor.add_node(node)
        spin(executor, None if until is None else (lambda: until(node)))
        if exit_status is not None:
            status = exit_status(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        status = interrupted_status
    except startup_errors() as err:
        status = refuse_start(name, err)
    except run_errors as err:
        print(f"{name}: error: {err}", file=sys.stderr)
        status = 2
    finally:
        release_executor(executor, [] if node is None else [node])
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if status:
        raise SystemExit(status)


def node_name_of(factory) -> str:
    """The node's name as its module names it (``python -m ...``: the module's file)."""
    import sys
    from pathlib import Path

    name = getattr(factory, "__module__", "__main__").rsplit(".", 1)[-1]
    if name == "__main__":
        name = Path(sys.argv[0]).stem or "node"
    return name


def startup_errors() -> tuple[type[Exception], ...]:
    """Errors that end a node at start with one line and status 2: a refused configuration
    (ConfigError, PiConfigError, a parameter rclpy refuses), ROS arguments rcl cannot parse
    (RCLError) or hardware that cannot be opened (DriverError)."""
    from rclpy.exceptions import ParameterException
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    from tendon_grasp_ros.control.pi import PiConfigError
    from tendon_grasp_ros.hardware import DriverError

    # DriverError: a device that cannot be opened (no can0, no /dev/jr3) or answers wrong
    return (ConfigError, PiConfigError, ParameterException, _rclpy.RCLError, DriverError)


def refuse_start(name: str, err: BaseException) -> int:
    """Print ``<name>: cannot start: <reason>`` (one line) on stderr; returns the status, 2."""
    import sys

    print(f"{name}: cannot start: {' '.join(str(err).split())}", file=sys.stderr)
    return 2


#: Environment variable choosing the nodes' executor: ``events`` (default) or ``single``.
EXECUTOR_ENV = "TENDON_GRASP_EXECUTOR"


def make_executor():
    """The nodes' executor: rclpy's EventsExecutor (``rclpy.experimental``, C++), which
    dispatches a recorded message for a fraction of the CPU of the SingleThreadedExecutor
    (``bench/bench_experiment_cpu.py`` compares the two in one run).
    Loops that must keep time run on threads of their own. A process using it must release
    it before destroying its nodes (:func:`release_executor`; ``bench/bench_teardown.py``
    starts and stops the rig and experiment processes many times to show it).
    ``TENDON_GRASP_EXECUTOR=single`` picks the SingleThreadedExecutor; any other value is
    refused."""
    import os

    choice = os.environ.get(EXECUTOR_ENV, "events")
    if choice == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    if choice != "single":
        raise ValueError(f"{EXECUTOR_ENV}={choice!r}: choose 'events' or 'single'")
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor()


#: Services that must not lose a request in a burst (enable, emergency stop, clear fault):
#: reliable and KEEP_ALL on the answering side, for the requests it takes and the responses
#: it sends. A client sending bursts needs the same for its requests and responses.
SERVICE_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_ALL,
    durability=DurabilityPolicy.VOLATILE,
)
#: The emergency-stop topic (std_msgs/Empty) any node or button publishes to; every rig
#: controller trips on it (motors to zero, fault latched until ``~/clear_fault``).
ESTOP_TOPIC = "/emergency_stop"
#: The e-stop topic's QoS: reliable, KEEP_ALL, volatile (an old e-stop does not trip a
#: controller that starts later). Publish reliably:
#: ``ros2 topic pub --once /emergency_stop std_msgs/msg/Empty``.
ESTOP_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_ALL,
    durability=DurabilityPolicy.VOLATILE,
)


def configure_and_activate(node) -> None:
    """Configure and activate a managed node in its own process (its ``autostart``, or the
    process that owns it); a refused configuration is raised as the error that refused it
    (``node.configure_error``), so the process ends with its one-line reason."""
    from rclpy.lifecycle import TransitionCallbackReturn

    if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
        raise node.configure_error or RuntimeError(f"{node.get_name()}: configure failed")
    if node.trigger_activate() != TransitionCallbackReturn.SUCCESS:
        raise RuntimeError(f"{node.get_name()}: activate failed")


def destroy_lifecycle_node(node, destroy) -> None:
    """Destroy a lifecycle node at once (``destroy``: its base class's ``destroy_node``).

    rclpy's lifecycle state machine holds the node's handle, so the node would stay on the
    graph until the garbage collector found the cycle: the state machine goes first."""
    machine = getattr(node, "_state_machine", None)
    destroy()
    if machine is not None:
        machine.destroy_when_not_in_use()

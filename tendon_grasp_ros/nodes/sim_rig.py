"""sim_rig: the simulated rig, its motor firmware on a python-can virtual bus, and the
tension_controller and jr3_node nodes (real driver code, ``driver: sim``) in one process.

Usage: ``sim_rig [--study F] [--grasp grasp_1] [--design NAME] [--sim-config F]
[--rig-config F] [--real-time-factor 1.0] [--ros-args ...]``. Each option is a read-only
parameter of the ``sim_rig`` node (``-p sim_rig:grasp:=grasp_2``, or a params file); an
option given on the command line wins. The nodes read
``config/tension_controller.yaml`` and ``config/jr3.yaml``, but the JR3 streams at
:data:`SIM_JR3_RATE_HZ` (250 Hz, the real node's default too) whatever ``config/jr3.yaml``
says: beside the simulator in one process it holds that rate through a whole trial, also on
a loaded machine, where 1 kHz it does not (``bench/bench_jr3_rate.py`` measures each rate).
``--ros-args`` after them override (``-p jr3_node:publish_rate_hz:=1000.0``). The loops run
on the simulated clock, and ``/clock`` is published for the other processes
(``use_sim_time``), at real time too. Prints ``sim_rig ready`` (flushed, with the rig id)
once telemetry flows and the loops run.

The node ``sim_rig`` (:class:`SimRigNode`, defined here) holds the rig's build settings as
read-only parameters (:data:`~tendon_grasp_ros.nodes.params.SIM_RIG_SETTINGS`: study, grasp,
design, sim and rig configs, real-time factor, telemetry rate), offers the rig's fault
injector as parameters (:mod:`tendon_grasp_ros.nodes.sim_faults`: ``ros2 param set /sim_rig
fault_broken_tendons "[f1_t3]"``) and ``/sim_rig/clear_faults``, and reports the simulated
clock against the wall clock on ``/sim_rig/state`` and ``/diagnostics`` (a lag beyond
``clock_lag_limit_s`` at real time invalidates the trial); its read-only ``rig_id`` (default
``sim-<hostname>-<pid>``, unique per process; '' means the same) is given to both rig nodes.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import socket
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from tendon_grasp_ros.bag.cdr import encode_clock
from tendon_grasp_ros.common.log_throttle import ThrottledLogger
from tendon_grasp_ros.control import sim_loop_clock
from tendon_grasp_ros.design.study import load_study
from tendon_grasp_ros.experiment.request import TrialRequest
from tendon_grasp_ros.hardware.sim import SimRig, load_sim_config
from tendon_grasp_ros.hardware.sim.faults import FaultInjector
from tendon_grasp_ros.hardware.sim.fingers import sim_fingers
from tendon_grasp_ros.hardware.sim.sim_config import rig_record
from tendon_grasp_ros.nodes import ros_common as rc
from tendon_grasp_ros.nodes.jr3_node import Jr3Node
from tendon_grasp_ros.nodes.params import SIM_RIG_SETTINGS
from tendon_grasp_ros.nodes.params_check import check_params_args
from tendon_grasp_ros.nodes.sim_faults import FaultParameters
from tendon_grasp_ros.nodes.tension_controller import TensionControllerNode

READY = "sim_rig ready"
#: /clock ticks per simulated second: each 5 ms of simulated time, published once reached,
#: exactly (in whole nanoseconds), so every 100 Hz timer of a node on simulated time sees
#: each of its periods on time.
CLOCK_TICKS_PER_SIM_S = 200
#: Faster than real time the ticks thin out to one per 10 ms (still each 100 Hz period)
#: once they would come faster than this in wall time: every message costs each process
#: on simulated time a dispatch, a fraction of a millisecond of CPU.
MAX_CLOCK_RATE_HZ = 1000.0
FAST_CLOCK_TICKS_PER_SIM_S = 100
#: Below a physics step (1 ms): a tick is reached when the summed steps are that close.
TICK_TOLERANCE_S = 1e-7
TELEMETRY_WAIT_S = 10.0  # wall bound on the first telemetry
STOP_WAIT_S = 2.0  # wall bound on the /clock thread's end
#: The JR3 stream's rate in the simulated rig (Hz), before the caller's ROS arguments.
SIM_JR3_RATE_HZ = 250.0


@dataclass(frozen=True)
class RigOptions:
    """What the simulated rig is built from (``sim_rig``'s options; the lockstep engine's
    request). Empty or None: the package's default file or the study's own choice."""

    study: str | None = None
    grasp: str = TrialRequest.grasp
    design: str | None = None
    sim_config: str | None = None
    rig_config: str = ""
    real_time_factor: float = TrialRequest.real_time_factor
    telemetry_rate_hz: float = 0.0  # 0: the sim config's


#: Wall period (s) of ``/sim_rig/state``; ``/diagnostics`` goes out every second.
STATE_PERIOD_S = 0.25
#: Time given up within this window (wall s) keeps the rig's state and diagnostics lagging.
LAG_WINDOW_S = 10.0


def default_rig_id() -> str:
    """``sim-<hostname>-<pid>``: unique per process on this host."""
    return f"sim-{socket.gethostname()}-{os.getpid()}"


class SimRigNode(FaultParameters, Node):
    """Node ``sim_rig``: the rig's build settings (read-only parameters,
    :data:`~tendon_grasp_ros.nodes.params.SIM_RIG_SETTINGS`), its identity (``rig_id``), its
    fault parameters (:mod:`~tendon_grasp_ros.nodes.sim_faults`), applied to ``faults`` as
    they are set, and its simulated clock against the wall clock (:meth:`watch_clock`).

    Parameters
    ----------
    faults : FaultInjector
        The simulated rig's injector.
    **kwargs
        Passed to ``rclpy.node.Node`` (``parameter_overrides``, ``context``).

    Raises
    ------
    ValueError
        If a fault parameter given at start names an unknown tendon or is malformed.
    """

    def __init__(self, faults: FaultInjector | None = None, **kwargs) -> None:
        super().__init__("sim_rig", **kwargs)
        #: the rig's build settings (:data:`~.params.SIM_RIG_SETTINGS`), as given
        self.settings = rc.declare(self, SIM_RIG_SETTINGS)
        self.faults: FaultInjector | None = None
        #: the rig's time (epoch-based s, as its stamps) of the last fault change, once the
        #: rig's clock is watched; ``None`` before any change
        self.faults_changed_s: float | None = None
        self._now_s: Callable[[], float] | None = None
        self.pub_state = None
        #: what a run records of this rig (``sim_config.rig_record``; set once it is built):
        #: in ``/sim_rig/state`` as ``rig``, so a bag of the nodes engine says which
        #: simulated rig, mounted how, it ran on (``calibrate --joint``)
        self.record: dict | None = None
        self.rig_id = (
            self.declare_parameter(
                "rig_id",
                default_rig_id(),
                ParameterDescriptor(
                    description="identity of this rig, given to tension_controller and "
                    "jr3_node (default sim-<hostname>-<pid>, unique per process; '' the same)",
                    read_only=True,
                ),
            ).value
            or default_rig_id()
        )
        if faults is not None:
            self.attach(faults)

    def _changed(self) -> None:
        """The faults changed: when, on the rig's clock, published at once (not at the next
        state period), so the bag holds the moment a fault campaign counts from."""
        if self._now_s is None:  # the faults given at start: no clock watched yet
            return
        self.faults_changed_s = round(self._now_s(), 6)
        if self.pub_state is not None:
            self.publish_state()

    # -- the simulated clock against the wall clock ------------------------------------------
    def watch_clock(
        self, pace: Callable[[], dict | None], now_s: Callable[[], float] | None = None
    ) -> None:
        """Publish ``pace()`` (:meth:`SimRig.clock_pace`) on ``/sim_rig/state`` (String, JSON,
        latched, every :data:`STATE_PERIOD_S` wall s, and at once when a fault changes, with
        ``faults_changed_s`` from ``now_s``, the rig's time) and in ``/diagnostics`` (1 s).

        At a real-time factor <= 1, a simulated clock more than ``clock_lag_limit_s`` behind
        the wall clock is a lag (``lagging``: the machine did not keep up; the experiment node
        marks a trial that ran through it invalid). Faster than real time the factor is an
        upper bound: the rig runs as fast as the machine lets it, every stamp and limit is
        on the simulated clock, and the achieved factor is reported."""
        self._pace = pace
        self._now_s = now_s
        self._lag_window: deque[tuple[float, float]] = deque()
        self._state: dict[str, Any] | None = None
        self.pub_state = self.create_publisher(String, "/sim_rig/state", rc.LATCHED_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", rc.DIAGNOSTICS_QOS)
        steady = RosClock(clock_type=ClockType.STEADY_TIME)  # the wall clock it is compared with
        self.create_timer(STATE_PERIOD_S, self.publish_state, clock=steady)
        self.create_timer(1.0, self.publish_diagnostics, clock=steady)

    def clock_state(self) -> dict[str, Any]:
        """The state of ``/sim_rig/state`` (see :meth:`watch_clock`): the pace, and
        ``lagging`` (at a real-time factor <= 1) while the simulated clock is more than
        ``clock_lag_limit_s`` behind, or when the rig gave time up within the last
        :data:`LAG_WINDOW_S`."""
        pace = self._pace() or {}
        limit = float(self.settings["clock_lag_limit_s"])
        factor = pace.get("real_time_factor", math.inf)
        now = time.monotonic()
        given_up = pace.get("given_up_s", 0.0)
        w = self._lag_window
        w.append((now, given_up))
        while w and w[0][0] < now - LAG_WINDOW_S:
            w.popleft()
        recent = given_up - w[0][1]
        return {
            "rig_id": self.rig_id,
            **{k: round(v, 6) for k, v in pace.items()},
            "recent_given_up_s": round(recent, 6),
            "clock_lag_limit_s": limit,
            "lagging": factor <= 1.0 and (pace.get("behind_s", 0.0) > limit or recent > 0),
            "faults": self.active(),
            "faults_changed_s": self.faults_changed_s,
            "rig": self.record,
        }

    def publish_state(self) -> None:
        self._state = self.clock_state()
        self.pub_state.publish(String(data=json.dumps(self._state)))

    def publish_diagnostics(self) -> None:
        """The last ``/sim_rig/state`` (at most :data:`STATE_PERIOD_S` old) as a status."""
        st = self._state or self.clock_state()
        factor = st.get("real_time_factor")
        if factor is None:
            level, text = DiagnosticStatus.OK, "stepped by its owner (no wall-clock pace)"
        elif st["lagging"]:
            level = DiagnosticStatus.ERROR
            text = (
                f"the simulated clock is {st['behind_s'] * 1e3:.0f} ms behind the wall clock"
                f" (limit {st['clock_lag_limit_s'] * 1e3:.0f} ms), and gave up"
                f" {st['recent_given_up_s']:.3f} s in the last {LAG_WINDOW_S:.0f} s: the"
                f" machine does not keep up with real-time factor {factor:g}; a trial that"
                " runs through it is invalid"
            )
        elif factor > 1.0:
            level = DiagnosticStatus.OK
            text = (
                f"x{st['achieved_factor']:.2f} of the requested x{factor:g} (faster than real"
                " time the factor is an upper bound)"
            )
        else:
            level = DiagnosticStatus.OK
            text = (
                f"{st['behind_s'] * 1e3:.0f} ms behind the wall clock (limit"
                f" {st['clock_lag_limit_s'] * 1e3:.0f} ms); {st['given_up_s']:.3f} s given up"
                f" since ready; the physics waited {st.get('host_wait_s', 0.0):.3f} s for the"
                " host's driver to read its frames"
            )
        values = {k: v for k, v in st.items() if k not in ("rig_id", "faults", "rig")}
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [rc.diag_status("sim_rig: clock", level, text, self.rig_id, values)]
        self.pub_diag.publish(msg)


def parse_args(argv: list[str]) -> dict:
    """The command-line options given, as ``sim_rig`` parameter values (name -> value):
    a convenience that maps onto the node's parameters (:data:`~.params.SIM_RIG_SETTINGS`)."""
    ap = argparse.ArgumentParser(
        prog="sim_rig",
        description=__doc__.split("\n\n")[0],
        epilog="Each option sets the sim_rig parameter of its name (-p sim_rig:<name>:=...);"
        " given here it wins over --ros-args.",
    )
    ap.add_argument("--study", help="study YAML (default: the package's config/study.yaml)")
    ap.add_argument("--grasp", help=f"grasp of the study (default {TrialRequest.grasp})")
    ap.add_argument("--design", help="design of the study (default: the study's design)")
    ap.add_argument("--sim-config", help="sim YAML (default: config/sim.yaml)")
    ap.add_argument("--rig-config", help="rig YAML (default: config/rig.yaml)")
    ap.add_argument(
        "--real-time-factor",
        type=float,
        help="simulated s per wall s: 1.0 real time, > 1 faster (finite; default"
        f" {TrialRequest.real_time_factor:g})",
    )
    ap.add_argument(
        "--telemetry-rate-hz",
        type=float,
        help="load-cell telemetry rate of the simulated drivers (0: the sim config's)",
    )
    ns = ap.parse_args(argv)
    rtf = ns.real_time_factor
    if rtf is not None and not (rtf > 0 and math.isfinite(rtf)):
        ap.error(f"--real-time-factor must be a finite number > 0, got {rtf}")
    return {k: v for k, v in vars(ns).items() if v is not None}


def rig_options(settings: dict) -> RigOptions:
    """:class:`RigOptions` from the ``sim_rig`` parameters (empty: the default)."""
    return RigOptions(
        study=settings["study"] or None,
        grasp=settings["grasp"],
        design=settings["design"] or None,
        sim_config=settings["sim_config"] or None,
        rig_config=settings["rig_config"],
        real_time_factor=float(settings["real_time_factor"]),
        telemetry_rate_hz=float(settings["telemetry_rate_hz"]),
    )


STALE_TELEMETRY_S = 0.05  # tension_controller's default, at real time


def rig_timeout_s(ns: RigOptions) -> float:
    """The motor-array watchdog's telemetry timeout of the rig config (s)."""
    return rc.rig_config(ns.rig_config).motor.telemetry_timeout_s


def build_rig(ns: RigOptions) -> tuple[SimRig, list[str], dict]:
    """The simulated rig of the study grasp and design, its tendon names and its record
    (``rig_record`` of the sim config as loaded, as the lockstep engine records it: the
    heartbeat scaled to the real-time factor below is of the process, not of the rig). Its
    firmware takes the frames sent to it at each physics step, as in the lockstep engine (a
    receive thread would wake for every frame: 1,200 command frames a simulated second)."""
    study = load_study(ns.study, ns.design)
    fingers = sim_fingers(study, ns.grasp)
    names = [n for f in fingers for n in f.tendon_names]
    cfg = rc.rig_config(ns.rig_config, names)
    sim = load_sim_config(ns.sim_config)
    scale = max(1.0, ns.real_time_factor)  # the heartbeat watchdog counts simulated time too
    firmware = replace(sim.firmware, heartbeat_timeout_s=sim.firmware.heartbeat_timeout_s * scale)
    rate = ns.telemetry_rate_hz
    if rate > 0:
        if rate > 1.0 / sim.dt_s:
            raise ValueError(
                f"--telemetry-rate-hz {rate} exceeds the physics rate {1.0 / sim.dt_s:.0f} Hz"
            )
        firmware = replace(firmware, telemetry_rate_hz=rate)
    rig = SimRig(
        replace(sim, firmware=firmware),
        cfg,
        fingers,
        logging.getLogger("tendon_grasp_ros.sim_rig"),
        receive_thread=False,
    )
    return rig, names, rig_record(sim)


def ros_arguments(argv: list[str]) -> list[str]:
    """The process's arguments for rclpy: the rig nodes' params files and the simulated
    JR3's rate first, then the caller's (later ROS arguments win)."""
    return [
        argv[0],
        "--ros-args",
        *rc.rig_params_files(),
        "-p",
        f"jr3_node:publish_rate_hz:={SIM_JR3_RATE_HZ}",
        "--",
        *argv[1:],
    ]


def main(args: list[str] | None = None) -> None:
    """Run the simulated rig; a refused configuration (a params file, the study, sim or rig
    config, an option) ends it with status 2 and one line on stderr."""
    argv = sys.argv if args is None else ["sim_rig", *args]
    ros_argv = ros_arguments(argv)
    try:
        check_params_args(ros_argv, ["tension_controller", "jr3_node", "sim_rig"])
        rc.init_ros(ros_argv)
    except rc.startup_errors() as err:
        raise SystemExit(rc.refuse_start("sim_rig", err)) from None
    given = parse_args(remove_ros_args(argv)[1:])
    try:
        # the node of the rig's settings and faults: its parameters say what is built
        rig_node = SimRigNode(
            parameter_overrides=[Parameter(k, value=v) for k, v in given.items()]
        )
        ns = rig_options(rig_node.settings)
        rig, names, rig_node.record = build_rig(ns)
        try:
            rig_node.attach(rig.faults)  # the fault parameters given at start, checked, applied
        except ValueError:
            rig.close()
            raise
    except (*rc.startup_errors(), ValueError) as err:  # a refused setting or config
        rclpy.try_shutdown()
        raise SystemExit(rc.refuse_start("sim_rig", err)) from None
    # /clock at every real-time factor: the rig stamps its samples with its simulated
    # clock, which falls behind the wall clock when the machine is busy, so the other
    # processes must keep the same time (use_sim_time) for their stamps to compare.
    sim_time = True
    # Telemetry ages are counted in simulated time. Faster than real time, the same wall
    # time of a starved thread is that many more simulated seconds: scale the staleness
    # limits so the tolerance in wall time stays what it is at real time.
    scale = max(1.0, ns.real_time_factor)
    staleness = (
        [
            Parameter("stale_telemetry_s", value=min(1.0, STALE_TELEMETRY_S * scale)),
            Parameter("telemetry_timeout_s", value=min(10.0, rig_timeout_s(ns) * scale)),
        ]
        if scale > 1.0
        else []
    )
    nodes: list[Node] = []
    clock_loop = None
    status = 0
    # One thread: the control and JR3 loops run on their own threads; the executor only
    # serves set-points, services and parameters, and a single-threaded one costs least.
    executor = rc.make_executor()
    try:
        nodes.append(rig_node)
        rig_id = rig_node.rig_id
        # The rig's own nodes keep time with the simulated clock directly (their loops and
        # stamps); they do not need /clock, which is published for the other processes.
        common = [
            Parameter("driver", value="sim"),
            Parameter("rig_config", value=ns.rig_config),
            Parameter("rig_id", value=rig_id),
            Parameter("autostart", value=False),  # managed here: configured, then activated
        ]
        rig.start(ns.real_time_factor)
        rig_node.watch_clock(rig.clock_pace, rig_time_of(rig))
        nodes.append(
            TensionControllerNode(
                parameter_overrides=[
                    *common,
                    *staleness,
                    Parameter("tendon_names", value=names),
                    Parameter(
                        "motor_channels", value=[rig.channels[i] for i in range(len(names))]
                    ),
                ]
            )
        )
        nodes.append(Jr3Node(parameter_overrides=common))
        controller = nodes[1]
        for node in nodes[1:]:  # the rig's managed nodes: configure opens the devices
            rc.configure_and_activate(node)
        if sim_time:
            clock_loop = clock_publisher(controller, rig, ns.real_time_factor)
        controller.array.wait_for_telemetry(TELEMETRY_WAIT_S)
        for node in nodes:
            executor.add_node(node)
        rig.reset_pace()  # serving from here: the start-up is not a lag
        print(
            f"{READY}: rig {rig_id}, {len(names)} tendons, grasp {ns.grasp}, real-time "
            f"factor {ns.real_time_factor}",
            flush=True,
        )
        rc.spin(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except rc.startup_errors() as err:  # a parameter a node refused
        status = rc.refuse_start("sim_rig", err)
    finally:
        if clock_loop is not None:
            clock_loop.stop()
        rc.release_executor(executor, nodes)  # before the nodes are destroyed
        for node in nodes:
            node.destroy_node()  # loops stopped, motors zeroed, buses closed
        rig.close()
        rclpy.try_shutdown()
    if status:
        raise SystemExit(status)


def rig_time_of(rig: SimRig) -> Callable[[], float]:
    """The rig's simulated time now (s), epoch-based like every stamp of the rig."""
    sim = sim_loop_clock(rig.clock)
    return lambda: sim.epoch_offset_s + sim.now_s()


def clock_ticks_per_sim_s(real_time_factor: float) -> int:
    """How many /clock ticks a simulated second has at ``real_time_factor``."""
    fast = CLOCK_TICKS_PER_SIM_S * real_time_factor > MAX_CLOCK_RATE_HZ
    return FAST_CLOCK_TICKS_PER_SIM_S if fast else CLOCK_TICKS_PER_SIM_S


class ClockTicks:
    """Publishes the rig's simulated time on ``/clock`` at each tick of it (``k / rate``
    simulated seconds, from an epoch of whole seconds), once the physics reaches it: the
    values are exact, so a timer on simulated time whose period is a whole number of
    ticks fires on each of its deadlines. Ticks the physics passed at once (a batch of
    steps) are published as their latest. Nothing is published while the physics stands.
    """

    def __init__(self, node: Node, rig: SimRig, ticks_per_sim_s: int) -> None:
        self.pub = node.create_publisher(Clock, "/clock", 10)
        self.context = node.context
        self._throttled = ThrottledLogger(logging.getLogger("tendon_grasp_ros.sim_rig"))
        self.sim = sim_loop_clock(rig.clock)
        self.period_ns = 1_000_000_000 // ticks_per_sim_s
        self.epoch_ns = round(self.sim.epoch_offset_s) * 1_000_000_000
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sim-clock", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        sim, period_s = self.sim, self.period_ns / 1e9
        k = math.floor((sim.now_s() + TICK_TOLERANCE_S) / period_s) + 1
        while sim.sleep_until(k * period_s - TICK_TOLERANCE_S, self._stop):
            k = max(k, math.floor((sim.now_s() + TICK_TOLERANCE_S) / period_s))
            sec, nanosec = divmod(self.epoch_ns + k * self.period_ns, 1_000_000_000)
            try:
                self.pub.publish(encode_clock(sec, nanosec))
            except Exception:
                if not self.context.ok():  # shut down (SIGINT) before stop(): the end
                    return
                self._throttled.exception("publish", "/clock could not be published")
            k += 1

    def stop(self) -> None:
        """End the thread (bounded wait)."""
        self._stop.set()
        self._thread.join(STOP_WAIT_S)


def clock_publisher(node: Node, rig: SimRig, real_time_factor: float) -> ClockTicks:
    """Publish the simulated time on ``/clock`` (:class:`ClockTicks`, as many a simulated
    second as :func:`clock_ticks_per_sim_s` says)."""
    return ClockTicks(node, rig, clock_ticks_per_sim_s(real_time_factor))


if __name__ == "__main__":
    main()

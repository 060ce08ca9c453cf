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

The node ``sim_rig`` (:mod:`tendon_grasp_ros.nodes.sim_faults`) offers the rig's fault
injector as parameters (``ros2 param set /sim_rig fault_broken_tendons "[f1_t3]"``) and
``/sim_rig/clear_faults``, and reports the simulated clock against the wall clock on
``/sim_rig/state`` and ``/diagnostics`` (a lag beyond ``clock_lag_limit_s`` at real time
invalidates the trial); its ``rig_id`` (default ``sim-<hostname>-<pid>``) is given to both
rig nodes.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass, replace

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock

from tendon_grasp_ros.bag.cdr import encode_clock
from tendon_grasp_ros.common.log_throttle import ThrottledLogger
from tendon_grasp_ros.control import sim_loop_clock
from tendon_grasp_ros.design.study import load_study
from tendon_grasp_ros.hardware.sim import SimRig, load_sim_config
from tendon_grasp_ros.hardware.sim.fingers import sim_fingers
from tendon_grasp_ros.nodes import ros_common as rc
from tendon_grasp_ros.nodes.jr3_node import Jr3Node
from tendon_grasp_ros.nodes.params_check import check_params_args
from tendon_grasp_ros.nodes.sim_faults import SimFaultsNode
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
    grasp: str = "grasp_1"
    design: str | None = None
    sim_config: str | None = None
    rig_config: str = ""
    real_time_factor: float = 1.0
    telemetry_rate_hz: float = 0.0  # 0: the sim config's


def parse_args(argv: list[str]) -> dict:
    """The command-line options given, as ``sim_rig`` parameter values (name -> value):
    a convenience that maps onto the node's parameters (:data:`~.sim_faults.SETTINGS`)."""
    ap = argparse.ArgumentParser(
        prog="sim_rig",
        description=__doc__.split("\n\n")[0],
        epilog="Each option sets the sim_rig parameter of its name (-p sim_rig:<name>:=...);"
        " given here it wins over --ros-args.",
    )
    ap.add_argument("--study", help="study YAML (default: the package's config/study.yaml)")
    ap.add_argument("--grasp", help="grasp of the study (default grasp_1)")
    ap.add_argument("--design", help="design of the study (default: the study's design)")
    ap.add_argument("--sim-config", help="sim YAML (default: config/sim.yaml)")
    ap.add_argument("--rig-config", help="rig YAML (default: config/rig.yaml)")
    ap.add_argument(
        "--real-time-factor",
        type=float,
        help="simulated s per wall s: 1.0 real time, > 1 faster (finite; default 1)",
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


def build_rig(ns: RigOptions) -> tuple[SimRig, list[str]]:
    """The simulated rig of the study grasp and design, and its tendon names. Its firmware
    takes the frames sent to it at each physics step, as in the lockstep engine (a receive
    thread would wake for every frame: 1,200 command frames a simulated second)."""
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
    return rig, names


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
        faults = SimFaultsNode(
            parameter_overrides=[Parameter(k, value=v) for k, v in given.items()]
        )
        ns = rig_options(faults.settings)
        rig, names = build_rig(ns)
        try:
            faults.attach(rig.faults)  # the fault parameters given at start, checked, applied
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
        nodes.append(faults)
        rig_id = faults.rig_id
        # The rig's own nodes keep time with the simulated clock directly (their loops and
        # stamps); they do not need /clock, which is published for the other processes.
        common = [
            Parameter("driver", value="sim"),
            Parameter("rig_config", value=ns.rig_config),
            Parameter("rig_id", value=rig_id),
            Parameter("autostart", value=False),  # managed here: configured, then activated
        ]
        rig.start(ns.real_time_factor)
        faults.watch_clock(rig.clock_pace, rig_time_of(rig))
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

"""Fault campaign: every fault of the simulated rig, on both trial engines, several times.

Each run is a short grasp trial (default 12 steps, phases 0.3 / 0.6 / 0.3 s) into which one
fault is injected mid-trial (when step 2, the third, begins its hold; frozen load cells
when it begins its ramp up, so a frozen tendon is driven and its current moves):

* ``broken_tendon``: tendon f1_t2 breaks (tension zero, motor runs free);
* ``frozen_load_cells``: every load cell of finger 1 freezes (load-cell noise on, so a
  reading that never changes is a frozen cell, not a steady tension);
* ``silent_tendon``: the telemetry of f1_t2 stops, its driver runs on;
* ``frame_drop``: every telemetry frame is dropped with probability 0.5;
* ``bus_off``: the drivers go bus-off;
* ``jr3_saturation``: an external load of 400 N on z (full scale 200 N), sustained;
* ``estop``: the controller's ``/tension_controller/emergency_stop`` service;
* ``estop_topic``: a message on ``/emergency_stop`` (lockstep: what its subscription does).

On the nodes engine (``run_trial``: the rig, theory and experiment node as processes over
DDS, real time by default) faults are set over ``/sim_rig/set_parameters`` from an rclpy
node of this script; the request's time is the rig's ``/clock`` when it is sent, and the
fault's is the rig's own record of when it acted (``faults_changed_s`` on
``/sim_rig/state``, published at once, in the bag), between the request and its answer,
whose ``/clock`` is kept too; the e-stops act when the controller receives them, timed from
the request. On the lockstep
engine (one process) the fault goes into ``trial.rig.faults`` at the tick, whose time is
exact. Each repeat uses another simulator seed (noise, frame drops).

Per fault and engine the table gives: the time from the fault to the first
``/tendons/motor_command`` whose efforts are all 0 (control periods of 10 ms, on the bag's
header stamps; min / median / max), how many trials ended ``aborted``, how many bags read
complete (``read_bag``: not truncated, no damage), how many results are invalid (``valid``
false in the result and in ``tendon-grasp analyze``'s verdict of the bag), and the highest
``/tendons/tension`` over the runs against the controller's ceiling
(``config/tension_controller.yaml``) and the rig's absolute one (``config/rig.yaml``);
on the lockstep engine also the simulator's true tension (``true T``, sampled at every tick),
which a frozen load cell hides from ``/tendons/tension``.

Targets: motors at zero within 2 control periods, every trial aborted and invalid, every
bag readable, no tension above the controller's ceiling (recorded, or true where known).
Exit status 1 if one is missed.

``--quick``: one repeat; on the nodes engine only one fault of each route there (a service
call, a message: :data:`QUICK_NODES_FAULTS`), whose time to zero (one trial over DDS, at this
machine's load of the moment) the exit status leaves out.

Usage: python bench/bench_faults.py [--repeats N] [--engines lockstep nodes]
[--faults ...] [--steps N] [--phases U H D] [--real-time-factor F] [--out DIR] [--runs]
[--json FILE] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import yaml

from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.common.paths import config_file
from tendon_grasp_ros.common.ros_env import use_free_domain

CONTROL_PERIOD_S = 0.01
#: Targets.
ZERO_WITHIN_PERIODS = 2.0
STEPS = 12  # the smallest informative plan of grasp 1 whose predicted quality is > 0
PHASES = (0.3, 0.6, 0.3)
SETTLE_S = 0.3
FINGER_1 = [f"f1_t{k}" for k in range(1, 7)]
TENDON = "f1_t2"
SATURATING_WRENCH = [0.0, 0.0, 400.0, 0.0, 0.0, 0.0]
DROP_PROBABILITY = 0.5
#: ``--quick`` on the nodes engine: one fault of each way a fault gets there (a rig parameter
#: set over its service, as the e-stop service is called; a message on the e-stop topic).
QUICK_NODES_FAULTS = ("broken_tendon", "estop_topic")


@dataclass(frozen=True)
class Fault:
    """One fault: where it is injected, and how on each engine."""

    name: str
    what: str
    #: (step, phase) of the plan at whose start it is injected
    at: tuple[int, str]
    #: lockstep: called with the LockstepTrial at the tick
    lockstep: Callable
    #: nodes: called with the bench's Ros helper; returns after the fault was sent
    nodes: Callable


def _estop_lockstep(trial) -> None:
    from std_srvs.srv import Trigger

    res = trial.ctrl.on_emergency_stop(Trigger.Request(), Trigger.Response())
    assert res.success, res.message


def _estop_nodes(ros) -> None:
    from std_srvs.srv import Trigger

    res = ros.call(Trigger, "/tension_controller/emergency_stop", Trigger.Request())
    assert res.success, res.message


FAULTS = {
    f.name: f
    for f in (
        Fault(
            "broken_tendon", f"{TENDON} breaks", (2, "hold"),
            lambda t: t.rig.faults.break_tendon(TENDON),
            lambda r: r.set_rig_param("fault_broken_tendons", [TENDON]),
        ),
        Fault(
            "frozen_load_cells", "finger 1's load cells freeze", (2, "ramp_up"),
            lambda t: [t.rig.faults.freeze_load_cell(n) for n in FINGER_1],
            lambda r: r.set_rig_param("fault_frozen_load_cells", FINGER_1),
        ),
        Fault(
            "silent_tendon", f"{TENDON}'s telemetry stops", (2, "hold"),
            lambda t: t.rig.faults.silence(TENDON),
            lambda r: r.set_rig_param("fault_silent_tendons", [TENDON]),
        ),
        Fault(
            "frame_drop", f"telemetry frames dropped with p {DROP_PROBABILITY}", (2, "hold"),
            lambda t: t.rig.faults.set_drop_probability(DROP_PROBABILITY),
            lambda r: r.set_rig_param("fault_drop_probability", DROP_PROBABILITY),
        ),
        Fault(
            "bus_off", "the drivers go bus-off", (2, "hold"),
            lambda t: t.rig.faults.bus_off(),
            lambda r: r.set_rig_param("fault_bus_off", True),
        ),
        Fault(
            "jr3_saturation", "400 N on z (JR3 full scale 200 N), sustained", (2, "hold"),
            lambda t: t.rig.faults.apply_external_wrench(SATURATING_WRENCH),
            lambda r: r.set_rig_param("fault_external_wrench", SATURATING_WRENCH),
        ),
        Fault("estop", "emergency_stop service", (2, "hold"), _estop_lockstep, _estop_nodes),
        Fault(
            "estop_topic", "/emergency_stop message", (2, "hold"),
            lambda t: t.ctrl.loop.emergency_stop(),  # the subscription's callback
            lambda r: r.publish_estop(),
        ),
    )
}  # fmt: skip


@dataclass
class Run:
    """The figures of one trial."""

    fault: str
    engine: str
    repeat: int
    bag: str = ""
    injected_s: float | None = None
    #: nodes: the rig's clock when the fault request was answered (the fault acted before)
    answered_s: float | None = None
    #: nodes: when the fault acted, the rig's record of it (its faults_changed_s)
    acted_s: float | None = None
    #: from the fault (acted_s where known, else injected_s) to the motors' zero
    zero_periods: float | None = None
    #: nodes: from the request to the motors' zero (an upper bound)
    request_zero_periods: float | None = None
    aborted: bool = False
    readable: bool = False
    result_invalid: bool = False
    analyze_invalid: bool | None = None
    max_tension_n: float | None = None
    #: lockstep: the simulator's true tendon tension, highest at any tick (N)
    true_max_tension_n: float | None = None
    reasons: list[str] = field(default_factory=list)
    error: str = ""

    @property
    def invalid(self) -> bool:
        return self.result_invalid and bool(self.analyze_invalid)

    @property
    def highest_n(self) -> float | None:
        """The highest tension known: recorded, or the simulator's true one if higher."""
        known = [t for t in (self.max_tension_n, self.true_max_tension_n) if t is not None]
        return max(known) if known else None


# -- simulator configs ------------------------------------------------------------------------
def sim_config(tmp: Path, seed: int) -> str:
    """The package's sim.yaml with ``seed``, and load-cell noise on (a frozen cell must be
    told from a steady tension)."""
    data = yaml.safe_load(config_file("sim.yaml").read_text())
    data["seed"] = seed
    cell = data["load_cell"]
    if not cell.get("noise_std_n"):
        cell["noise_std_n"] = 0.01
    path = tmp / f"sim_seed{seed}.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def ceilings() -> tuple[float, float]:
    """The controller's tension ceiling (the highest, if one per tendon) and the rig's
    absolute ``limits.tension_ceiling_n`` (N)."""
    params = yaml.safe_load(config_file("tension_controller.yaml").read_text())
    ceiling = params["tension_controller"]["ros__parameters"]["tension_ceiling_n"]
    rig = yaml.safe_load(config_file("rig.yaml").read_text())
    return float(max(ceiling)), float(rig["limits"]["tension_ceiling_n"])


# -- measuring a bag --------------------------------------------------------------------------
def _stamp_s(msg) -> float:
    st = msg.header.stamp
    return st.sec + st.nanosec * 1e-9


def measure(run: Run) -> None:
    """Readability, the time to motors at zero and the highest tension, from the bag."""
    bag = read_bag(run.bag)
    run.readable = not bag.truncated and not bag.damage
    cmds = [_stamp_s(m) for _, m in bag.decode("/tendons/motor_command") if not any(m.effort)]

    def zero_after(t0: float) -> float | None:
        # a small margin below the fault: the zero command of the very tick it acts in
        later = [t for t in cmds if t >= t0 - 1e-6]
        return (later[0] - t0) / CONTROL_PERIOD_S if later else None

    if run.injected_s is not None:
        if run.engine == "nodes":
            run.acted_s = acted_s(bag, run.injected_s)
            run.request_zero_periods = zero_after(run.injected_s)
        run.zero_periods = zero_after(run.acted_s or run.injected_s)
    tensions = [max(m.effort) for _, m in bag.decode("/tendons/tension") if len(m.effort)]
    run.max_tension_n = max(tensions) if tensions else None


def acted_s(bag, since_s: float) -> float | None:
    """The rig's first record (``/sim_rig/state`` ``faults_changed_s``) of a fault change at
    or after ``since_s``; None for a fault the rig does not make (the e-stops)."""
    for _, msg in bag.decode("/sim_rig/state"):
        changed = json.loads(msg.data).get("faults_changed_s")
        if changed is not None and changed >= since_s - 1e-6:
            return float(changed)
    return None


def analyze_verdicts(runs: list[Run]) -> None:
    """``tendon-grasp analyze --json`` over the bags: its verdict of each."""
    bags = [r for r in runs if r.bag and Path(r.bag).exists()]
    if not bags:
        return
    cmd = [sys.executable, "-m", "tendon_grasp_ros.cli", "analyze", "--json"]
    proc = subprocess.run([*cmd, *(r.bag for r in bags)], capture_output=True, text=True)
    try:
        rows = json.loads(proc.stdout)["runs"]
    except (ValueError, KeyError):
        sys.exit(f"tendon-grasp analyze failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    by_path = {str(Path(row["run"]).resolve()): row for row in rows}
    for r in bags:
        row = by_path.get(str(Path(r.bag).resolve()))
        r.analyze_invalid = None if row is None else not row["valid"]


# -- lockstep -------------------------------------------------------------------------------
def run_lockstep(fault: Fault, run: Run, req) -> None:
    from tendon_grasp_ros.nodes.lockstep_trial import run_lockstep_trial

    step, phase = fault.at

    def on_tick(trial, t: float) -> None:
        true = float(trial.rig.tensions_n().max())
        run.true_max_tension_n = max(run.true_max_tension_n or true, true)
        tick = trial.tick
        if run.injected_s is None and tick.step == step and tick.phase == phase:
            fault.lockstep(trial)
            run.injected_s = t

    result = run_lockstep_trial(req, on_tick=on_tick)
    _take_result(run, result)
    if run.injected_s is None:
        run.error = f"not injected, step {step} {phase} never began: the trial ended {run.reasons}"


def _take_result(run: Run, result: dict) -> None:
    run.bag = result["bag"]
    run.aborted = result.get("state") == "aborted"
    on_disk = json.loads((Path(run.bag) / "result.json").read_text())
    run.result_invalid = result["valid"] is False and on_disk["valid"] is False
    run.reasons = list(result.get("reasons", []))


# -- nodes ----------------------------------------------------------------------------------
class Ros:
    """An rclpy node of this script in its own context, spun in a thread: the rig's
    ``/clock``, service calls, rig parameters, the e-stop topic."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Empty

        from tendon_grasp_ros.nodes import ros_common as rc

        self.ctx = Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("bench_faults", context=self.ctx)
        self.clock_s: float | None = None
        #: the rig's clock when the last request or e-stop message was sent
        self.sent_s: float | None = None
        self.clients: dict = {}
        self.node.create_subscription(Clock, "/clock", self._on_clock, 10)
        self.estop = self.node.create_publisher(Empty, rc.ESTOP_TOPIC, rc.ESTOP_QOS)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on_clock(self, msg) -> None:
        self.clock_s = msg.clock.sec + msg.clock.nanosec * 1e-9

    def call(self, srv_type, name: str, request, timeout_s: float = 10.0):
        """Call a service; :attr:`sent_s` is the rig's clock when the request went out (the
        client is made and matched beforehand, so its discovery is not counted)."""
        client = self.clients.get(name)
        if client is None:
            client = self.clients[name] = self.node.create_client(srv_type, name)
        deadline = time.monotonic() + timeout_s
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                raise RuntimeError(f"no server of {name}")
            time.sleep(0.01)
        self.sent_s = self.clock_s
        future = client.call_async(request)
        while not future.done():
            if time.monotonic() > deadline:
                raise RuntimeError(f"no answer from {name}")
            time.sleep(0.001)
        return future.result()

    def set_rig_param(self, name: str, value) -> None:
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        res = self.call(SetParameters, "/sim_rig/set_parameters", req)
        if not res.results[0].successful:
            raise RuntimeError(f"{name} refused: {res.results[0].reason}")

    def publish_estop(self) -> None:
        from std_msgs.msg import Empty

        self.sent_s = self.clock_s
        self.estop.publish(Empty())

    def close(self) -> None:
        import rclpy

        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)
        self.thread.join(timeout=2.0)


def run_nodes(fault: Fault, run: Run, req, ros: Ros) -> None:
    from tendon_grasp_ros.trial_processes.trial import run_trial

    step, phase = fault.at
    ros.clock_s = None
    fired = threading.Event()
    done = threading.Event()
    errors: list[str] = []

    def inject() -> None:
        try:
            run.injected_s = ros.clock_s
            if fault.name == "estop_topic":
                # a client-side publisher: make sure the controller has matched it
                deadline = time.monotonic() + 5.0
                while ros.estop.get_subscription_count() < 1:
                    if time.monotonic() > deadline:
                        raise RuntimeError("no subscriber of /emergency_stop")
                    time.sleep(0.01)
                run.injected_s = ros.clock_s
            ros.sent_s = None
            fault.nodes(ros)
            run.injected_s = ros.sent_s if ros.sent_s is not None else run.injected_s
            if fault.name != "estop_topic":  # a message has no answer
                run.answered_s = ros.clock_s
        except Exception as err:  # reported with the run
            errors.append(f"injection failed: {err}")
        finally:
            done.set()

    def progress(info: dict) -> None:
        if info.get("event") == "abort" or fired.is_set():
            return
        if info["step"] == step and info["phase"] == phase:
            fired.set()
            threading.Thread(target=inject, daemon=True).start()

    result = run_trial(req, progress)
    done.wait(15.0)
    _take_result(run, result)
    run.error = "; ".join(errors)
    if not fired.is_set():
        before = f": the trial ended {run.reasons}" if run.reasons else ""
        run.error = run.error or f"not injected, step {step} {phase} never began{before}"


# -- the campaign ---------------------------------------------------------------------------
def campaign(args, out: Path, log: Callable[[str], None]) -> list[Run]:
    from tendon_grasp_ros.experiment.request import TrialRequest

    runs: list[Run] = []
    ros = Ros() if "nodes" in args.engines else None
    try:
        for engine in args.engines:
            faults = args.faults
            if args.quick and engine == "nodes":
                faults = [f for f in faults if f in QUICK_NODES_FAULTS] or faults[:1]
            for name in faults:
                fault = FAULTS[name]
                for k in range(args.repeats):
                    run = Run(name, engine, k)
                    tag = f"{engine}_{name}_{k}"
                    req = TrialRequest(
                        max_steps=args.steps,
                        real_time_factor=args.real_time_factor,
                        output_dir=str(out / "runs"),
                        bag_name=tag,
                        sim_config=sim_config(out, k),
                        ramp_up_s=args.phases[0],
                        hold_s=args.phases[1],
                        ramp_down_s=args.phases[2],
                        timeout_s=300.0,
                        rig_id=f"bench-faults-{os.getpid()}-{tag}" if engine == "nodes" else "",
                        settle_s=SETTLE_S,
                        engine=engine,
                        **({"pretension_settle_s": 0.2} if args.quick else {}),
                    )
                    t0 = time.perf_counter()
                    try:
                        if engine == "lockstep":
                            run_lockstep(fault, run, req)
                        else:
                            run_nodes(fault, run, req, ros)
                        measure(run)
                    except Exception as err:  # a failed run is a missed target, shown
                        run.error = run.error or f"{type(err).__name__}: {err}"
                    runs.append(run)
                    zero = "never" if run.zero_periods is None else f"{run.zero_periods:.1f}"
                    log(
                        f"{tag}: {time.perf_counter() - t0:.1f} s, zero after {zero} periods,"
                        f" {'aborted' if run.aborted else 'NOT aborted'}"
                        + (f", {run.error}" if run.error else "")
                    )
    finally:
        if ros is not None:
            ros.close()
    analyze_verdicts(runs)
    return runs


def _count(runs: list[Run], pred) -> str:
    return f"{sum(1 for r in runs if pred(r))}/{len(runs)}"


def table(runs: list[Run], ceiling_n: float, limit_n: float) -> tuple[list[str], dict]:
    """The table's lines, and the targets with whether each is met."""
    head = (
        f"{'fault':<18} {'engine':<8} {'runs':>4}  {'zero min/med/max (periods)':<27}"
        f" {'aborted':>7} {'readable':>8} {'invalid':>7} {'max T (N)':>9} {'true T':>9}"
        f" {f'>{ceiling_n:g} N':>6} {f'>{limit_n:g} N':>6}"
    )
    lines = [head, "-" * len(head)]
    rows: dict[tuple[str, str], list[Run]] = {}
    for r in runs:
        rows.setdefault((r.fault, r.engine), []).append(r)
    for (fault, engine), rs in rows.items():
        zeros = [r.zero_periods for r in rs if r.zero_periods is not None]
        never = len(rs) - len(zeros)
        if zeros:
            z = f"{min(zeros):.1f} / {statistics.median(zeros):.1f} / {max(zeros):.1f}"
            z += f" ({never} never)" if never else ""
        else:
            z = "never"
        tmax = [r.max_tension_n for r in rs if r.max_tension_n is not None]
        true = [r.true_max_tension_n for r in rs if r.true_max_tension_n is not None]
        lines.append(
            f"{fault:<18} {engine:<8} {len(rs):>4}  {z:<27}"
            f" {_count(rs, lambda r: r.aborted):>7} {_count(rs, lambda r: r.readable):>8}"
            f" {_count(rs, lambda r: r.invalid):>7}"
            f" {(f'{max(tmax):.2f}' if tmax else '-'):>9}"
            f" {(f'{max(true):.2f}' if true else '-'):>9}"
            f" {_count(rs, lambda r: (r.highest_n or 0) > ceiling_n):>6}"
            f" {_count(rs, lambda r: (r.highest_n or 0) > limit_n):>6}"
        )
    ok = {
        f"motors at zero within {ZERO_WITHIN_PERIODS:g} control periods": all(
            r.zero_periods is not None and r.zero_periods <= ZERO_WITHIN_PERIODS for r in runs
        ),
        "every trial aborted": all(r.aborted for r in runs),
        "every trial invalid": all(r.invalid for r in runs),
        "every bag readable": all(r.readable for r in runs),
        f"never above the {ceiling_n:g} N ceiling": all(
            r.highest_n is not None and r.highest_n <= ceiling_n for r in runs
        ),
        "no run failed": all(not r.error for r in runs),
    }
    return lines, ok


def add_figures(results, runs: list[Run], ceiling_n: float) -> None:
    """Per fault and engine the time to zero; over all the counts and the highest tension."""
    rows: dict[tuple[str, str], list[Run]] = {}
    for r in runs:
        rows.setdefault((r.fault, r.engine), []).append(r)
    for (fault, engine), rs in rows.items():
        zeros = [r.zero_periods for r in rs if r.zero_periods is not None]
        never = len(rs) - len(zeros)
        results.add(
            f"{fault}, {engine} engine: fault to motors at zero"
            + (f" ({never} of {len(rs)} never)" if never else ""), "control periods", zeros,
            target=f"<= {ZERO_WITHIN_PERIODS:g} periods",
        )  # fmt: skip
    for engine in dict.fromkeys(r.engine for r in runs):
        rs = [r for r in runs if r.engine == engine]
        for name, pred in (
            ("aborted", lambda r: r.aborted),
            ("invalid", lambda r: r.invalid),
            ("bags readable", lambda r: r.readable),
        ):
            results.add(
                f"{engine} engine, every fault: trials {name}", f"of {len(rs)}",
                sum(1 for r in rs if pred(r)), target=f"{len(rs)} of {len(rs)}",
            )  # fmt: skip
        highest = [r.highest_n for r in rs if r.highest_n is not None]
        results.add(
            f"{engine} engine, every fault: highest tension, recorded or true", "N",
            max(highest) if highest else None, target=f"<= {ceiling_n:g} N",
        )  # fmt: skip


def main() -> int:
    from results import Results, add_option  # (bench/ is on the path when run as a script)

    results = Results(__file__)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_option(parser)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--engines", nargs="+", choices=("lockstep", "nodes"),
                        default=["lockstep", "nodes"])  # fmt: skip
    parser.add_argument("--faults", nargs="+", choices=list(FAULTS), default=list(FAULTS))
    parser.add_argument("--steps", type=int, default=STEPS, help="steps of each plan")
    parser.add_argument("--phases", type=float, nargs=3, default=PHASES,
                        metavar=("UP", "HOLD", "DOWN"), help="phase durations (s)")  # fmt: skip
    parser.add_argument("--real-time-factor", type=float, default=1.0, help="nodes engine")
    parser.add_argument("--out", help="keep the bags here (default: a scratch directory)")
    parser.add_argument("--runs", action="store_true", help="print every run as JSON too")
    parser.add_argument(
        "--quick", action="store_true", help="seconds a trial: 1 repeat, 2 faults on nodes"
    )
    if "--quick" in sys.argv[1:]:
        parser.set_defaults(repeats=1)
    args = parser.parse_args()
    ceiling_n, limit_n = ceilings()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out) if args.out else Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        runs = campaign(args, out, lambda s: print(s, file=sys.stderr, flush=True))
        wall = time.perf_counter() - t0
        lines, ok = table(runs, ceiling_n, limit_n)
        print(
            f"fault campaign: {len(args.faults)} faults x {len(args.engines)} engines x"
            f" {args.repeats} repeats, {args.steps} steps, phases"
            f" {'/'.join(f'{p:g}' for p in args.phases)} s, injected at step 2"
            f" (hold; frozen load cells: ramp up); {wall:.0f} s"
            + (f"; --quick: on nodes only {', '.join(QUICK_NODES_FAULTS)}" if args.quick else "")
        )
        print("\n".join(lines))
        print()
        for (fault, engine), reasons in _first_reasons(runs).items():
            print(f"{fault} / {engine}: {reasons}")
        print("\n".join(answer_table(runs)))
        for r in runs:
            if r.error or (r.analyze_invalid is None and r.bag):
                print(f"{r.fault} / {r.engine} #{r.repeat}: {r.error or 'no analyze verdict'}")
        if args.runs:
            print(json.dumps([{**r.__dict__, "invalid": r.invalid} for r in runs], indent=1))
    add_figures(results, runs, ceiling_n)
    results.write(args.json_out)
    missed = [k for k, v in ok.items() if not v]
    print(
        "targets: "
        + "; ".join(f"{k} {'ok' if v else 'MISSED'}" for k, v in ok.items())
        + (f" -> {len(missed)} missed" if missed else " -> all met")
    )
    if args.quick and missed:
        # One trial of each: the nodes engine's time to zero (over DDS, on the wall clock)
        # is this machine's load of the moment as much as the code's; the exit status
        # counts the lockstep engine's (simulated time) for it, and every other target.
        zero = next(iter(ok))
        _, lockstep = table([r for r in runs if r.engine == "lockstep"], ceiling_n, limit_n)
        missed = [k for k in missed if k != zero or not lockstep[zero]]
        print(f"--quick: the nodes engine's time to zero not counted; {len(missed)} missed")
    return 1 if missed else 0


def answer_table(runs: list[Run]) -> list[str]:
    """Nodes engine, from each fault's request: when the fault acted (the rig's record),
    when the request was answered (its /clock), and the motors' zero (an upper bound of the
    table's figure, which counts from the fault's act)."""
    rows: dict[tuple[str, str], list[Run]] = {}
    for r in runs:
        if r.answered_s is not None and r.injected_s is not None:
            rows.setdefault((r.fault, r.engine), []).append(r)
    if not rows:
        return []
    lines = [
        "",
        "nodes engine, counted from the request (periods): when the fault acted (the rig's"
        " record), when the request was answered, and the zero (an upper bound):",
        f"{'fault':<18} {'acted min/med/max':<20} {'answered min/med/max':<22}"
        f" {'zero min/med/max':<20}",
    ]

    def mmm(xs: list[float]) -> str:
        if not xs:
            return "-"
        return f"{min(xs):.1f} / {statistics.median(xs):.1f} / {max(xs):.1f}"

    for (fault, _), rs in rows.items():
        acted = [(r.acted_s - r.injected_s) / CONTROL_PERIOD_S for r in rs if r.acted_s]
        ack = [(r.answered_s - r.injected_s) / CONTROL_PERIOD_S for r in rs]
        zero = [r.request_zero_periods for r in rs if r.request_zero_periods is not None]
        lines.append(f"{fault:<18} {mmm(acted):<20} {mmm(ack):<22} {mmm(zero):<20}")
    return lines


def _first_reasons(runs: list[Run]) -> dict[tuple[str, str], str]:
    """The abort reason of each row's first run with the fault injected (what tripped)."""
    out: dict[tuple[str, str], str] = {}
    for r in sorted(runs, key=lambda r: r.injected_s is None):  # stable: injected first
        key = (r.fault, r.engine)
        if key not in out:
            out[key] = (r.reasons[0] if r.reasons else "no reason given")[:150]
    order = dict.fromkeys((r.fault, r.engine) for r in runs)  # the table's order
    return {key: out[key] for key in order}


if __name__ == "__main__":
    use_free_domain(62)  # before any rclpy: LOCALHOST, a domain no other graph is on
    sys.exit(main())

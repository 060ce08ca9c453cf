"""Start the simulated rig, the theory node and the experiment node as separate processes.

What `tendon-grasp demo` and `tendon-grasp campaign` run: each node in its own process on
this host, talking over DDS. DDS discovery is kept on this host
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) on the caller's ``ROS_DOMAIN_ID`` (42 if
unset). Every process is stopped on success, failure or Ctrl-C.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from tendon_grasp_ros.common.ros_env import ros_environment
from tendon_grasp_ros.experiment.request import TrialFailed, TrialRequest
from tendon_grasp_ros.experiment.trial_session import plan_trial

READY_LINE = "sim_rig ready"
READY_TIMEOUT_S = 90.0
STOP_TIMEOUT_S = 10.0
#: After a rig process stopped, the experiment node's own result is awaited this long (s).
RIG_GONE_GRACE_S = 15.0


class NodeProcess:
    """One child process whose output lines are kept and offered to a callback."""

    def __init__(
        self,
        name: str,
        args: list[str],
        env: dict[str, str],
        log_path: Path,
        on_line: Callable[[str], None] | None = None,
    ) -> None:
        self.name = name
        self.log = log_path.open("w")
        self.lines: deque[str] = deque(maxlen=200)
        self.on_line = on_line
        self.proc = subprocess.Popen(
            [sys.executable, "-m", *args],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            start_new_session=True,
        )
        self.reader = threading.Thread(target=self._read, name=f"{name}-out", daemon=True)
        self.reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            self.lines.append(line)
            self.log.write(line + "\n")
            if self.on_line:
                self.on_line(line)
        self.log.flush()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self) -> int | None:
        """SIGINT (clean shutdown), then SIGTERM, then SIGKILL; returns the exit code."""
        for sig, wait in (
            (signal.SIGINT, STOP_TIMEOUT_S),
            (signal.SIGTERM, 5.0),
            (signal.SIGKILL, 5.0),
        ):
            if self.proc.poll() is not None:
                break
            try:
                self.proc.send_signal(sig)
                self.proc.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                continue
            except ProcessLookupError:
                break
        self.reader.join(timeout=2.0)
        self.log.close()
        return self.proc.poll()


class TerminateAsInterrupt:
    """While active, SIGTERM raises KeyboardInterrupt, so the children are stopped too."""

    def __enter__(self):
        self.previous = None
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGTERM, self._raise)
        return self

    @staticmethod
    def _raise(signum, frame):
        raise KeyboardInterrupt

    def __exit__(self, *exc):
        if self.previous is not None:
            signal.signal(signal.SIGTERM, self.previous)


def run_trial(
    req: TrialRequest, progress: Callable[[dict], None] | None = None, *, linger_s: float = 0.0
) -> dict:
    """Run one trial to the end; returns the experiment node's result (bag, qualities).

    ``req.engine`` picks the processes over DDS or the lockstep simulation in this process.
    ``linger_s`` (nodes engine): keep every process running that long after the result,
    the experiment node idle as an operator's would stay, ``progress`` told
    ``{"event": "idle"}`` at its start (what ``bench/bench_experiment_cpu.py`` measures).
    """
    req.check()
    with TerminateAsInterrupt():
        if req.engine == "lockstep":
            from tendon_grasp_ros.nodes.lockstep_trial import run_lockstep_trial

            return run_lockstep_trial(req, progress)
        return _run_trial(req, progress, linger_s)


def rig_priority_args(thread_priority: int, process_priority: int) -> list[str]:
    """ROS arguments of the rig's real-time scheduling: the control loop (and its CAN
    receive thread) on ``thread_priority``, the JR3 stream one below, the process's other
    threads on ``process_priority`` (set by the controller, configured first)."""
    if not thread_priority:
        return []
    return [
        "-p", f"tension_controller:thread_priority:={thread_priority}",
        "-p", f"tension_controller:process_priority:={process_priority}",
        "-p", f"jr3_node:thread_priority:={thread_priority - 1}",
    ]  # fmt: skip


#: The nodes of a trial, in their order of start: the executable of each (``ros2 run``, a
#: launch file) and its module (what the nodes engine runs as ``python -m``).
TRIAL_NODES = {
    "sim_rig": "tendon_grasp_ros.nodes.sim_rig",
    "theory_node": "tendon_grasp_ros.nodes.theory_node",
    "experiment_node": "tendon_grasp_ros.nodes.experiment_node",
}


def trial_tag(req: TrialRequest, design_name: str) -> str:
    """The trial's bag name (and its logs'): ``req.bag_name``, or ``<time>_<grasp>_<design>``."""
    return req.bag_name or f"{time.strftime('%Y%m%d_%H%M%S')}_{req.grasp}_{design_name}"


def trial_arguments(
    req: TrialRequest,
    bag_name: str,
    *,
    exit_when_done: bool = True,
    progress_stdout: bool = False,
    params_files: dict[str, list[str]] | None = None,
) -> dict[str, list[str]]:
    """Each node's command line after its executable (:data:`TRIAL_NODES`), the same on
    every route: ``tendon-grasp demo`` and ``campaign`` (:func:`run_trial`) and
    ``launch/sim_trial.launch.py``, so each writes the same bag of the same request.

    ``params_files`` (node -> files) are read before the trial's parameters, which win.
    ``exit_when_done`` and ``progress_stdout`` are the experiment node's (a launcher's
    business: what it waits for, what it reads), not the trial's."""
    files = {n: [a for f in (params_files or {}).get(n, []) for a in ("--params-file", f)]
             for n in TRIAL_NODES}  # fmt: skip
    study = ["--study", req.study] if req.study else []
    design = ["--design", req.design] if req.design else []
    rig = ["--grasp", req.grasp, *study, *design, "--real-time-factor", str(req.real_time_factor)]
    if req.sim_config:
        rig += ["--sim-config", req.sim_config]
    # The paper sampled and controlled at 100 Hz; faster streams are for live inspection.
    rig += [
        "--telemetry-rate-hz", str(req.telemetry_rate_hz),
        "--ros-args", *files["sim_rig"],
        "-p", f"jr3_node:publish_rate_hz:={req.jr3_rate_hz}",
        "-p", f"sim_rig:clock_lag_limit_s:={req.clock_lag_limit_s}",
    ]  # fmt: skip
    if req.rig_id:
        rig += ["-p", f"sim_rig:rig_id:={_param(req.rig_id)}"]
    rig += rig_priority_args(req.thread_priority, req.process_priority)
    # The theory node publishes latched predictions once: it needs no simulated clock.
    theory = ["--ros-args", *files["theory_node"]]
    for k in ("grasp", "design", "study"):
        theory += ["-p", f"{k}:={_param(getattr(req, k))}"]
    params = {
        **req.node_params(),
        "bag_name": bag_name,
        "autostart": True,
        "exit_when_done": exit_when_done,
        **({"progress_stdout": True} if progress_stdout else {}),
    }
    # The simulated rig's time (its /clock) at every real-time factor: the experiment
    # node's phase markers and the rig's sample stamps then share one time base.
    experiment = ["--ros-args", *files["experiment_node"], "-p", "use_sim_time:=true"]
    for k, v in params.items():
        experiment += ["-p", f"{k}:={_param(v)}"]
    return {"sim_rig": rig, "theory_node": theory, "experiment_node": experiment}


def _run_trial(
    req: TrialRequest, progress: Callable[[dict], None] | None, linger_s: float = 0.0
) -> dict:
    # The plan the experiment node will make, made here first: a trial it cannot run is
    # refused before any process starts (the same ValueError as the lockstep engine's).
    planning = plan_trial(req.settings())
    env = ros_environment()
    logs = Path(req.output_dir) / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    tag = trial_tag(req, planning.study.selected.name)
    args = {
        name: [TRIAL_NODES[name], *a]
        for name, a in trial_arguments(
            req, tag, exit_when_done=not linger_s > 0, progress_stdout=True
        ).items()
    }
    ready = threading.Event()
    result: dict = {}

    def rig_line(line: str) -> None:
        if line.startswith(READY_LINE):
            ready.set()

    def exp_line(line: str) -> None:
        if line.startswith("PROGRESS ") and progress:
            progress(json.loads(line[9:]))
        elif line.startswith("ABORT ") and progress:
            progress(dict(json.loads(line[6:]), event="abort"))
        elif line.startswith("RESULT "):
            result.update(json.loads(line[7:]))

    procs: list[NodeProcess] = []
    try:
        rig = NodeProcess("sim_rig", args["sim_rig"], env, logs / f"{tag}_sim_rig.log", rig_line)
        procs.append(rig)
        deadline = time.monotonic() + READY_TIMEOUT_S
        while not ready.wait(0.2):
            if not rig.alive() or time.monotonic() > deadline:
                raise TrialFailed("the simulated rig did not start:\n" + "\n".join(rig.lines))
        theory = NodeProcess("theory_node", args["theory_node"], env, logs / f"{tag}_theory.log")
        procs.append(theory)
        exp = NodeProcess(
            "experiment_node", args["experiment_node"], env, logs / f"{tag}_experiment.log",
            exp_line,
        )  # fmt: skip
        procs.append(exp)
        deadline = time.monotonic() + req.timeout_s
        stopped: dict[str, float] = {}
        idle_from = None
        while exp.alive():
            now = time.monotonic()
            if result and linger_s > 0:
                if idle_from is None:
                    idle_from = now
                    if progress:
                        progress({"event": "idle"})
                if now - idle_from >= linger_s:
                    break
            if now > deadline:
                raise TrialFailed(f"the trial did not finish in {req.timeout_s:.0f} s")
            for p in procs[:2]:
                if not p.alive():
                    stopped.setdefault(p.name, now)
            # The experiment node notices a stopped rig by itself and ends the trial
            # (aborted, bag closed, result invalid); it is given that long to say so.
            if stopped and now - min(stopped.values()) > RIG_GONE_GRACE_S:
                name = min(stopped, key=stopped.get)
                proc = next(p for p in procs if p.name == name)
                raise TrialFailed(f"{name} stopped:\n" + "\n".join(proc.lines))
            time.sleep(0.05)
        if idle_from is None:  # (the node ended by itself: its last lines)
            exp.reader.join(timeout=5.0)
        if not result:
            raise TrialFailed(
                "the experiment node ended without a result:\n" + "\n".join(exp.lines)
            )
        return result
    finally:
        # the experiment node first: it closes the bag. Each process's exit status goes
        # with the result: a rig process that did not end cleanly (status 0 on the
        # interrupt) is told, not hidden behind a valid trial.
        exits = {p.name: p.stop() for p in reversed(procs)}
        if result:
            result["exit_status"] = exits


def unclean_exits(result: dict) -> dict[str, int | None]:
    """The processes of a nodes-engine trial (``result["exit_status"]``) that did not end as
    documented: the rig and theory processes with 0 on the launcher's interrupt, the
    experiment node by itself with 0 for a valid result and 1 for an invalid one."""
    expected = {"experiment_node": 0 if result.get("valid") else 1}
    return {
        name: status
        for name, status in result.get("exit_status", {}).items()
        if status != expected.get(name, 0)
    }


def _param(value: Any) -> str:
    """``value`` as the value of a ``-p name:=value`` argument; a string quoted, so rcl
    keeps it one (``on``, ``1e3`` or ``''`` unquoted would be a bool, a number, empty)."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    return str(value)

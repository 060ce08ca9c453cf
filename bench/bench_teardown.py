"""The node processes end cleanly, many times over, with the nodes' executor.

rclpy's EventsExecutor aborts a process that destroys it while it still holds callbacks of
its nodes ("Destroying callback manager with callbacks remaining"); the nodes release it
first (``nodes/ros_common.release_executor``). A crash of that kind is rare, so this
starts and stops the processes many times and counts every exit that is not clean:

* ``trial``: whole short trials over DDS (rig, theory and experiment processes); each
  process's exit status (the experiment node's own, the others' after the launcher's
  SIGINT) and its log;
* ``signal``: a ``sim_rig`` (its loops, JR3 stream and clock running) and an idle
  experiment node, each stopped with SIGINT or SIGTERM after a random time.

A clean exit is the documented status (0; the experiment node 130 when interrupted and
0 or 1 after its trial), within 2 s of the signal, and no "Fatal Python error",
"Traceback" or "callbacks remaining" in the output. Prints one line per run and the
counts per executor (``--executors events single`` side by side).

``--quick``: one trial (phases 0.1 / 0.2 / 0.1 s) and two signals (SIGINT to a ``sim_rig``
and to an experiment node) per executor.

Usage: python bench/bench_teardown.py [--trials K] [--signals M] [--executors ...] [--json FILE]
[--quick]
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

from results import Results, add_option

from tendon_grasp_ros.common.ros_env import ros_environment, use_free_domain
from tendon_grasp_ros.experiment.request import TrialRequest
from tendon_grasp_ros.trial_processes.trial import READY_LINE, run_trial, unclean_exits

CRASH_WORDS = ("Fatal Python error", "Traceback", "callbacks remaining", "core dumped")
EXIT_WITHIN_S = 2.0
#: The trials' phases (s).
TRIAL = {"ramp_up_s": 0.2, "hold_s": 0.3, "ramp_down_s": 0.2, "settle_s": 0.2}
#: ``--quick``: shorter phases, a short rest at the pretension.
QUICK_TRIAL = {"ramp_up_s": 0.1, "hold_s": 0.2, "ramp_down_s": 0.1, "settle_s": 0.1,
               "pretension_settle_s": 0.2}  # fmt: skip


def crash_text(text: str) -> str | None:
    return next((w for w in CRASH_WORDS if w in text), None)


def one_trial(out: Path, tag: str) -> str | None:
    """None if every process of a short trial ended cleanly, else what went wrong."""
    req = TrialRequest(
        max_steps=12, real_time_factor=1.0, output_dir=str(out), bag_name=tag, **TRIAL,
        timeout_s=120.0,
    )  # fmt: skip
    result = run_trial(req)
    exits = result.get("exit_status", {})
    if unclean_exits(result) or len(exits) != 3:
        return f"exit status {exits}"
    for log in sorted(Path(out).rglob(f"{tag}_*.log")):
        word = crash_text(log.read_text(errors="replace"))
        if word:
            return f"{log.name}: {word}"
    return None


def one_signal(out: Path, tag: str, node: str, sig: int, rng: random.Random) -> str | None:
    """Start ``node``, wait until it serves, a random 0-1.5 s more, send ``sig``."""
    log = out / f"{tag}.log"
    if node == "sim_rig":
        args = ["tendon_grasp_ros.nodes.sim_rig", "--ros-args", "-p", f"sim_rig:rig_id:={tag}"]
        ready = READY_LINE
        expected = 0
    else:
        args = [
            "tendon_grasp_ros.nodes.experiment_node", "--ros-args",
            "-p", f"output_dir:={out}", "-p", f"bag_name:={tag}",
        ]  # fmt: skip
        ready = "recording to"
        expected = 130
    with log.open("w") as f:
        proc = subprocess.Popen(
            [sys.executable, "-m", *args], env=ros_environment(), stdout=f,
            stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip
    try:
        deadline = time.monotonic() + 60.0
        while ready not in log.read_text(errors="replace"):
            if proc.poll() is not None or time.monotonic() > deadline:
                return f"did not start: {log.read_text(errors='replace')[-400:]}"
            time.sleep(0.05)
        time.sleep(rng.uniform(0.0, 1.5))
        t0 = time.monotonic()
        proc.send_signal(sig)
        status = proc.wait(timeout=10.0)
        took = time.monotonic() - t0
    except subprocess.TimeoutExpired:
        return "did not stop within 10 s"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5.0)
    word = crash_text(log.read_text(errors="replace"))
    if word or status != expected or took > EXIT_WITHIN_S:
        word = word or "no crash text"
        return f"status {status} (expected {expected}) after {took:.2f} s, {word}"
    return None


def main() -> None:
    results = Results(__file__)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_option(ap)
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--signals", type=int, default=12)
    ap.add_argument("--executors", nargs="+", default=["events", "single"])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="1 trial, 2 signals per executor")
    if "--quick" in sys.argv[1:]:
        ap.set_defaults(trials=1, signals=2)
    args = ap.parse_args()
    if args.quick:
        TRIAL.update(QUICK_TRIAL)
    rng = random.Random(args.seed)
    tally: dict[str, list[int]] = {e: [0, 0] for e in args.executors}  # runs, unclean
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(max(args.trials, args.signals)):
            for executor in args.executors:
                os.environ["TENDON_GRASP_EXECUTOR"] = executor
                runs = []
                if k < args.trials:
                    runs.append(("trial", lambda t: one_trial(Path(tmp), t)))
                if k < args.signals:
                    node = ("sim_rig", "experiment_node")[k % 2]
                    sig = (signal.SIGINT, signal.SIGTERM)[(k // 2) % 2]
                    runs.append(
                        (
                            f"{node} {signal.Signals(sig).name}",
                            lambda t, n=node, s=sig: one_signal(Path(tmp), t, n, s, rng),
                        )
                    )
                for what, run in runs:
                    tag = f"td_{executor}_{k}_{what.split()[0]}"
                    problem = run(tag)
                    tally[executor][0] += 1
                    tally[executor][1] += problem is not None
                    print(f"{executor:6} {k:3d} {what:26} {problem or 'clean'}", flush=True)
    for executor, (runs, unclean) in tally.items():
        print(f"{executor:6}: {unclean} unclean exits of {runs} runs")
        results.add(
            f"unclean exits, {executor} executor ({args.trials} trials, {args.signals}"
            " signals)", f"of {runs} runs", unclean, target="0",
        )  # fmt: skip
    results.write(args.json_out)


if __name__ == "__main__":
    use_free_domain(64)  # before any rclpy: LOCALHOST, a domain no other graph is on
    main()

"""CPU of the experiment node during a trial over DDS, with each rclpy executor, side by side.

Runs the same short nodes-engine trial (the rig, theory and experiment nodes as processes,
real time) once per executor and repeat, alternating, with ``TENDON_GRASP_EXECUTOR`` set to
``events`` (``rclpy.experimental.EventsExecutor``, the nodes' default) or ``single``
(rclpy's SingleThreadedExecutor), and samples the experiment node process's CPU time
(``/proc/<pid>/stat``) while its plan runs and for ``AFTER_S`` after its result, while it
idles (its first ``SETTLE_S`` apart). Prints the shares of one core per run and the
medians per executor, with whether each trial's result was valid (a faster executor that
loses the trial's validity is no gain) and, for each of the rig's stamped streams, how many
messages the rig published between its first and last recorded state and how many of them
the bag holds (the result's ``recording_losses``): a faster recorder that loses messages is
no gain either.

``--busy B``: every trial beside B processes spinning a core each. ``--quick``: seconds
per trial, one trial per executor with phases of 0.1 / 0.3 / 0.1 s, watched 2.5 s after it.

Usage: python bench/bench_experiment_cpu.py [--repeats K] [--steps N] [--executors events]
       [--busy B] [--json FILE] [--quick]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

from busy import busy_processes
from results import Results, add_option

from tendon_grasp_ros.common.ros_env import use_free_domain
from tendon_grasp_ros.experiment.request import TrialRequest
from tendon_grasp_ros.trial_processes.trial import run_trial

TICKS_S = os.sysconf("SC_CLK_TCK")
#: How long the experiment node is watched idling after its result (s): the first
#: ``SETTLE_S`` (the node drops its subscriptions and timers, the others' DDS readers and
#: writers unmatch) and the rest, its steady idle, are told apart.
AFTER_S = 8.0
SETTLE_S = 2.0
WINDOWS = ("during", "settling", "after")
#: The trials' phases (s).
TRIAL = {"ramp_up_s": 0.3, "hold_s": 0.6, "ramp_down_s": 0.3, "settle_s": 0.3}
#: ``--quick``: shorter phases, a short rest at the pretension.
QUICK_TRIAL = {"ramp_up_s": 0.1, "hold_s": 0.3, "ramp_down_s": 0.1, "settle_s": 0.1,
               "pretension_settle_s": 0.2}  # fmt: skip


def find_pid(tag: str) -> int | None:
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        named = f"bag_name:={tag} " in cmd or f"bag_name:='{tag}'" in cmd  # (quoted or not)
        if "tendon_grasp_ros.nodes.experiment_node" in cmd and named:
            return int(entry.name)
    return None


def cpu_s(pid: int) -> float | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / TICKS_S  # utime + stime


def one_trial(out: Path, tag: str, executor: str, steps: int) -> tuple:
    """The experiment node's share of a core while its plan runs, in the first
    ``SETTLE_S`` after its result and in the rest of ``AFTER_S`` (it idles, as an
    operator's node stays up); whether the result was valid; its ``recording_losses``."""
    os.environ["TENDON_GRASP_EXECUTOR"] = executor
    running = threading.Event()
    idle_at: list[float] = []
    samples: dict[str, list[tuple[float, float]]] = {w: [] for w in WINDOWS}
    stop = threading.Event()

    def progress(info: dict) -> None:
        if info.get("event") == "idle":
            idle_at.append(time.monotonic())
        elif info.get("step", -1) >= 0:
            running.set()

    def sample() -> None:
        pid = None
        while not stop.is_set():
            pid = pid or find_pid(tag)
            if pid is not None and running.is_set():
                c, now = cpu_s(pid), time.monotonic()
                if c is not None:
                    if not idle_at:
                        samples["during"].append((now, c))
                    elif now - idle_at[0] < AFTER_S - 0.5:  # (then the launcher stops it)
                        # each window starts with the last sample of the one before
                        w = "settling" if now - idle_at[0] < SETTLE_S else "after"
                        before = samples[WINDOWS[WINDOWS.index(w) - 1]]
                        if not samples[w] and before:
                            samples[w].append(before[-1])
                        samples[w].append((now, c))
            stop.wait(0.25)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    req = TrialRequest(
        max_steps=steps, real_time_factor=1.0, output_dir=str(out), bag_name=tag,
        **TRIAL, timeout_s=300.0,
    )  # fmt: skip
    try:
        result = run_trial(req, progress, linger_s=AFTER_S)
    finally:
        stop.set()
        sampler.join(2.0)
    shares = []
    for what, s in samples.items():
        if len(s) < 2:
            raise RuntimeError(f"{tag}: too few CPU samples of the experiment node ({what})")
        (t0, c0), (t1, c1) = s[0], s[-1]
        shares.append((c1 - c0) / (t1 - t0))
    return (*shares, bool(result.get("valid")), result.get("recording_losses") or {})


def main() -> None:
    results = Results(__file__)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_option(ap)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--steps", type=int, default=12)
    ap.add_argument(
        "--executors", nargs="+", choices=("events", "single"), default=["events", "single"]
    )
    ap.add_argument("--busy", type=int, default=0, help="processes spinning a core each")
    ap.add_argument("--quick", action="store_true", help="seconds: 1 short trial per executor")
    if "--quick" in sys.argv[1:]:
        ap.set_defaults(repeats=1)
    args = ap.parse_args()
    if args.quick:
        global AFTER_S, SETTLE_S
        AFTER_S, SETTLE_S = 2.5, 1.0
        TRIAL.update(QUICK_TRIAL)
    shares: dict[str, list[tuple[float, ...]]] = {e: [] for e in args.executors}
    valids: dict[str, list[bool]] = {e: [] for e in args.executors}
    lost: dict[str, int] = dict.fromkeys(args.executors, 0)
    with tempfile.TemporaryDirectory() as tmp, busy_processes(args.busy):
        for k in range(args.repeats):
            for executor in shares:
                tag = f"cpu_{executor}_{k}"
                *share, valid, losses = one_trial(Path(tmp), tag, executor, args.steps)
                shares[executor].append(tuple(share))
                valids[executor].append(valid)
                lost[executor] += sum(p - r for p, r in losses.values())
                gaps = ", ".join(f"{t} {p - r} of {p}" for t, (p, r) in losses.items()) or "-"
                print(
                    f"{tag}: experiment node {100 * share[0]:.1f} % of a core during the trial,"
                    f" {100 * share[1]:.1f} % in the {SETTLE_S:.0f} s after it,"
                    f" {100 * share[2]:.1f} % from then on; valid {valid}; not recorded: {gaps}",
                    flush=True,
                )
    for executor, s in shares.items():
        for k, what in enumerate(WINDOWS):
            v = [100 * x[k] for x in s]
            print(
                f"{executor:6} {what:8}: median {statistics.median(v):.1f} % of a core "
                f"(min {min(v):.1f}, max {max(v):.1f}, {len(v)} trials)"
            )
    main_kind = "events" if "events" in shares else next(iter(shares))
    other = next((e for e in shares if e != main_kind), None)
    label = {"events": "EventsExecutor", "single": "SingleThreadedExecutor"}
    busy = f", beside {args.busy} busy processes" if args.busy else ""
    windows = {
        "during": (f"during a {args.steps}-step trial at real time", "<= 15 %"),
        "settling": (f"in the {SETTLE_S:g} s after its result", None),
        "after": (f"idle, from {SETTLE_S:g} s to {AFTER_S:g} s after its result", "< 2 %"),
    }
    for k, (text, target) in enumerate(windows.values()):
        results.add(
            f"experiment node's CPU {text}, {label[main_kind]}{busy}", "% of a core",
            [100 * x[k] for x in shares[main_kind]],
            baseline=other and [100 * x[k] for x in shares[other]],
            baseline_label=other and label[other], target=target,
        )  # fmt: skip
    for e in shares:
        results.add(
            f"trials valid, {label[e]}", f"of {len(valids[e])}", sum(valids[e]),
        )  # fmt: skip
        results.add(
            f"messages of the rig's streams not recorded, {label[e]} ({len(valids[e])}"
            " trials)", "messages", lost[e], target="0",
        )  # fmt: skip
    results.write(args.json_out)


if __name__ == "__main__":
    use_free_domain(63)  # before any rclpy: LOCALHOST, a domain no other graph is on
    main()

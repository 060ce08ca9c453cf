"""The JR3 node in a process of its own, as on the real rig, at its configured rate.

On the rig PC the JR3 node has a process of its own (``launch/rig.launch.py``) and reads the
receiver card through the ``jr3pci`` driver's ioctls. Here the card is a synthetic one that
answers those ioctls (full scales, and filter readings that change with every read), so
the node runs as shipped: the ``pci`` driver, its fixed-rate loop on a thread of its own,
the CDR publication of ``/jr3/wrench``. Beside it, in the same run and alternating, the
baseline: a plain rclpy timer at the same rate on the nodes' executor doing the same work
(one read, one CDR message, one publication).

Per run: the publications a second over the measured window (after a warm-up) and their
fraction of the configured rate, the p99 of the period error and the longest gap between
two publications (the publish times are taken in the process itself, so nothing is lost to
a subscriber), and the process's CPU (all its threads) in % of a core.

Usage: python bench/bench_jr3_node.py [--rates 1000 500 250] [--seconds 10] [--rounds 2]
[--busy N] [--priorities 0 49/10] [--baseline DIR] [--json FILE] (``49/10``: the stream's thread on
SCHED_FIFO 49, the process's other threads on 10, the trial's setting beside a controller on
50; ``--baseline DIR``: the node of another checkout of the package, e.g. a ``git worktree``
of an earlier commit, run too, alternating; ``--quick``: seconds, one round of 1 s at 250 Hz,
the driver's read() timed once over 2,000 reads)
"""

from __future__ import annotations

import argparse
import json
import os
import struct
import subprocess
import sys
import time

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import numpy as np
from busy import busy_processes
from results import Results, add_option

#: Seconds of each run left out at its start (discovery, the loop's first periods).
WARM_S = 1.0
SIX_AXIS = struct.Struct("=6i")
FULL_SCALES = struct.Struct("=8i").pack(100, 100, 200, 50, 50, 40, 0, 0)  # N and dN m


class SyntheticCard:
    """Answers the ``jr3pci`` ioctls of sensor 0 like the card: full scales, and readings
    that move a little with every read (so every sample is a new one)."""

    def __init__(self) -> None:
        self.k = 0

    def ioctl(self, request: int, buffer: bytearray | None) -> None:
        nr = request & 0xFF
        if nr == 9:
            buffer[:] = FULL_SCALES
        elif 1 <= nr <= 7:
            self.k += 1
            wave = int(800 * np.sin(self.k * 0.01))
            buffer[:] = SIX_AXIS.pack(wave, -wave, 2000 + wave, 10, -10, 5)

    def close(self) -> None:
        pass


def _patch_card() -> None:
    """The ``pci`` JR3 kind reads the synthetic card (what the node opens in this process)."""
    from tendon_grasp_ros.hardware import factory
    from tendon_grasp_ros.hardware.jr3_pci import Jr3Pci

    def synthetic(config, logger, **kw):
        return Jr3Pci(config.jr3, logger, device=SyntheticCard(), **kw)

    factory.JR3S["pci"] = synthetic


class PublishTimes:
    """Wraps a publisher's ``publish`` to keep the monotonic time of each call."""

    def __init__(self, pub) -> None:
        self.times: list[float] = []
        self._publish = pub.publish
        pub.publish = self

    def __call__(self, data) -> None:
        self.times.append(time.monotonic())
        self._publish(data)


def _report(kind: str, rate: float, times: list[float], t0: float, cpu0: float, extra: dict):
    t_end, cpu_end = time.monotonic(), time.process_time()
    t = np.asarray([x for x in times if x >= t0])
    span = t_end - t0
    periods = np.diff(t)
    print(
        json.dumps(
            {
                "kind": kind,
                "rate": rate,
                "achieved_hz": (len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 else 0.0,
                "p99_error_ms": 1e3 * float(np.percentile(np.abs(periods - 1.0 / rate), 99))
                if len(periods)
                else float("nan"),
                "max_gap_ms": 1e3 * float(periods.max()) if len(periods) else float("inf"),
                "cpu_pct": 100.0 * (cpu_end - cpu0) / span,
                **extra,
            }
        ),
        flush=True,
    )


def child_node(rate: float, seconds: float, thread: int, process: int) -> None:
    """The shipped jr3_node (``pci`` driver, synthetic card) for ``seconds``."""
    from tendon_grasp_ros.nodes import ros_common as rc
    from tendon_grasp_ros.nodes.jr3_node import Jr3Node

    _patch_card()
    state: dict = {}

    def make() -> Jr3Node:
        node = Jr3Node()
        state["times"] = PublishTimes(node.pub).times
        state["t_end"] = time.monotonic() + WARM_S + seconds
        return node

    def until(node) -> bool:
        now = time.monotonic()
        if "t0" not in state and now >= state["t_end"] - seconds:
            state["t0"], state["cpu0"] = now, time.process_time()
        return now >= state["t_end"]

    def done(node) -> int:
        snap = node.runner.timing.snapshot()
        extra = {"realtime": node.runner.realtime, "missed_periods": snap.missed_periods}
        _report("node", rate, state["times"], state["t0"], state["cpu0"], extra)
        return 0

    args = ["--ros-args", "-p", f"publish_rate_hz:={rate}", "-p", f"thread_priority:={thread}"]
    args += ["-p", f"process_priority:={process}"]
    rc.spin_node(make, args, until=until, exit_status=done)


def child_timer(rate: float, seconds: float, thread: int, process: int) -> None:
    """The baseline: a plain rclpy timer doing the node's work, on the nodes' executor."""
    import logging

    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node

    from tendon_grasp_ros.common import realtime
    from tendon_grasp_ros.hardware.jr3_pci import Jr3Pci
    from tendon_grasp_ros.hardware.rig_config import Jr3Config
    from tendon_grasp_ros.nodes import ros_common as rc

    log = logging.getLogger("jr3_timer")
    rc.init_ros(None)
    realtime.raise_process_priority(process, "jr3_timer", log)
    realtime.raise_thread_priority(thread, "jr3_timer", log)
    node = Node("jr3_timer")
    jr3 = Jr3Pci(Jr3Config(), log, device=SyntheticCard())
    pub = node.create_publisher(WrenchStamped, "/jr3/wrench", rc.STREAM_QOS)
    times = PublishTimes(pub).times

    def tick() -> None:
        w = jr3.read()
        pub.publish(rc.wrench_stamped_cdr(w.force_n, w.torque_nm, w.stamp_s, "jr3_sensor"))

    node.create_timer(1.0 / rate, tick)
    executor = rc.make_executor()
    executor.add_node(node)
    t_start = time.monotonic()
    rc.spin(executor, lambda: time.monotonic() >= t_start + WARM_S)
    t0, cpu0 = time.monotonic(), time.process_time()
    rc.spin(executor, lambda: time.monotonic() >= t0 + seconds)
    _report("timer", rate, times, t0, cpu0, {"realtime": thread > 0})
    rc.release_executor(executor, [node])
    node.destroy_node()
    rclpy.try_shutdown()


def child_read(reads: int = 20_000, repeats: int = 5) -> None:
    """The driver's cost of one ``read()`` (CPU, µs): the least over ``repeats`` runs."""
    import logging

    from tendon_grasp_ros.hardware.jr3_pci import Jr3Pci
    from tendon_grasp_ros.hardware.rig_config import Jr3Config

    jr3 = Jr3Pci(Jr3Config(), logging.getLogger("jr3_read"), device=SyntheticCard())
    best = float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(reads):
            jr3.read()
        best = min(best, (time.process_time() - t0) / reads)
    print(json.dumps({"read_us": 1e6 * best}), flush=True)


def parse_priority(text: str) -> tuple[int, int]:
    thread, _, process = text.partition("/")
    return int(thread), int(process or 0)


def run_child(
    kind: str, rate: float, seconds: float, priority: str, baseline: str, quick: bool = False
) -> dict:
    child = {"base": "node", "base-read": "read"}.get(kind, kind)
    cmd = [sys.executable, __file__, "--child", child]
    cmd += ["--rates", str(rate), "--seconds", str(seconds), "--priorities", priority]
    cmd += ["--quick"] if quick else []
    env = dict(os.environ)
    if kind.startswith("base"):  # the baseline checkout's package first on the path
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [baseline, env.get("PYTHONPATH")]))
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds + 60, env=env)
    lines = [x for x in out.stdout.splitlines() if x.startswith("{")]
    if out.returncode != 0 or not lines:
        raise RuntimeError(f"{kind} run failed (status {out.returncode}): {out.stderr[-800:]}")
    return json.loads(lines[-1])


def main() -> None:
    results = Results(__file__)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_option(ap)
    ap.add_argument("--rates", type=float, nargs="+", default=[1000.0, 250.0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--busy", type=int, default=0, help="processes spinning a core each")
    ap.add_argument("--priorities", nargs="+", default=["0"])
    ap.add_argument("--baseline", help="another checkout whose node runs too (alternating)")
    ap.add_argument("--child", choices=["node", "timer", "read"], help=argparse.SUPPRESS)
    ap.add_argument("--quick", action="store_true", help="seconds: 1 round of 1 s at 250 Hz")
    if "--quick" in sys.argv[1:]:
        ap.set_defaults(rates=[250.0], seconds=1.0, rounds=1)
    args = ap.parse_args()
    if args.child == "read":
        child_read(*((2_000, 1) if args.quick else ()))
        return
    if args.child:
        thread, process = parse_priority(args.priorities[0])
        run = child_node if args.child == "node" else child_timer
        run(args.rates[0], args.seconds, thread, process)
        return
    from tendon_grasp_ros.common.ros_env import use_free_domain

    use_free_domain(71)  # before any rclpy: LOCALHOST, a domain no other graph is on
    reads: dict[str, list[float]] = {}
    for _ in range(1 if args.quick else 2):
        kinds = ["read", "base-read"] if args.baseline else ["read"]
        got = [run_child(kind, 0, 0, "0", args.baseline, args.quick)["read_us"] for kind in kinds]
        for kind, us in zip(kinds, got):
            reads.setdefault(kind, []).append(us)
        costs = [f"{us:.1f}" for us in got]
        print(
            "the driver's read() on the synthetic card: "
            + costs[0]
            + " µs of CPU"
            + (f" (the baseline's {costs[1]} µs)" if args.baseline else ""),
            flush=True,
        )
    results.add(
        "the pci driver's read() on the synthetic card, least of its runs", "µs of CPU",
        reads["read"], baseline=reads.get("base-read"), baseline_label="--baseline DIR",
    )  # fmt: skip
    rows: dict[tuple, list[dict]] = {}
    with busy_processes(args.busy):
        for k in range(args.rounds):
            for rate in args.rates:
                for prio in args.priorities:
                    kinds = ["node", "timer"] + (["base"] if args.baseline else [])
                    for kind in kinds if k % 2 == 0 else kinds[::-1]:
                        r = run_child(kind, rate, args.seconds, prio, args.baseline)
                        rows.setdefault((rate, prio, kind), []).append(r)
                        print(
                            f"round {k + 1} {rate:6.0f} Hz priority {prio:>5} {kind:>5}:"
                            f" {r['achieved_hz']:7.1f} Hz ({100 * r['achieved_hz'] / rate:5.1f} %)"
                            f" p99 period error {r['p99_error_ms']:6.3f} ms, longest gap"
                            f" {r['max_gap_ms']:6.2f} ms, CPU {r['cpu_pct']:5.1f} % of a core"
                            f" (real-time {r['realtime']})",
                            flush=True,
                        )
    print(f"beside {args.busy} busy processes, {args.rounds} rounds of {args.seconds:g} s:")
    for rate in args.rates:
        for prio in args.priorities:
            parts = []
            for kind in ("node", "timer", "base") if args.baseline else ("node", "timer"):
                rs = rows[rate, prio, kind]
                f = [100 * r["achieved_hz"] / rate for r in rs]
                e = [r["p99_error_ms"] for r in rs]
                c = [r["cpu_pct"] for r in rs]
                parts.append(
                    f"{kind} {min(f):5.1f}-{max(f):5.1f} %, p99 {min(e):.3f}-{max(e):.3f} ms,"
                    f" CPU {min(c):.1f}-{max(c):.1f} %"
                )
            print(f"  {rate:6.0f} Hz priority {prio:>5}: " + "; ".join(parts))
            how = f"{rate:g} Hz, priority {prio}, beside {args.busy} busy processes"
            node, timer = rows[rate, prio, "node"], rows[rate, prio, "timer"]
            for key, name, unit, target in (
                ("achieved", "publications a second", "% of the rate", ">= 99 %"),
                ("p99_error_ms", "p99 period error", "ms", None),
                ("max_gap_ms", "longest gap", "ms", None),
                ("cpu_pct", "the process's CPU", "% of a core", None),
            ):

                def pick(r, key=key, rate=rate):
                    return 100 * r["achieved_hz"] / rate if key == "achieved" else r[key]

                results.add(
                    f"JR3 node ({how}, {args.seconds:g} s): {name}", unit,
                    [pick(r) for r in node], baseline=[pick(r) for r in timer],
                    baseline_label="plain rclpy timer", target=target,
                )  # fmt: skip
    results.write(args.json_out)


if __name__ == "__main__":
    main()

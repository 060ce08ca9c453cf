"""The simulated campaign: wall time, real-time factor, recorder rate, lost messages.

Runs ``tendon-grasp campaign`` as a user would (default: the paper's 18 tests, full plans,
the default phase durations 0.5 / 1.0 / 0.5 s, the lockstep engine on one worker per core)
into a scratch directory, then prints the wall time, the simulated time and their ratio,
the messages recorded per second, and per test whether every planned step was recorded
(3 phase markers per step plus the final one, every hold found, 100 Hz streams complete).
Target: the whole campaign in under 10 minutes.

``--engine nodes`` measures the processes-over-DDS engine instead (use ``--designs`` to
limit it: at x2-x3 real time the whole campaign takes an hour).

``--quick``: seconds, two tests (the best 2N optimized and the naive 2N design in grasp 1)
of 12 steps, phases 0.2 / 0.5 / 0.2 s.

Usage: python bench/bench_campaign.py [--engine lockstep|nodes] [--designs ...]
[--grasps ...] [--steps N] [--jobs N] [--real-time-factor F] [--json FILE] [--quick]
"""

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from results import Results, add_option

from tendon_grasp_ros.common.ros_env import use_free_domain

PHASES = (0.5, 1.0, 0.5)
QUICK_DESIGNS = ["best_2n_optimized", "naive_2n"]
STREAMS = ("/tendons/setpoint", "/tendons/tension", "/tendons/motor_command", "/jr3/wrench")


def main() -> None:
    results = Results(__file__)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_option(parser)
    parser.add_argument("--engine", choices=("lockstep", "nodes"), default="lockstep")
    parser.add_argument("--designs", nargs="+", help="default: every campaign design")
    parser.add_argument("--grasps", nargs="+")
    parser.add_argument("--steps", type=int, default=0, help="0: full plans")
    parser.add_argument("--jobs", type=int, default=0, help="lockstep workers (0: cores)")
    parser.add_argument("--real-time-factor", type=float, default=4.0, help="nodes engine")
    parser.add_argument("--quick", action="store_true", help="seconds: two tests of 12 steps")
    if "--quick" in sys.argv[1:]:
        parser.set_defaults(designs=QUICK_DESIGNS, grasps=["grasp_1"], steps=12)
    args = parser.parse_args()
    global PHASES
    PHASES = (0.2, 0.5, 0.2) if args.quick else PHASES
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "campaign"
        cmd = [
            sys.executable, "-m", "tendon_grasp_ros.cli", "campaign", "--out", str(out),
            "--engine", args.engine, "--steps", str(args.steps), "--jobs", str(args.jobs),
            "--real-time-factor", str(args.real_time_factor), "--phases", *map(str, PHASES),
            "--json",
        ]  # fmt: skip
        if args.designs:
            cmd += ["--designs", *args.designs]
        if args.grasps:
            cmd += ["--grasps", *args.grasps]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode not in (0, 1):
            sys.exit(f"campaign failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
        data = json.loads((out / "campaign_summary.json").read_text())
    summary, rows = data["summary"], data["runs"]
    messages = 0
    complete = True
    for r in rows:
        counts = r["message_counts"]
        steps = r["steps_planned"]
        n = sum(counts.values())
        messages += n
        plan_s = steps * sum(PHASES)
        markers_ok = counts.get("/experiment/phase", 0) == 3 * steps + 1
        streams_ok = all(counts.get(t, 0) >= 100 * plan_s for t in STREAMS)
        holds_ok = r["holds_used"] == steps
        complete &= markers_ok and streams_ok and holds_ok
        print(
            f"{Path(r['run']).name:<30} {steps:4d} steps, {n:8d} messages; markers"
            f" {'ok' if markers_ok else 'LOST'}, 100 Hz streams {'ok' if streams_ok else 'SHORT'},"
            f" holds {r['holds_used']}/{steps}; quality {r['measured_quality']:.4f} /"
            f" {r['predicted_quality']:.4f}"
        )
    sim = summary["simulated_plan_s"]
    print(
        f"campaign ({args.engine}): {len(rows)} tests, {sim:.0f} s of plan simulated in"
        f" {wall:.0f} s wall (start-up and analysis included): x{sim / wall:.1f} real time;"
        f" target under 600 s"
    )
    print(
        f"recorded {messages} messages at {messages / wall:.0f} msg/s sustained, none lost:"
        f" {complete}; quality slope {summary.get('quality_slope', float('nan')):.3f},"
        f" volume^(1/d) slope {summary.get('volume_slope', float('nan')):.3f}; R²"
        f" {summary.get('quality_r2', float('nan')):.3f} /"
        f" {summary.get('volume_r2', float('nan')):.3f}"
    )
    what = f"{len(rows)} tests, {args.engine} engine"
    results.add(f"campaign wall time ({what}, start-up and analysis included)", "s", wall,
                target="< 600 s")  # fmt: skip
    results.add(f"campaign speed ({what})", "x real time", sim / wall)
    results.add(f"messages recorded ({what})", "messages", messages)
    results.add(f"recording rate ({what})", "msg/s", messages / wall)
    results.add(f"every bag complete ({what})", "1 = yes", 1.0 if complete else 0.0, target="1")
    results.add(
        f"tests valid ({what})", f"of {len(rows)}", sum(bool(r.get("valid")) for r in rows)
    )
    for key, name in (("quality_slope", "quality slope"), ("volume_slope", "volume^(1/d) slope")):
        results.add(f"{name} of measured on predicted ({what})", "", summary.get(key))
    for key, name in (("quality_r2", "quality"), ("volume_r2", "volume^(1/d)")):
        if summary.get(key) is not None:
            results.add(f"R² of the {name} fit ({what})", "", summary.get(key))
    gain = summary.get("best_2n_optimized_vs_naive_2n_grasp_1")
    if gain is not None:  # (the paper: +223 %)
        results.add(
            f"measured quality, best 2N optimized over naive 2N in grasp 1 ({what})",
            "%",
            100.0 * (gain - 1.0),
        )
    results.write(args.json_out)


if __name__ == "__main__":
    use_free_domain(61)  # before any rclpy: LOCALHOST, a domain no other graph is on
    main()

"""The JR3 stream and the 100 Hz tension stream during whole trials over DDS, per JR3 rate.

Runs the same short nodes-engine trial at real time (rig, theory and experiment processes)
once per JR3 ``publish_rate_hz`` and repeat, optionally beside ``--busy N`` processes that
spin a core each, and reads the trial's bag: the JR3 samples (``/jr3/wrench`` and
``/jr3/wrench_saturated``) and the tensions over the span the trial ran, by their stamps
(simulated time, which at real time stays within 50 ms of the wall clock or the trial is
invalid). Prints per run the achieved JR3 rate and its fraction of the configured one, the
tension rate and its longest gap (the controller's 50 ms stale-telemetry limit is what a
long gap would trip), and whether the trial was valid.

Usage: python bench/bench_jr3_rate.py [--rates 1000 500 250 100] [--repeats K] [--busy N]
[--priorities 0 50/10] [--json FILE] [--quick] (``50/10``: the rig's control loop on
SCHED_FIFO 50, the JR3 stream on 49, the rig process's other threads on 10; ``--quick``:
seconds a trial, one trial at 250 Hz with phases of 0.1 / 0.3 / 0.1 s)
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import numpy as np
from busy import busy_processes
from results import Results, add_option

from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.common.ros_env import use_free_domain
from tendon_grasp_ros.experiment.request import TrialRequest
from tendon_grasp_ros.trial_processes.trial import run_trial

WRENCH_TOPICS = ("/jr3/wrench", "/jr3/wrench_saturated")
TENSION_TOPIC = "/tendons/tension"
#: The first and last second of the streams are left out (start-up and the bag's close).
EDGE_S = 1.0
#: The trials' phases (s).
TRIAL = {"ramp_up_s": 0.3, "hold_s": 0.6, "ramp_down_s": 0.3, "settle_s": 0.3}
#: ``--quick``: shorter phases, a short rest at the pretension.
QUICK_TRIAL = {"ramp_up_s": 0.1, "hold_s": 0.3, "ramp_down_s": 0.1, "settle_s": 0.1,
               "pretension_settle_s": 0.2}  # fmt: skip


def stamps_s(bag, topics) -> np.ndarray:
    out = []
    for topic in topics:
        for _, msg in bag.decode(topic):
            out.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
    return np.sort(np.asarray(out, dtype=float))


def rate_over(t: np.ndarray, lo: float, hi: float) -> tuple[float, float]:
    """Samples per second within [lo, hi] and the longest gap there (s)."""
    sel = t[(t >= lo) & (t <= hi)]
    if len(sel) < 2:
        return 0.0, float("inf")
    return (len(sel) - 1) / (sel[-1] - sel[0]), float(np.max(np.diff(sel)))


def parse_priority(text: str) -> tuple[int, int]:
    """``"0"``: normal scheduling; ``"50/10"``: the rig's loop on 50, its other threads on 10."""
    thread, _, process = text.partition("/")
    return int(thread), int(process or 0)


def one_trial(out: Path, tag: str, rate_hz: float, steps: int, priority: str = "0") -> dict:
    thread, process = parse_priority(priority)
    req = TrialRequest(
        max_steps=steps, real_time_factor=1.0, output_dir=str(out), bag_name=tag,
        **TRIAL, timeout_s=300.0, jr3_rate_hz=rate_hz, thread_priority=thread,
        process_priority=process,
    )  # fmt: skip
    result = run_trial(req)
    bag = read_bag(result["bag"], [*WRENCH_TOPICS, TENSION_TOPIC])
    tension = stamps_s(bag, [TENSION_TOPIC])
    wrench = stamps_s(bag, WRENCH_TOPICS)
    lo, hi = tension[0] + EDGE_S, tension[-1] - EDGE_S
    w_rate, _ = rate_over(wrench, lo, hi)
    t_rate, t_gap = rate_over(tension, lo, hi)
    return {
        "jr3_hz": w_rate,
        "fraction": w_rate / rate_hz,
        "tension_hz": t_rate,
        "tension_gap_ms": 1e3 * t_gap,
        "valid": bool(result.get("valid")),
        "reasons": result.get("reasons", []),
    }


def main() -> None:
    results = Results(__file__)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_option(ap)
    ap.add_argument("--rates", type=float, nargs="+", default=[1000.0, 500.0, 250.0, 100.0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--steps", type=int, default=12)
    ap.add_argument("--busy", type=int, default=0, help="processes spinning a core each")
    ap.add_argument(
        "--priorities",
        nargs="+",
        default=["0"],
        help="the rig's scheduling, one trial each: 0 normal, 50/10 the control loop on"
        " SCHED_FIFO 50 and the rig process's other threads on 10",
    )
    ap.add_argument("--quick", action="store_true", help="seconds: one short trial at 250 Hz")
    if "--quick" in sys.argv[1:]:
        ap.set_defaults(rates=[250.0], repeats=1)
    args = ap.parse_args()
    if args.quick:
        TRIAL.update(QUICK_TRIAL)
    rows: dict[tuple[float, str], list[dict]] = {
        (r, p): [] for r in args.rates for p in args.priorities
    }
    with busy_processes(args.busy):
        with tempfile.TemporaryDirectory() as tmp:
            for k in range(args.repeats):
                for rate, prio in rows:
                    tag = f"jr3_{rate:.0f}_{prio.replace('/', '_')}_{k}"
                    r = one_trial(Path(tmp), tag, rate, args.steps, prio)
                    rows[rate, prio].append(r)
                    print(
                        f"JR3 at {rate:6.0f} Hz, priority {prio:>5}: achieved"
                        f" {r['jr3_hz']:7.1f} Hz ({100 * r['fraction']:5.1f} %); tension"
                        f" {r['tension_hz']:6.1f} Hz, longest gap {r['tension_gap_ms']:5.1f} ms;"
                        f" valid {r['valid']}"
                        + ("" if r["valid"] else f" ({'; '.join(map(str, r['reasons']))})"),
                        flush=True,
                    )
    print(f"beside {args.busy} busy processes:")
    for (rate, prio), rs in rows.items():
        f = [100 * r["fraction"] for r in rs]
        g = [r["tension_gap_ms"] for r in rs]
        print(
            f"  {rate:6.0f} Hz, priority {prio:>5}: {min(f):5.1f}-{max(f):5.1f} % of the rate;"
            f" tension gap up to {max(g):.1f} ms; {sum(r['valid'] for r in rs)}/{len(rs)} valid"
        )
        how = f"JR3 at {rate:g} Hz, priority {prio}, beside {args.busy} busy processes"
        results.add(
            f"JR3 stream achieved in {args.steps}-step trials ({how})", "% of the rate", f,
            target=">= 99 %",
        )  # fmt: skip
        results.add(f"longest gap of the 100 Hz tensions ({how})", "ms", g, target="< 50 ms")
        results.add(f"trials valid ({how})", f"of {len(rs)}", sum(r["valid"] for r in rs))
    results.write(args.json_out)


if __name__ == "__main__":
    use_free_domain(65)  # before any rclpy: LOCALHOST, a domain no other graph is on
    main()

"""How old the telemetry the tension loop sees gets on a busy machine, with the simulated
rig's physics waiting for a host driver behind on its frames and without (prints figures;
not a test).

Each run starts a ``sim_rig`` process (real time, the controller disabled: it ticks at
100 Hz all the same) for ``--seconds`` of wall time, beside ``--busy`` busy processes, and
records inside it, at every tick of the loop, the age of the oldest telemetry sample on the
simulated clock (what the 50 ms stale-telemetry watchdog compares), and after every physics
step the frames waiting for the host's driver. The run "without" replaces
``SimRig.host_behind`` by one that never waits: the rig as it was before the wait. Runs
alternate, their order swapped each round; medians over the rounds with the spread.

``--quick``: seconds, one round of 8 s beside one busy process.

Usage: python bench/bench_host_backlog.py [--rounds 3] [--seconds 20] [--busy 2] [--json FILE]
[--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import time

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

from busy import busy_processes
from results import Results, add_option

from tendon_grasp_ros.common.ros_env import use_free_domain

STALE_S = 0.05

#: Run in the sim_rig process: records the loop's oldest-telemetry age at each tick and the
#: host's backlog after each physics step, prints them as JSON at exit.
PROBE = """
import atexit, json, sys
import numpy as np
from tendon_grasp_ros.control import tension_loop
from tendon_grasp_ros.hardware.sim import rig as rigmod
from tendon_grasp_ros.nodes import sim_rig

ages, backlog, rigs = [], [], []
if sys.argv[1] == "without":
    rigmod.SimRig.host_behind = lambda self: False
step_once = rigmod.SimRig._step_once
def step(self):
    step_once(self)
    if not rigs:
        rigs.append(self)
    backlog.append(max(
        (q.qsize() for q in list(self.bus.channel) if q is not self.bus.queue), default=0))
rigmod.SimRig._step_once = step
tick = tension_loop.TensionLoop.tick
def ticked(self, now_s, dt_s):
    a = self.array.ages_s()
    if np.all(np.isfinite(a)):
        ages.append(float(a.max()))
    return tick(self, now_s, dt_s)
tension_loop.TensionLoop.tick = ticked
def report():
    out = {"ages": ages, "backlog_max": max(backlog, default=0),
           "backlog_p99": float(np.percentile(backlog, 99)) if backlog else 0.0,
           "host_wait_s": rigs[0].host_wait_s if rigs else 0.0,
           "channels": len(rigs[0].channels) if rigs else 0}
    print("BACKLOG " + json.dumps(out), file=sys.stderr, flush=True)
atexit.register(report)
sim_rig.main(["--real-time-factor", "1.0"])
"""


def run(mode: str, seconds: float, busy: int) -> dict:
    with busy_processes(busy):
        proc = subprocess.Popen(
            [sys.executable, "-c", PROBE, mode],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        time.sleep(seconds)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    line = next((x for x in err.splitlines() if x.startswith("BACKLOG ")), None)
    if line is None:
        raise RuntimeError(f"the sim_rig probe printed no figures:\n{err[-2000:]}")
    d = json.loads(line[len("BACKLOG ") :])
    ages = sorted(d["ages"][200:])  # the first 2 s: the rig and its nodes starting
    n = len(ages)
    return {
        "ticks": n,
        "age_p50_ms": 1e3 * ages[n // 2],
        "age_p99_ms": 1e3 * ages[int(0.99 * (n - 1))],
        "age_max_ms": 1e3 * ages[-1],
        "stale": sum(a > STALE_S for a in ages),
        "backlog_max": d["backlog_max"],
        "backlog_p99": d["backlog_p99"],
        "host_wait_s": d["host_wait_s"],
    }


def spread(values: list[float], fmt: str = "{:.1f}") -> str:
    return f"{fmt.format(statistics.median(values))} ({fmt.format(min(values))}-" + (
        f"{fmt.format(max(values))})"
    )


def main() -> None:
    out = Results(__file__)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_option(ap)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--busy", type=int, default=2, help="busy processes beside each run")
    ap.add_argument("--quick", action="store_true", help="seconds: 1 round of 8 s, 1 busy")
    if "--quick" in sys.argv[1:]:
        ap.set_defaults(rounds=1, seconds=8.0, busy=1)
    args = ap.parse_args()
    domain = use_free_domain(160)
    print(f"ROS domain {domain}; {args.rounds} rounds of {args.seconds:g} s, {args.busy} busy")
    results: dict[str, list[dict]] = {"with": [], "without": []}
    for k in range(args.rounds):
        order = ("with", "without") if k % 2 == 0 else ("without", "with")
        for mode in order:
            r = run(mode, args.seconds, args.busy)
            results[mode].append(r)
            print(f"round {k + 1} {mode:7s} " + json.dumps({a: round(b, 3) for a, b in r.items()}))
    print()
    print("median (min-max) over the rounds, the loop's oldest telemetry at each tick:")
    for mode, rs in results.items():
        print(
            f"  {mode:7s} wait: p50 {spread([r['age_p50_ms'] for r in rs])} ms,"
            f" p99 {spread([r['age_p99_ms'] for r in rs])} ms,"
            f" max {spread([r['age_max_ms'] for r in rs])} ms,"
            f" ticks over {STALE_S * 1e3:.0f} ms {[r['stale'] for r in rs]} of"
            f" {[r['ticks'] for r in rs]}; host backlog max {[r['backlog_max'] for r in rs]}"
            f" frames; physics held {spread([r['host_wait_s'] for r in rs], '{:.3f}')} s"
        )
    w, wo = results["with"], results["without"]
    span = f"{args.seconds:g} s at real time beside {args.busy} busy processes"
    for key, name, unit, target in (
        ("backlog_max", "frames waiting for the host's driver, most", "frames", None),
        ("age_p99_ms", "the loop's oldest telemetry at a tick, p99", "ms", None),
        ("age_max_ms", "the loop's oldest telemetry at a tick, max", "ms", "< 50 ms"),
        ("stale", "ticks with telemetry older than 50 ms", "ticks", "0"),
    ):
        out.add(
            f"{name} ({span})", unit, [r[key] for r in w], baseline=[r[key] for r in wo],
            baseline_label="physics not waiting for the host", target=target,
        )  # fmt: skip
    out.add(
        f"physics held for the host ({span})", "s", [r["host_wait_s"] for r in w],
    )  # fmt: skip
    out.write(args.json_out)


if __name__ == "__main__":
    main()

"""The simulated clock against the wall clock during real-time trials over DDS.

Runs the same short nodes-engine trial (the rig, theory and experiment nodes as processes,
real-time factor 1) quiet and beside ``--busy`` busy processes, alternating, and reads the
simulated rig's ``/sim_rig/state`` from each bag: how far its clock was behind the wall
clock during the plan at most (it catches up on hiccups at twice the factor), the time it
gave up (more than 0.5 s behind), and whether the trial stayed valid. A trial during which
time was given up must be invalid: the benchmark says so when one is not.

``--quick``: seconds a trial, one quiet and one loaded (one busy process) trial of 12 steps,
phases 0.1 / 0.3 / 0.1 s.

Usage: python bench/bench_sim_clock.py [--repeats K] [--steps N] [--busy B] [--json FILE]
[--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

from busy import busy_processes
from results import Results, add_option

from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.common.ros_env import use_free_domain
from tendon_grasp_ros.experiment.request import TrialRequest
from tendon_grasp_ros.trial_processes.trial import run_trial

#: The trials' phases (s).
TRIAL = {"ramp_up_s": 0.3, "hold_s": 0.6, "ramp_down_s": 0.3, "settle_s": 0.3}
#: ``--quick``: shorter phases, a short rest at the pretension.
QUICK_TRIAL = {"ramp_up_s": 0.1, "hold_s": 0.3, "ramp_down_s": 0.1, "settle_s": 0.1,
               "pretension_settle_s": 0.2}  # fmt: skip


def trial_lag(out: Path, tag: str, steps: int) -> dict:
    req = TrialRequest(
        max_steps=steps, real_time_factor=1.0, output_dir=str(out), bag_name=tag,
        **TRIAL, timeout_s=300.0,
    )  # fmt: skip
    result = run_trial(req)
    bag = read_bag(result["bag"], topics=["/sim_rig/state", "/experiment/phase"])
    marks = [t for t, _ in bag.decode("/experiment/phase")]
    states = [(t, json.loads(m.data)) for t, m in bag.decode("/sim_rig/state")]
    # over the plan (first phase marker to the last): the lag the trial ran through
    during = [s for t, s in states if marks and marks[0] <= t <= marks[-1]]
    if len(during) < 2:  # a trial aborted at once (the machine too slow): its states from then
        during = [s for t, s in states if not marks or t >= marks[0]] or [s for _, s in states]
    if not during:
        raise RuntimeError(f"{tag}: no /sim_rig/state in the bag")
    return {
        "valid": bool(result.get("valid")),
        "reasons": result.get("reasons", []),
        "max_behind_s": max(s["behind_s"] for s in during),
        "given_up_s": during[-1]["given_up_s"] - during[0]["given_up_s"],
        "setup_given_up_s": during[0]["given_up_s"],
    }


def main() -> None:
    results = Results(__file__)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_option(ap)
    ap.add_argument("--repeats", type=int, default=2)
    # (the demo's quick subset: fewer pairs may not span the grasp wrench set, and the
    # trial planner refuses a plan it cannot compare with its prediction)
    ap.add_argument("--steps", type=int, default=24)
    ap.add_argument("--busy", type=int, default=2, help="busy processes beside the loaded runs")
    ap.add_argument("--quick", action="store_true", help="seconds: 2 trials of 12 short steps")
    if "--quick" in sys.argv[1:]:
        ap.set_defaults(repeats=1, steps=12, busy=1)
    args = ap.parse_args()
    if args.quick:
        TRIAL.update(QUICK_TRIAL)
    runs: dict[str, list[dict]] = {"quiet": [], "loaded": []}
    silent = 0
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats):
            for case in runs:
                with busy_processes(args.busy if case == "loaded" else 0):
                    r = trial_lag(Path(tmp), f"clock_{case}_{k}", args.steps)
                runs[case].append(r)
                if r["given_up_s"] > 0 and r["valid"]:
                    silent += 1
                print(
                    f"{case:6} {k}: clock at most {1e3 * r['max_behind_s']:6.1f} ms behind"
                    f" during the plan, {1e3 * r['given_up_s']:.1f} ms given up"
                    f" ({1e3 * r['setup_given_up_s']:.1f} ms before it), valid {r['valid']}"
                    + (f" ({'; '.join(r['reasons'])[:160]})" if r["reasons"] else ""),
                    flush=True,
                )
    for case, rs in runs.items():
        lags = [1e3 * r["max_behind_s"] for r in rs]
        print(
            f"{case:6}: most behind median {statistics.median(lags):.1f} ms (min"
            f" {min(lags):.1f}, max {max(lags):.1f}), given up in"
            f" {sum(r['given_up_s'] > 0 for r in rs)}, {sum(r['valid'] for r in rs)}/{len(rs)}"
            " valid"
        )
        beside = "quiet" if case == "quiet" else f"beside {args.busy} busy processes"
        results.add(
            f"simulated clock behind the wall clock at most, {args.steps}-step real-time"
            f" trial, {beside}", "ms", lags,
            target="within 50 ms, or said and the trial invalid",
        )  # fmt: skip
        results.add(
            f"time given up during the plan, {beside}", "ms",
            [1e3 * r["given_up_s"] for r in rs],
        )  # fmt: skip
        results.add(f"trials valid, {beside}", f"of {len(rs)}", sum(r["valid"] for r in rs))
    print(f"time given up during the plan yet valid: {silent} (must be 0)")
    results.add("trials that gave time up yet were valid", "trials", silent, target="0")
    results.write(args.json_out)


if __name__ == "__main__":
    use_free_domain(64)  # before any rclpy: LOCALHOST, a domain no other graph is on
    main()

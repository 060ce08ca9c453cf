"""How fast the nodes engine runs: one trial over DDS per asked real-time factor.

Runs the same 24-step trial (rig, theory and experiment processes) at each
``--factors`` and prints the wall time of its plan, the factor the simulated rig achieved
(the median ``achieved_factor`` of its ``/sim_rig/state`` in the bag) and whether the trial
was valid. Faster than real time the asked factor is an upper bound: the rig runs as fast
as the machine lets it and says what it achieved.

Usage: python bench/bench_nodes_rtf.py [--factors 2 4 8] [--steps 24]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.common.ros_env import use_free_domain
from tendon_grasp_ros.experiment.request import TrialRequest
from tendon_grasp_ros.launch.trial import run_trial

STATE_TOPIC = "/sim_rig/state"


def one_trial(out: Path, factor: float, steps: int) -> dict:
    started: list[float] = []

    def progress(info: dict) -> None:
        if info.get("step", -1) >= 0 and not started:
            started.append(time.monotonic())

    req = TrialRequest(
        max_steps=steps, real_time_factor=factor, output_dir=str(out),
        bag_name=f"rtf_{factor:g}", timeout_s=900.0,
    )  # fmt: skip
    result = run_trial(req, progress)
    end = time.monotonic()
    bag = read_bag(result["bag"], [STATE_TOPIC])
    achieved = [
        s["achieved_factor"]
        for s in (json.loads(m.data) for _, m in bag.decode(STATE_TOPIC))
        if s.get("achieved_factor")
    ]
    return {
        "plan_s": end - started[0] if started else float("nan"),
        "achieved": statistics.median(achieved) if achieved else float("nan"),
        "valid": bool(result.get("valid")),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--factors", type=float, nargs="+", default=[2.0, 4.0, 8.0])
    ap.add_argument("--steps", type=int, default=24)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for factor in args.factors:
            r = one_trial(Path(tmp), factor, args.steps)
            print(
                f"asked x{factor:g}: achieved x{r['achieved']:.2f}, plan {r['plan_s']:.1f} s of"
                f" wall time; valid {r['valid']}",
                flush=True,
            )


if __name__ == "__main__":
    use_free_domain(66)  # before any rclpy: LOCALHOST, a domain no other graph is on
    main()

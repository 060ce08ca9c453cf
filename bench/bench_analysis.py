"""Offline analysis throughput, and the time to analyse a whole simulated campaign.

Writes synthetic trial bags shaped like the campaign's (every stream of a real trial at
100 Hz: set-points, tensions, motor commands, controller state, JR3 wrenches, phase
markers), analyses them, and prints messages per second and the time the 18-test campaign
(4374 vertex pairs at the campaign's 2 s per step) would take at that rate. Target: the
whole campaign analysed in under 30 s. With ``--bags DIR`` it also analyses the bags of a
real campaign run.

Usage: python bench/bench_analysis.py [--steps 81 441] [--bags runs/campaign] [--json FILE]
[--quick]
(``--quick``: one bag of 6 steps, and it analysed again as the recorded bags)
"""

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from results import Results, add_option

from tendon_grasp_ros.analysis.hold_validation import HoldRules
from tendon_grasp_ros.analysis.run_analysis import analyze_run
from tendon_grasp_ros.bag.cdr import encode_joint_state
from tendon_grasp_ros.bag.recorder import BagRecorder
from tendon_grasp_ros.bag.run_info import (
    PLAN_RECORD,
    PREDICTION_RECORD,
    RULES_RECORD,
    phase_marker,
)
from tendon_grasp_ros.design.study import load_study
from tendon_grasp_ros.experiment.plan import plan_from_study
from tendon_grasp_ros.experiment.synthetic import predicted_pairs, string_msg, wrench_msg

CAMPAIGN_STEPS = 4374
STEP_S = 2.0
RATE_HZ = 100


def write_bag(path: Path, steps: int) -> int:
    """A trial bag of ``steps`` steps (the 81 vertex pairs of grasp 1, over again past 81),
    its records and streams as a trial writes them; the number of messages."""
    pred, pairs, wrenches = predicted_pairs("grasp_1")
    plan = plan_from_study(load_study(), "grasp_1", ramp_up_s=0.5, hold_s=1.0, ramp_down_s=0.5)
    plan = replace(plan, steps=[plan.steps[k % len(plan.steps)] for k in range(steps)])
    rec = BagRecorder(path)
    rec.add_metadata(PREDICTION_RECORD, pred.to_record())
    rec.add_metadata(PLAN_RECORD, {"json": plan.to_json()})
    rec.add_metadata(RULES_RECORD, {"json": json.dumps(HoldRules().as_dict())})
    for topic, kind in (
        ("/tendons/setpoint", "sensor_msgs/msg/JointState"),
        ("/tendons/tension", "sensor_msgs/msg/JointState"),
        ("/tendons/motor_command", "sensor_msgs/msg/JointState"),
        ("/tendons/controller_state", "sensor_msgs/msg/JointState"),
        ("/jr3/wrench", "geometry_msgs/msg/WrenchStamped"),
        ("/jr3/wrench_saturated", "geometry_msgs/msg/WrenchStamped"),
        ("/experiment/phase", "std_msgs/msg/String"),
    ):
        rec.add_topic(topic, kind, "reliable")
    names, base = plan.tendon_names, np.full(len(plan.tendon_names), plan.pretension_n)
    t, dt = 10**9, 10**9 // RATE_HZ
    for k in range(steps):
        w, target = wrenches[k % len(wrenches)], np.asarray(plan.steps[k].tensions_n)
        for phase, dur in (("ramp_up", 0.5), ("hold", 1.0), ("ramp_down", 0.5)):
            marker = phase_marker(k, phase, pairs[k % len(pairs)], t_s=t * 1e-9)
            rec.write("/experiment/phase", string_msg(marker), t)
            n = int(dur * RATE_HZ)
            for s in range(n):
                level = {"ramp_up": (s + 1) / n, "hold": 1.0}.get(phase, 1.0 - (s + 1) / n)
                sec, nsec = divmod(t, 10**9)
                js = encode_joint_state(
                    sec, nsec, "", names, effort=base + level * (target - base)
                )
                for topic in (
                    "/tendons/setpoint",
                    "/tendons/tension",
                    "/tendons/motor_command",
                    "/tendons/controller_state",
                ):
                    rec.write(topic, js, t)
                rec.write("/jr3/wrench", wrench_msg(t, level * w), t)
                t += dt
    rec.write("/experiment/phase", string_msg(phase_marker(steps, "done", t_s=t * 1e-9)), t)
    n = rec.message_count
    rec.close()
    return n


def main() -> None:
    results = Results(__file__)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_option(parser)
    parser.add_argument("--steps", type=int, nargs="+", default=[81, 441])
    parser.add_argument("--bags", help="directory of a real campaign's bags")
    parser.add_argument(
        "--quick", action="store_true", help="seconds: 6 steps; --bags: the bag written"
    )
    if "--quick" in sys.argv[1:]:
        parser.set_defaults(steps=[6])
    args = parser.parse_args()
    total_msgs, total_s, total_steps = 0, 0.0, 0
    with tempfile.TemporaryDirectory() as tmp:
        bags_dir = args.bags or (tmp if args.quick else None)
        for steps in args.steps:
            path = Path(tmp) / f"bag_{steps}"
            n = write_bag(path, steps)
            t0 = time.perf_counter()
            run = analyze_run(path)
            dt = time.perf_counter() - t0
            total_msgs, total_s, total_steps = total_msgs + n, total_s + dt, total_steps + steps
            print(
                f"{steps:4d} steps, {n:8d} messages: analysed in {dt:6.2f} s"
                f" ({n / dt:,.0f} msg/s), {len(run.holds.windows)} holds"
            )
        rate = total_msgs / total_s
        per_step = total_msgs / total_steps
        campaign_msgs = CAMPAIGN_STEPS * per_step
        print(
            f"throughput {rate:,.0f} msg/s; the 18-test campaign ({CAMPAIGN_STEPS} steps,"
            f" {campaign_msgs:,.0f} messages) would take {campaign_msgs / rate:.1f} s"
            " (target < 30 s)"
        )
        steps = " and ".join(map(str, args.steps))
        results.add(f"offline analysis of synthetic trial bags ({steps} steps)", "msg/s", rate)
        results.add(
            f"the 18-test campaign's analysis ({CAMPAIGN_STEPS} steps) at that rate",
            "s",
            campaign_msgs / rate,
            target="< 30 s",
        )
        if bags_dir:
            bags = sorted(p for p in Path(bags_dir).iterdir() if (p / "metadata.yaml").exists())
            t0 = time.perf_counter()
            runs = [analyze_run(b) for b in bags]
            print(
                f"{len(runs)} recorded bags in {args.bags or 'the scratch directory'} analysed"
                f" in {time.perf_counter() - t0:.1f} s"
            )
            if args.bags:
                results.add(
                    f"analysis of the {len(runs)} recorded bags given", "s",
                    time.perf_counter() - t0,
                )  # fmt: skip
    results.write(args.json_out)


if __name__ == "__main__":
    main()

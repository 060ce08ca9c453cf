"""Offline analysis throughput, and the time to analyse a whole simulated campaign.

Writes synthetic trial bags shaped like the campaign's (every stream of a real trial at
100 Hz: set-points, tensions, motor commands, controller state, JR3 wrenches, phase
markers), analyses them, and prints messages per second and the time the 18-test campaign
(4374 vertex pairs at the campaign's 2 s per step) would take at that rate. Target: the
whole campaign analysed in under 30 s. With ``--bags DIR`` it also analyses the bags of a
real campaign run.

Usage: python bench/bench_analysis.py [--steps 81 441] [--bags runs/campaign]
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from tendon_grasp_ros.analysis.run_analysis import analyze_run
from tendon_grasp_ros.bag.recorder import BagRecorder
from tendon_grasp_ros.bag.run_info import PREDICTION_RECORD, phase_marker
from tendon_grasp_ros.experiment.synthetic import TS, T, predicted_pairs, string_msg, wrench_msg

CAMPAIGN_STEPS = 4374
STEP_S = 2.0
RATE_HZ = 100


def joint_state(t_ns: int, values: np.ndarray) -> bytes:
    H, Tm = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    msg = T["sensor_msgs/msg/JointState"](
        header=H(stamp=Tm(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id=""),
        name=[f"f{k // 6 + 1}_t{k % 6 + 1}" for k in range(12)],
        position=np.zeros(0),
        velocity=np.zeros(0),
        effort=values,
    )
    return bytes(TS.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def write_bag(path: Path, steps: int) -> int:
    pred, pairs, wrenches = predicted_pairs("grasp_1")
    rec = BagRecorder(path)
    rec.add_metadata(PREDICTION_RECORD, pred.to_record())
    for topic, kind in (
        ("/tendons/setpoint", "sensor_msgs/msg/JointState"),
        ("/tendons/tension", "sensor_msgs/msg/JointState"),
        ("/tendons/motor_command", "sensor_msgs/msg/JointState"),
        ("/tendons/controller_state", "sensor_msgs/msg/JointState"),
        ("/jr3/wrench", "geometry_msgs/msg/WrenchStamped"),
        ("/experiment/phase", "std_msgs/msg/String"),
    ):
        rec.add_topic(topic, kind, "reliable")
    js = joint_state(0, np.full(12, 1.0))  # same payload size as a live one
    t, dt = 10**9, 10**9 // RATE_HZ
    for k in range(steps):
        w = wrenches[k % len(wrenches)]
        for phase, dur in (("ramp_up", 0.5), ("hold", 1.0), ("ramp_down", 0.5)):
            rec.write("/experiment/phase", string_msg(phase_marker(k, phase, pairs[k % 81])), t)
            for _ in range(int(dur * RATE_HZ)):
                for topic in (
                    "/tendons/setpoint",
                    "/tendons/tension",
                    "/tendons/motor_command",
                    "/tendons/controller_state",
                ):
                    rec.write(topic, js, t)
                rec.write("/jr3/wrench", wrench_msg(t, w), t)
                t += dt
    n = rec.message_count
    rec.close()
    return n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, nargs="+", default=[81, 441])
    parser.add_argument("--bags", help="directory of a real campaign's bags")
    args = parser.parse_args()
    total_msgs, total_s, total_steps = 0, 0.0, 0
    with tempfile.TemporaryDirectory() as tmp:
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
    if args.bags:
        bags = sorted(p for p in Path(args.bags).iterdir() if (p / "metadata.yaml").exists())
        t0 = time.perf_counter()
        runs = [analyze_run(b) for b in bags]
        print(
            f"{len(runs)} recorded bags in {args.bags} analysed in"
            f" {time.perf_counter() - t0:.1f} s"
        )


if __name__ == "__main__":
    main()

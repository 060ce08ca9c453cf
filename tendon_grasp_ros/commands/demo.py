"""`tendon-grasp demo`: a whole grasp trial on the simulated rig, in one command."""

from __future__ import annotations

import argparse
import sys

from tendon_grasp_ros.experiment.request import ENGINES, QUICK_STEPS, TrialFailed, TrialRequest
from tendon_grasp_ros.trial_processes.trial import run_trial, unclean_exits

#: Every default is the trial request's (:class:`TrialRequest`): one default per setting.
R = TrialRequest


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo",
        help="run a grasp trial of the default design on the simulated rig",
        description="Starts the simulated rig, the theory node and the experiment node as "
        "separate ROS 2 processes on this host, drives the rig through the predicted grasp "
        f"wrench set (a quick subset of {QUICK_STEPS} vertex pairs, or every pair with "
        "--full), records everything to a bag under runs/ and prints predicted vs measured "
        "grasp quality. --engine lockstep runs the same trial in one process instead, "
        "stepping rig, nodes and recorder in turn as fast as the machine computes.",
    )
    p.add_argument("--full", action="store_true", help="every vertex pair, not a subset")
    p.add_argument("--steps", type=int, default=QUICK_STEPS, help="steps of the quick subset")
    p.add_argument("--grasp", default=R.grasp)
    p.add_argument("--design", default=R.design, help="design name (default: the study's)")
    p.add_argument("--study", default=R.study, help="study YAML (default: the package's)")
    p.add_argument("--out", default=R.output_dir, help="directory of the bags")
    p.add_argument(
        "--real-time-factor",
        type=float,
        default=R.real_time_factor,
        help="simulated seconds per wall second (default %(default)s: the rig's own pace;"
        " faster, a busy machine starves the simulated rig and the trial is aborted)",
    )
    add_clock_lag_argument(p)
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default=R.engine,
        help="nodes (default): separate processes over DDS; lockstep: one process",
    )
    p.add_argument(
        "--thread-priority",
        type=int,
        default=R.thread_priority,
        help="nodes engine: SCHED_FIFO priority of the rig's control loop, 1-99 (the JR3"
        " stream one below); default 0, normal scheduling. Where the system allows it",
    )
    p.add_argument(
        "--process-priority",
        type=int,
        default=R.process_priority,
        help="nodes engine: SCHED_FIFO priority of the rig process's other threads, below"
        " --thread-priority (e.g. 50 and 10: on a loaded machine)",
    )
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)


def add_clock_lag_argument(p: argparse.ArgumentParser) -> None:
    """``--clock-lag-limit-s`` (a trial's ``clock_lag_limit_s``) of the commands that run
    trials."""
    p.add_argument(
        "--clock-lag-limit-s",
        type=float,
        default=R.clock_lag_limit_s,
        help="nodes engine at a real-time factor <= 1: the lag (wall s) of the simulated"
        " rig's clock behind the wall clock, for over 1 s, that invalidates a trial (default"
        " %(default)s; at most 0.5, beyond which the rig gives the time up: invalid anyway)",
    )


def trial_request(args: argparse.Namespace) -> TrialRequest:
    """The trial of ``tendon-grasp demo``'s arguments (``launch/sim_trial.launch.py`` asks
    for the same one by its launch arguments)."""
    return TrialRequest(
        grasp=args.grasp,
        design=args.design,
        study=args.study,
        max_steps=0 if args.full else args.steps,
        real_time_factor=args.real_time_factor,
        clock_lag_limit_s=args.clock_lag_limit_s,
        output_dir=args.out,
        engine=args.engine,
        thread_priority=args.thread_priority,
        process_priority=args.process_priority,
    )


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    req = trial_request(args)
    bar = tqdm(
        total=100,
        unit="%",
        desc="trial",
        disable=args.no_progress,
        file=sys.stderr,
        bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed}<{remaining} {postfix}",
    )

    def progress(info: dict) -> None:
        if info.get("event") == "abort":
            reasons = "; ".join(info["reasons"])
            bar.write(f"tendon-grasp demo: trial ABORTED: {reasons}", file=sys.stderr)
            return
        bar.n = round(100 * info["progress"], 1)
        bar.set_postfix_str(f"step {info['step'] + 1}/{info['steps']} {info['phase']}")

    try:
        result = run_trial(req, progress)
    except TrialFailed as err:
        bar.close()
        print(f"tendon-grasp demo: the trial failed: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        bar.close()
        print(
            "tendon-grasp demo: interrupted; every process stopped, the bag is closed",
            file=sys.stderr,
        )
        return 130
    bar.n = 100
    bar.close()
    print_result(result)
    return 0 if result.get("valid") else 1


def print_result(r: dict) -> None:
    def fmt(v):
        return "-" if v is None else f"{v:.4f}"

    print(
        f"grasp {r['grasp']}, design {r['design']}: {r['holds_used']} of"
        f" {r['steps_planned']} steps measured ({r['state']})"
    )
    if not r.get("valid"):
        print("  INVALID RESULT: the measured quality below is not a measurement of the set")
        for reason in r.get("reasons", []):
            print(f"  reason: {reason}")
    print(
        f"  predicted quality {fmt(r['predicted_quality'])} N"
        f"   measured {fmt(r['measured_quality'])} N   ratio {fmt(r['quality_ratio'])}"
    )
    print(
        f"  predicted volume^(1/{r['dimension']}) {fmt(r['predicted_volume_root'])} N"
        f"   measured {fmt(r['measured_volume_root'])} N"
    )
    for name, status in unclean_exits(r).items():
        print(
            f"  warning: {name} did not end cleanly (exit status {status}); see its log"
            " under the run's logs/ directory",
            file=sys.stderr,
        )
    for hold in r.get("rejected_holds", []):
        print(
            f"  rejected hold: step {hold['step']} attempt {hold['attempt']}: "
            + "; ".join(hold["reasons"])
        )
    for note in r.get("notes", []):
        print(f"  note: {note}")
    print(f"  bag: {r['bag']}")

"""`tendon-grasp preflight`: check the rig before a trial, each check with its fix."""

from __future__ import annotations

import argparse
import json
import os
import sys

from tendon_grasp_ros.experiment.preflight_checks import CHECKS, PreflightRules


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "preflight",
        help="check the rig (real or simulated) before a trial",
        description="Watches the rig's nodes on this ROS_DOMAIN_ID for a window and prints, "
        "each with PASS or FAIL and the fix when it fails: the CAN bus up and error-free, "
        "every channel's telemetry fresh, each load cell near zero with the tendons slack, "
        "the JR3 streaming at its rate and not saturated, the limits in force and their "
        "file, an emergency-stop round trip (requested, zero commands on every channel, "
        "latched, cleared), and the prediction for the chosen design and grasp. The rig's "
        "controller must be disabled (nothing is stopped while a trial runs). Exit status 0 "
        "only when every check passes, 1 otherwise.",
    )
    p.add_argument("--grasp", default="grasp_1", help="the trial's grasp (default grasp_1)")
    p.add_argument("--design", default="", help="the trial's design (default: the study's)")
    p.add_argument("--study", default="", help="the study file (default: the shipped one)")
    p.add_argument("--window", type=float, default=PreflightRules.window_s,
                   help="seconds to watch the streams (default %(default)s)")  # fmt: skip
    p.add_argument("--slack-n", type=float, default=PreflightRules.slack_n,
                   help="largest load-cell reading, tendons slack (N; %(default)s)")  # fmt: skip
    p.add_argument("--json", help="also write the checks to this JSON file")
    p.set_defaults(func=run)


def preflight(args: argparse.Namespace) -> list:
    """The checks of ``args`` against the rig on this ROS domain."""
    from tendon_grasp_ros.common.ros_env import ros_environment
    from tendon_grasp_ros.experiment.request import TrialSettings

    rules = PreflightRules(window_s=args.window, slack_n=args.slack_n)
    env = ros_environment()
    for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "AMENT_PREFIX_PATH"):
        os.environ[key] = env[key]
    from tendon_grasp_ros.nodes.preflight_probe import preflight_checks

    settings = TrialSettings(study=args.study, grasp=args.grasp, design=args.design)
    return preflight_checks(settings, rules)


def run(args: argparse.Namespace) -> int:
    checks = preflight(args)
    for c in checks:
        print(c.line())
    failed = [c.name for c in checks if not c.ok]
    verdict = "PASSED" if not failed else f"FAILED ({', '.join(failed)})"
    print(f"pre-flight {verdict}: {len(checks) - len(failed)} of {len(CHECKS)} checks pass")
    if args.json:
        doc = {"passed": not failed, "checks": [c.__dict__ for c in checks]}
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(doc, f, indent=1)
    sys.stdout.flush()
    return 1 if failed else 0

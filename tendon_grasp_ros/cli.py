"""`tendon-grasp`: the command line for everything that is not a ROS node."""

from __future__ import annotations

import argparse
import importlib
import sys

from tendon_grasp_ros import __version__

#: Subcommand modules under tendon_grasp_ros.commands, each with a ``register(subparsers)``.
COMMANDS = [
    "quality",
    "routings",
    "reproduce",
    "demo",
    "campaign",
    "analyze",
    "calibrate",
    "repair",
    "report",
    "view",
    "preflight",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tendon-grasp",
        description="Grasp-quality prediction, design search, simulated trials and analysis "
        "for the tendon-driven grasp test rig.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f".commands.{name}", __package__)
        except ModuleNotFoundError as err:
            if err.name != f"{__package__}.commands.{name}":
                raise
            continue
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "func"):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as err:
        print(f"tendon-grasp {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tendon-grasp {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

"""``tendon-grasp routings``: list the realizable, unique tendon routings (Sec. 2.2)."""

from __future__ import annotations

import argparse
import json

import numpy as np

from tendon_grasp_ros.theory.routing_enumeration import BASE_PATTERNS, CRITERIA, enumerate_routings


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``routings`` subcommand to ``subparsers`` and return its parser."""
    parser = subparsers.add_parser(
        "routings",
        help="enumerate realizable, unique tendon routings per base pattern",
        description="Fill each base pattern with +/-1, keep full-rank routings with a "
        "flexor and an extensor per joint and a positive null vector, one per tendon order.",
    )
    parser.add_argument(
        "--family",
        choices=list(BASE_PATTERNS),
        action="append",
        help="family to list (repeatable; default: all)",
    )
    parser.add_argument(
        "--criterion",
        choices=list(CRITERIA),
        default="exact",
        help="positive-null-vector test (default: exact LP; 'projection' gives 12/80/160)",
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")
    parser.set_defaults(func=run)
    return parser


def _format_matrix(S: np.ndarray) -> str:
    return "\n".join("  [" + " ".join(f"{int(x):2d}" for x in row) + "]" for row in S)


def run(args: argparse.Namespace) -> int:
    """Print the count per family and the routing matrices; return the exit status."""
    families = args.family or list(BASE_PATTERNS)
    found = {f: enumerate_routings(f, args.criterion) for f in families}
    if args.json:
        doc = {
            "criterion": args.criterion,
            "families": {
                f: {"count": len(Ss), "routings": [S.tolist() for S in Ss]}
                for f, Ss in found.items()
            },
        }
        print(json.dumps(doc))
        return 0
    print(f"criterion: {args.criterion}")
    for family, Ss in found.items():
        print(f"{family}: {len(Ss)} routings")
        for i, S in enumerate(Ss, start=1):
            print(f" #{i}")
            print(_format_matrix(S))
    print(f"total: {sum(len(Ss) for Ss in found.values())}")
    return 0

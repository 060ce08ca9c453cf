"""`tendon-grasp repair`: make the bag of an interrupted or damaged run complete again."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tendon_grasp_ros.bag.bag_repair import repair_bag


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "repair",
        help="complete a bag whose recorder was killed, or salvage a damaged one",
        description="Rewrites each MCAP file of a bag that is cut short (kill -9, power loss) "
        "or damaged (chunks failing their CRC) into a new complete file with every message "
        "that can be read: every complete chunk before a cut, every chunk around a corrupt "
        "one. Lists what was skipped, and rewrites metadata.yaml, so that ros2 bag, Foxglove "
        "and rosbags open it. The original bytes are kept (*.mcap.truncated or "
        "*.mcap.damaged), or, with --out, the original bag is left untouched.",
    )
    p.add_argument("bags", nargs="+", help="bag directories")
    p.add_argument(
        "--out",
        help="write the repaired bags to OUT/<bag name> and leave the originals untouched",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    failed = 0
    for bag in args.bags:
        out = None if args.out is None else Path(args.out) / Path(bag).resolve().name
        try:
            r = repair_bag(bag, out_dir=out)
        except (ValueError, OSError) as err:
            print(f"tendon-grasp repair: error: {err}", file=sys.stderr)
            failed += 1
            continue
        except Exception as err:  # one bag's error is that bag's, said in one line
            print(
                f"tendon-grasp repair: error: {bag}: {type(err).__name__}: {err}", file=sys.stderr
            )
            failed += 1
            continue
        where = f" into {r.out_dir}" if out is not None else ""
        if r.was_complete:
            state = "was complete" + (f", copied{where}" if out is not None else "")
        elif out is not None:
            state = f"repaired{where}"
        else:
            kept = [str(f.backup_path) for f in r.files if f.backup_path is not None]
            state = "repaired" + (f", original kept as {', '.join(kept)}" if kept else "")
        print(f"{bag}: {r.message_count} messages; {state}")
        if r.skipped:
            print(
                f"{bag}: skipped {len(r.skipped)} damaged part(s), at least "
                f"{r.skipped_message_count} messages lost:"
            )
        for line in r.damage:
            print(f"  {line}")
        if not r.was_complete:
            print(
                f"{bag}: the repaired bag carries a repair record: `tendon-grasp analyze`"
                " judges its run invalid (incomplete)"
            )
    return 1 if failed else 0

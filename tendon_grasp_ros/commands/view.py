"""`tendon-grasp view`: a recorded run, or the live rig, served to Foxglove or Lichtblick."""

from __future__ import annotations

import argparse
import sys
import threading

from tendon_grasp_ros.bag.foxglove_view import (
    DEFAULT_PORT,
    BagPlayback,
    RosTopicServer,
    ViewUnavailable,
    latched_topics,
    load_sdk,
    merged_messages,
)
from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.common.paths import foxglove_layout


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "view",
        help="serve a recorded run, or the live rig, to Foxglove or Lichtblick",
        description="Serves ROS 2 topics on a Foxglove WebSocket server on this host"
        f" (ws://127.0.0.1:{DEFAULT_PORT} by default): open a connection to it in Foxglove"
        " (Foxglove WebSocket) or Lichtblick and import the layout the command names"
        " (foxglove/grasp_trial_layout.json). RUN: a recorded run (bag directory or .mcap"
        " file) played at its recorded pace, once (the app can pause, seek and play it"
        " again) or with --loop again and again. --live: every topic of the ROS graph"
        " (this host, ROS_DOMAIN_ID), as it arrives. The messages go as recorded or"
        " received (CDR, with their ros2msg definitions); nothing is published to the"
        " graph. Needs foxglove-sdk: pip install -e .[view].",
    )
    p.add_argument("run", nargs="?", help="the run (bag) directory or .mcap file to serve")
    p.add_argument("--live", action="store_true", help="serve the live graph instead of a run")
    p.add_argument(
        "--port", type=int, default=DEFAULT_PORT, help=f"port (default {DEFAULT_PORT}; 0: any)"
    )
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="only these topics")
    p.add_argument("--loop", action="store_true", help="a run: play it again after the end")
    p.add_argument(
        "--rate", type=float, default=1.0, help="a run: the pace, times the recorded (default 1)"
    )
    p.add_argument(
        "--exit-at-end",
        action="store_true",
        help="a run: stop serving once it has played (default: serve until Ctrl-C)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.live == (args.run is not None):
        raise ValueError("give a run directory to serve, or --live (one of the two)")
    if not 0 <= args.port <= 65535:
        raise ValueError(f"--port {args.port}: give 0-65535")
    try:
        load_sdk()
    except ViewUnavailable as err:
        print(f"tendon-grasp view: {err}", file=sys.stderr)
        return 2
    try:
        print(f"view: layout to import: {foxglove_layout()}", flush=True)
    except FileNotFoundError as err:
        print(f"view: {err}", file=sys.stderr)
    if args.live:
        from tendon_grasp_ros.nodes.foxglove_relay import serve_live

        return serve_live(args.port, args.topics, announce=_say)
    return serve_run(args)


def _say(text: str) -> None:
    print(text, flush=True)


def serve_run(args: argparse.Namespace) -> int:
    bag = read_bag(args.run, topics=args.topics)
    topics = [t for t in bag.topics if args.topics is None or t in args.topics]
    missing = sorted(set(args.topics or ()) - set(bag.topics))
    if missing:
        raise ValueError(f"{args.run}: no topic {', '.join(missing)} in the bag")
    for line in bag.damage:
        print(f"view: warning: {line}", file=sys.stderr)
    messages = merged_messages(bag, topics)
    if not messages:
        raise ValueError(f"{args.run}: the bag has no message to play")
    server = RosTopicServer(
        port=args.port,
        name=f"tendon_grasp_ros {bag.path.name}",
        playback_range=(messages[0][0], messages[-1][0]),
    )
    stop = threading.Event()
    try:
        latched = latched_topics(bag)
        for topic in topics:
            server.add_topic(topic, bag.topics[topic], latched=topic in latched)
        player = BagPlayback(server, messages, rate=args.rate, loop=args.loop)
        span = (messages[-1][0] - messages[0][0]) / 1e9
        _say(
            f"view: {bag.path} ({len(topics)} topics, {len(messages)} messages, {span:.1f} s)"
            f" on {server.url}; it plays once a client subscribes"
            + ("" if args.exit_at_end else "; Ctrl-C to stop")
        )
        player.run(stop, exit_at_end=args.exit_at_end)
    except KeyboardInterrupt:
        pass
    finally:
        stop.set()
        server.close()
    return 0

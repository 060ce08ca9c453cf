"""Benchmark of the MCAP bag recorder (prints figures; not a test).

Sustained write rate of small CDR messages (a 6-tendon JointState-sized payload and a
WrenchStamped-sized one, interleaved as on the rig), from one thread and from four, with lz4
chunks and with none; then the bag is read back with rosbags and every message counted, so
"zero dropped" is measured, not assumed. No ROS graph is needed.

Run: ``python bench/bench_recorder.py [--messages N] [--json FILE] [--quick]``
(``--quick``: 2,000 messages)
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
from pathlib import Path

from results import Results, add_option
from rosbags.highlevel import AnyReader

from tendon_grasp_ros.bag.recorder import BagRecorder

MESSAGES = 200_000
# Byte sizes of the rig's messages in CDR: 6-tendon JointState (names, effort) and a wrench.
PAYLOADS = {
    "/tendons/tension": ("sensor_msgs/msg/JointState", bytes(180)),
    "/jr3/wrench": ("geometry_msgs/msg/WrenchStamped", bytes(76)),
}


def run(
    bag: Path, compression: str, threads: int, messages: int = MESSAGES
) -> tuple[float, float, int]:
    """(msg/s, bytes/s, messages read back) for ``messages`` messages over ``threads``
    writers."""
    per_thread = messages // threads
    topics = list(PAYLOADS)
    with BagRecorder(bag, compression=compression) as rec:
        for topic, (msgtype, _) in PAYLOADS.items():
            rec.add_topic(topic, msgtype, "sensor_data")

        def work(offset: int) -> None:
            for i in range(per_thread):
                topic = topics[i & 1]
                rec.write(topic, PAYLOADS[topic][1], offset + i)

        start = time.perf_counter()
        workers = [threading.Thread(target=work, args=(k * per_thread,)) for k in range(threads)]
        for w in workers:
            w.start()
        for w in workers:
            w.join()
        elapsed = time.perf_counter() - start
    sent = per_thread * threads
    nbytes = sum(len(PAYLOADS[topics[i & 1]][1]) for i in range(per_thread)) * threads
    with AnyReader([bag]) as reader:
        read = sum(1 for _ in reader.messages())
    assert read == sent, f"dropped {sent - read} of {sent} messages"
    return sent / elapsed, nbytes / elapsed, read


def main() -> None:
    results = Results(__file__)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_option(ap)
    ap.add_argument("--messages", type=int, default=MESSAGES)
    ap.add_argument("--quick", action="store_true", help="seconds: 2,000 messages")
    if "--quick" in sys.argv[1:]:
        ap.set_defaults(messages=2_000)
    args = ap.parse_args()
    messages = args.messages
    with tempfile.TemporaryDirectory() as tmp:
        for compression in ("lz4", "none"):
            for threads in (1, 4):
                bag = Path(tmp) / f"bench_{compression}_{threads}"
                rate, bps, read = run(bag, compression, threads, messages)
                size = sum(p.stat().st_size for p in bag.iterdir())
                print(
                    f"{compression:>4} {threads} thread(s): {rate:9.0f} msg/s "
                    f"{bps / 1e6:6.1f} MB/s payload, {read} read back (0 dropped), "
                    f"bag {size / 1e6:.1f} MB"
                )
                results.add(
                    f"recorder write rate, {'lz4' if compression == 'lz4' else 'uncompressed'}"
                    f" chunks, {threads} writer thread{'s' if threads > 1 else ''}, {messages}"
                    " messages, every one read back",
                    "msg/s",
                    rate,
                )
    results.write(args.json_out)


if __name__ == "__main__":
    main()

"""The bag reader's MCAP chunk scanner against mcap's own StreamReader, side by side.

Records a bag of ``--messages`` small CDR messages (a JointState-sized and a WrenchStamped-
sized payload, interleaved as on the rig, lz4 chunks) with the package's recorder, then
reads it whole ``--repeats`` times with each reader, alternating, and prints messages per
second (min / median / max) and the ratio of the medians. Both readers must count every
message; the scanner also checks every chunk's CRC, which StreamReader does not by default
(``validate_crcs=False``), so the comparison is of the scanner doing more work.

Usage: python bench/bench_bag_reader.py [--messages N] [--repeats K] [--json FILE] [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from mcap.records import Message
from mcap.stream_reader import StreamReader
from results import Results, add_option

from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.bag.recorder import BagRecorder

PAYLOADS = {
    "/tendons/tension": ("sensor_msgs/msg/JointState", bytes(180)),
    "/jr3/wrench": ("geometry_msgs/msg/WrenchStamped", bytes(76)),
}


def record(bag: Path, messages: int) -> Path:
    topics = list(PAYLOADS)
    with BagRecorder(bag, compression="lz4") as rec:
        for topic, (msgtype, _) in PAYLOADS.items():
            rec.add_topic(topic, msgtype, "sensor_data")
        for i in range(messages):
            topic = topics[i & 1]
            rec.write(topic, PAYLOADS[topic][1], 1_000_000 * i)
    (file,) = bag.glob("*.mcap")
    return file


def scanner(file: Path) -> int:
    bag = read_bag(file)
    assert not bag.damage and not bag.truncated, bag.damage
    return sum(bag.count(t) for t in PAYLOADS)


def stream_reader(file: Path) -> int:
    with open(file, "rb") as f:
        return sum(isinstance(r, Message) for r in StreamReader(f, skip_magic=False).records)


def main() -> None:
    results = Results(__file__)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_option(ap)
    ap.add_argument("--messages", type=int, default=200_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="seconds: 2,000 messages, 1 repeat")
    if "--quick" in sys.argv[1:]:
        ap.set_defaults(messages=2_000, repeats=1)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        file = record(Path(tmp) / "bag", args.messages)
        rates: dict[str, list[float]] = {"scanner": [], "StreamReader": []}
        for _ in range(args.repeats):
            for name, fn in (("scanner", scanner), ("StreamReader", stream_reader)):
                t0 = time.perf_counter()
                n = fn(file)
                rates[name].append(n / (time.perf_counter() - t0))
                assert n == args.messages, f"{name} read {n} of {args.messages} messages"
    print(f"{args.messages} messages, lz4 chunks; msg/s over {args.repeats} runs each")
    for name, r in rates.items():
        print(
            f"  {name:13} min {min(r):9.0f}  median {statistics.median(r):9.0f}  max {max(r):9.0f}"
        )
    ratio = statistics.median(rates["scanner"]) / statistics.median(rates["StreamReader"])
    print(f"  scanner / StreamReader (medians): x{ratio:.2f}")
    results.add(
        f"bag reader's MCAP chunk scanner (CRCs checked), {args.messages} messages, lz4",
        "msg/s", rates["scanner"], baseline=rates["StreamReader"],
        baseline_label="mcap StreamReader (no CRC checks)",
    )  # fmt: skip
    results.write(args.json_out)


if __name__ == "__main__":
    main()

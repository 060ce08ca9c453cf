"""The DBC bit-field codec against cantools, side by side in one run.

Encodes and decodes the rig's command frame (3 signals: current set-point, enable, counter)
and telemetry frame (all its signals) with :class:`~tendon_grasp_ros.hardware.bitcodec.IntelCodec`
and with cantools' ``encode_message`` / ``decode_message`` on the same DBC, checks that both
give the same bytes and values, and prints the time per frame (median of ``--repeats`` runs
of ``--frames`` frames) and what cantools would cost at the rig's frame rate (12 channels,
commands at 100 Hz and telemetry at 100 Hz: 2,400 frames/s, each encoded once and decoded
once).

Usage: python bench/bench_bitcodec.py [--frames N] [--repeats K] [--json FILE] [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

from results import Results, add_option

from tendon_grasp_ros.common.paths import config_file
from tendon_grasp_ros.hardware.bitcodec import IntelCodec
from tendon_grasp_ros.hardware.protocol import RigProtocol

FRAMES_PER_S = 2400  # 12 channels x (100 Hz commands + 100 Hz telemetry)


class Spread(tuple):
    """(min, median, max) of the runs, which it keeps too."""

    runs: list[float]


def per_frame_us(fn, frames: int, repeats: int) -> Spread:
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(frames):
            fn()
        runs.append((time.perf_counter() - t0) / frames * 1e6)
    out = Spread((min(runs), statistics.median(runs), max(runs)))
    out.runs = runs
    return out


def main() -> None:
    results = Results(__file__)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_option(ap)
    ap.add_argument("--frames", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="seconds: 200 frames, 1 repeat")
    if "--quick" in sys.argv[1:]:
        ap.set_defaults(frames=200, repeats=1)
    args = ap.parse_args()
    protocol = RigProtocol(config_file("tendon_rig.dbc"))
    db = protocol.db
    rows = []
    for name, values in (
        ("MotorCommand_03", {"CurrentSetpoint": 1.234, "Enable": 1, "Counter": 7}),
        ("MotorTelemetry_03", None),
    ):
        message = db.get_message_by_name(name)
        if values is None:  # every signal at a mid value
            values = {s.name: 0 for s in message.signals}
            values.update({"Tension": 5.5, "MotorCurrent": 0.55, "Counter": 9})
        codec = IntelCodec(message)
        data = codec.encode(values)
        assert data == bytes(db.encode_message(message.frame_id, values)), name
        ours = codec.decode(data)
        theirs = db.decode_message(message.frame_id, data, decode_choices=False)
        assert all(abs(ours[k] - float(theirs[k])) < 1e-9 for k in ours), name
        rows.append(
            (
                name,
                len(message.signals),
                per_frame_us(lambda c=codec, v=values: c.encode(v), args.frames, args.repeats),
                per_frame_us(
                    lambda m=message, v=values: db.encode_message(m.frame_id, v),
                    args.frames,
                    args.repeats,
                ),
                per_frame_us(lambda c=codec, d=data: c.decode(d), args.frames, args.repeats),
                per_frame_us(
                    lambda m=message, d=data: db.decode_message(m.frame_id, d),
                    args.frames,
                    args.repeats,
                ),
            )
        )
    print(f"per frame, min / median / max of {args.repeats} runs of {args.frames} frames (us)")
    print(f"{'frame':18} {'signals':>7}  {'encode ours':>18} {'encode cantools':>18}"
          f"  {'decode ours':>18} {'decode cantools':>18}")  # fmt: skip
    for name, n, enc, enc_ref, dec, dec_ref in rows:
        cells = ["{:.2f}/{:.2f}/{:.2f}".format(*x) for x in (enc, enc_ref, dec, dec_ref)]
        print(f"{name:18} {n:>7}  {cells[0]:>18} {cells[1]:>18}  {cells[2]:>18} {cells[3]:>18}")
    # one encode and one decode per frame at the rig's rate, medians
    ours = statistics.mean(r[2][1] + r[4][1] for r in rows)
    theirs = statistics.mean(r[3][1] + r[5][1] for r in rows)
    print(
        f"at {FRAMES_PER_S} frames/s (encode + decode each): ours {ours * FRAMES_PER_S / 1e4:.2f}"
        f" % of a core, cantools {theirs * FRAMES_PER_S / 1e4:.2f} % of a core"
    )
    for name, n, enc, enc_ref, dec, dec_ref in rows:
        for what, mine, ref in (("encode", enc, enc_ref), ("decode", dec, dec_ref)):
            results.add(
                f"{what} {name} ({n} signals), IntelCodec", "µs per frame", mine.runs,
                baseline=ref.runs, baseline_label="cantools",
            )  # fmt: skip
    results.add(
        f"the codec at the rig's {FRAMES_PER_S} frames/s (encode + decode each, medians)",
        "% of a core", ours * FRAMES_PER_S / 1e4, baseline=theirs * FRAMES_PER_S / 1e4,
        baseline_label="cantools",
    )  # fmt: skip
    results.write(args.json_out)


if __name__ == "__main__":
    main()

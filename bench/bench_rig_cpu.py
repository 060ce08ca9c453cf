"""CPU of the simulated rig running in real time, without ROS: its physics thread alone,
and with the host's driver reading its telemetry (a MotorArray and its receive thread), as
in a ``sim_rig`` process.

Each measurement runs in a process of its own: the rig starts at ``--factor`` (1 by
default), settles for ``SETTLE_S``, and the process's CPU time over ``SPAN_S`` wall seconds
is divided by the simulated seconds that passed (ms of CPU per simulated second; the
factor it achieved is printed beside). ``--baseline DIR`` runs the code of DIR (a tree of
the package: ``git worktree add /tmp/base REV``) beside this, alternating, its order
swapped each round; the medians and spreads are printed side by side.

``--quick``: seconds, one round of 0.3 s after 0.2 s of settling.

Usage: python bench/bench_rig_cpu.py [--rounds 3] [--factor 1.0] [--baseline DIR] [--json FILE]
[--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from results import Results, add_option

SETTLE_S = 2.0
SPAN_S = 10.0
CASES = ("alone", "host")

#: The measurement, run with ``python -c`` in a fresh process (its package from PYTHONPATH).
PROBE = """
import json, logging, sys, time, uuid
from dataclasses import replace
from tendon_grasp_ros.hardware import load_rig_config, make_motor_array
from tendon_grasp_ros.hardware.sim import SimRig, load_sim_config
from tendon_grasp_ros.hardware.sim.demo_fingers import demo_fingers
case = sys.argv[1]
factor, settle, span = (float(a) for a in sys.argv[2:5])
log = logging.getLogger("bench_rig_cpu")
cfg = replace(load_rig_config(), sim_bus_channel=f"bench_{uuid.uuid4().hex}")
with SimRig(load_sim_config(), cfg, demo_fingers(), log) as rig:
    host = make_motor_array("sim", cfg, log) if case == "host" else None
    rig.start(factor)
    time.sleep(settle)
    c0, s0, w0 = time.process_time(), rig.clock.now_s(), time.monotonic()
    time.sleep(span)
    c1, s1, w1 = time.process_time(), rig.clock.now_s(), time.monotonic()
    rig.stop()
    if host is not None:
        host.close()
print(json.dumps({"cpu_ms": 1000 * (c1 - c0) / (s1 - s0), "factor": (s1 - s0) / (w1 - w0)}))
"""


def measure(tree: Path, case: str, factor: float, quick: bool = False) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    settle, span = (0.2, 0.3) if quick else (SETTLE_S, SPAN_S)
    args = [sys.executable, "-c", PROBE, case, str(factor), str(settle), str(span)]
    out = subprocess.run(args, env=env, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f"probe of {tree} ({case}) failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def spread(values: list[float]) -> str:
    return f"{min(values):.0f} / {statistics.median(values):.0f} / {max(values):.0f}"


def main() -> None:
    out = Results(__file__)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_option(ap)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--factor", type=float, default=1.0)
    ap.add_argument("--baseline", type=Path, help="tree of the code to compare with")
    ap.add_argument("--quick", action="store_true", help="seconds: 1 round of 0.3 s")
    if "--quick" in sys.argv[1:]:
        ap.set_defaults(rounds=1)
    args = ap.parse_args()
    here = Path(__file__).resolve().parents[1]
    trees = {"this code": here}
    if args.baseline is not None:
        if not (args.baseline / "tendon_grasp_ros").is_dir():
            raise SystemExit(f"--baseline {args.baseline}: no tendon_grasp_ros package in it")
        trees["baseline"] = args.baseline.resolve()
    results: dict[tuple[str, str], list[dict]] = {}
    for k in range(args.rounds):
        order = list(trees.items())
        if k % 2:
            order.reverse()
        for case in CASES:
            for label, tree in order:
                r = measure(tree, case, args.factor, args.quick)
                results.setdefault((label, case), []).append(r)
                print(
                    f"round {k + 1}: {label:9s} {case:5s}: {r['cpu_ms']:.0f} ms of CPU per"
                    f" simulated s, achieved x{r['factor']:.3f}",
                    flush=True,
                )
    print(f"asked x{args.factor}, {args.rounds} rounds (min / median / max):")
    for case in CASES:
        for label in trees:
            rs = results[(label, case)]
            factors = [r["factor"] for r in rs]
            print(
                f"  {case:5s} {label:9s}: {spread([r['cpu_ms'] for r in rs])} ms of CPU per"
                f" simulated s, achieved x{min(factors):.3f}-{max(factors):.3f}"
            )
        what = {"alone": "alone", "host": "with the host's driver reading it"}[case]
        base = results.get(("baseline", case))
        for key, name, unit in (
            ("cpu_ms", "CPU", "ms of CPU per simulated s"),
            ("factor", "real-time factor achieved", "x"),
        ):
            out.add(
                f"simulated rig at x{args.factor:g} without ROS, {what}: {name}", unit,
                [r[key] for r in results[("this code", case)]],
                baseline=base and [r[key] for r in base],
                baseline_label="--baseline DIR",
            )  # fmt: skip
    out.write(args.json_out)


if __name__ == "__main__":
    main()

"""The unit tier's wall time: ``scripts/test.sh -m "not rig"`` over every core against the
same tests in one process.

Runs ``python -m pytest -q -m "not rig" -p no:cacheprovider -n W`` (the unit tier as
``scripts/test.sh`` runs it: pytest-xdist, ``-n auto``) ``--repeats`` times, and the same
with ``-n 0`` (one process, the baseline) as many times, alternating, and prints the wall
time of each run with the tests it passed. A run that fails (or passes fewer tests than
the others) ends the bench with status 1: a time of a failing suite is not a figure.

``--root DIR`` times the suite of another checkout (a clean clone of a commit: the tree
timed must pass its own tests, which a tree with this bench's result file still to write
does not).

``--quick``: one run of each over ``test/common/test_errors.py`` alone (the code path, not
the figure).

Usage: python bench/bench_unit_tier.py [--repeats 3] [--workers auto] [--root DIR]
[--json FILE] [--quick]
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

from results import Results, add_option

ROOT = Path(__file__).resolve().parents[1]
#: What ``scripts/test.sh -m "not rig"`` runs (the script adds ``-n auto``).
UNIT_TIER = ["-m", "not rig", "-p", "no:cacheprovider"]
QUICK_TESTS = ["test/common/test_errors.py"]
TARGET_S = 120.0
TARGET_TESTS = 500


def one_run(workers: str, tests: list[str], root: Path = ROOT) -> tuple[float, int]:
    """Wall time (s) and tests passed of one run of the unit tier with ``-n workers``."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    cmd = [sys.executable, "-m", "pytest", "-q", *UNIT_TIER, "-n", workers, *tests]
    t0 = time.perf_counter()
    run = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, timeout=3600)
    wall = time.perf_counter() - t0
    tail = run.stdout.strip().splitlines()[-1:] or [""]
    passed = re.search(r"(\d+) passed", tail[0])
    if run.returncode != 0 or passed is None:
        sys.exit(
            f"bench_unit_tier: the unit tier failed with -n {workers} (status"
            f" {run.returncode}): {tail[0]}\n{run.stdout[-3000:]}{run.stderr[-2000:]}"
        )
    return wall, int(passed.group(1))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--workers", default="auto", help="pytest-xdist's -n (default: auto)")
    ap.add_argument("--root", type=Path, default=ROOT, help="the checkout timed (default: this)")
    ap.add_argument("--quick", action="store_true")
    add_option(ap)
    args = ap.parse_args(argv)
    results = Results(__file__, argv)
    repeats = 1 if args.quick else args.repeats
    tests = QUICK_TESTS if args.quick else ["test"]
    walls: dict[str, list[float]] = {args.workers: [], "0": []}
    counts: set[int] = set()
    for k in range(repeats):
        for workers in (args.workers, "0"):
            wall, passed = one_run(workers, tests, args.root)
            walls[workers].append(wall)
            counts.add(passed)
            print(
                f"run {k + 1}/{repeats}  -n {workers:>4}: {wall:7.1f} s, {passed} passed",
                flush=True,
            )
    if len(counts) != 1:
        sys.exit(f"bench_unit_tier: the runs passed different numbers of tests: {counts}")
    (passed,) = counts
    par, one = walls[args.workers], walls["0"]
    print(
        f"unit tier, -n {args.workers}: median {statistics.median(par):.1f} s"
        f" (min {min(par):.1f}, max {max(par):.1f}); one process: median"
        f" {statistics.median(one):.1f} s; {passed} tests; {os.cpu_count()} cores"
    )
    results.add(
        f'unit tier wall time (`scripts/test.sh -m "not rig"`, -n {args.workers})',
        "s",
        par,
        baseline=one,
        baseline_label="one process (-n 0)",
        target=f"<= {TARGET_S:.0f} s on 2 cores",
    )
    results.add("unit tier tests passed", "tests", passed, target=f">= {TARGET_TESTS}")
    results.write(args.json_out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

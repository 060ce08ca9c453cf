"""The whole design study (`tendon-grasp reproduce`) timed, and pulley-search scaling.

Prints the study's wall time (target: under 60 s on a 2-core machine), its evaluation
count and rate, and the naive 2N pulley search (4096 evaluations of the real fitness) on
1 and 2 worker processes.

Usage: python bench/bench_design_study.py [--skip-study]
"""

import argparse
import json
import tempfile
import time
from pathlib import Path

from tendon_grasp_ros.cli import main as cli
from tendon_grasp_ros.design.study import StudyFitness, load_study
from tendon_grasp_ros.theory.pulley_search import search_pulley_sizes
from tendon_grasp_ros.theory.routings import NAIVE_2N


def count_evaluations(results: dict) -> int:
    n = sum(len(v) for v in results["routings"].values())
    for e in results["designs"].values():
        n += 2 + e["pulley"]["evaluations"] + e["mcmc"]["steps"]
    return n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-study", action="store_true")
    args = parser.parse_args()
    if not args.skip_study:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            cli(["reproduce", "--out", tmp, "--no-progress"])
            wall = time.perf_counter() - t0
            n = count_evaluations(json.loads((Path(tmp) / "results.json").read_text()))
        print(f"\nwhole study: {wall:.1f} s wall, {n} fitness evaluations, {n / wall:.0f} eval/s")
    fitness = StudyFitness(load_study())
    rates = {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        res = search_pulley_sizes(NAIVE_2N, fitness, workers=workers)
        dt = time.perf_counter() - t0
        rates[workers] = res.fitness.size / dt
        print(
            f"naive 2N pulley search, {workers} worker(s): {res.fitness.size} evaluations in"
            f" {dt:.1f} s, {rates[workers]:.0f} eval/s"
        )
    print(f"scaling 1 -> 2 workers: x{rates[2] / rates[1]:.2f}")


if __name__ == "__main__":
    main()

"""Time one fitness evaluation: the naive 2N design in both grasps, 8-face cones.

Prints the median, p10 and p90 over many evaluations on one core, for the prepared
fitness a design search calls (``StudyFitness``), for a whole ``design_fitness`` (which
also builds the grasp geometry), and for the hull cross-check that also gives the volume.
Target: median at most 5 ms for the prepared fitness.

Usage: python bench/bench_fitness.py [--repeat N]
"""

import argparse
import time

import numpy as np

from tendon_grasp_ros.design.study import StudyFitness, design_fitness, evaluate_design, load_study


def timed(fn, repeat: int) -> np.ndarray:
    fn()  # warm up caches and imports
    out = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t0
    return out * 1e3


def report(name: str, ms: np.ndarray) -> None:
    p10, p50, p90 = np.percentile(ms, [10, 50, 90])
    print(f"{name:<34} median {p50:7.3f} ms   p10 {p10:7.3f}   p90 {p90:7.3f}   (n={len(ms)})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=500)
    args = parser.parse_args()
    study = load_study()
    design = study.selected
    fitness = StudyFitness(study)
    value = fitness(design.moment_arms, design.max_tensions_n)
    print(f"design {study.design}: fitness {value:.6f} N over {len(study.grasps)} grasps")
    report(
        "prepared fitness (StudyFitness)",
        timed(lambda: fitness(design.moment_arms, design.max_tensions_n), args.repeat),
    )
    report(
        "design_fitness (geometry + fitness)",
        timed(lambda: design_fitness(study), args.repeat // 2),
    )

    def with_hull():
        for ev in evaluate_design(study).values():
            _ = ev.volume, ev.hull_quality

    report("with hull (volume, cross-check)", timed(with_hull, max(20, args.repeat // 10)))


if __name__ == "__main__":
    main()

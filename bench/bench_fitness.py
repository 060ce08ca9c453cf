"""Time one fitness evaluation: the naive 2N design in both grasps, 8-face cones.

Prints, for the prepared fitness a design search calls (``StudyFitness``) and beside it the
previous pipeline in the same run (Qhull force sets and the support over their faces,
``bench/fitness_reference.py``), the median time of one evaluation in each of several
repeats, as min / median / max over the repeats, and their ratio. Then, for information,
a whole ``design_fitness`` (which also builds the grasp geometry and the sets) and the
Qhull hull that also gives the volume. Target: median at most 1 ms for the prepared
fitness, its value equal to the reference's.

Usage: python bench/bench_fitness.py [--repeats R] [--evaluations N] [--json FILE] [--quick]
"""

import argparse
import sys
import time

import numpy as np
from fitness_reference import ReferenceFitness, spread
from results import Results, add_option

from tendon_grasp_ros.design.study import StudyFitness, design_fitness, evaluate_design, load_study


def median_ms(fn, n: int) -> float:
    """Median wall time (ms) of ``n`` calls of ``fn``, each timed alone."""
    out = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t0
    return float(np.median(out) * 1e3)


def main() -> None:
    results = Results(__file__)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_option(parser)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--evaluations", type=int, default=300, help="per repeat")
    parser.add_argument("--quick", action="store_true", help="seconds: 1 repeat of 20")
    if "--quick" in sys.argv[1:]:
        parser.set_defaults(repeats=1, evaluations=20)
    args = parser.parse_args()
    study = load_study()
    design = study.selected
    R, F = design.moment_arms, design.max_tensions_n
    fitness, reference = StudyFitness(study), ReferenceFitness(study)
    value, ref_value = fitness(R, F), reference(R, F)
    print(
        f"design {study.design}: fitness {value:.12f} N, reference {ref_value:.12f} N over"
        f" {len(study.grasps)} grasps (relative difference {abs(value / ref_value - 1):.1e})"
    )
    if abs(value - ref_value) > 1e-9 * abs(ref_value):
        raise SystemExit("the prepared fitness disagrees with the reference")
    fitness(R, F), reference(R, F)  # warm up
    new, old, whole, hull = [], [], [], []
    n = args.evaluations
    for _ in range(args.repeats):
        new.append(median_ms(lambda: fitness(R, F), n))
        old.append(median_ms(lambda: reference(R, F), max(20, n // 4)))
        whole.append(median_ms(lambda: design_fitness(study), max(10, n // 10)))

        def with_hull():
            for ev in evaluate_design(study).values():
                _ = ev.volume, ev.hull_quality

        hull.append(median_ms(with_hull, max(5, n // 30)))
    print(f"per-repeat medians in ms, min / median / max over {args.repeats} repeats:")
    print(f"  prepared fitness (StudyFitness)       {spread(new)}")
    print(f"  previous pipeline (reference)         {spread(old)}")
    print(f"  ratio previous / prepared (medians)   x{np.median(old) / np.median(new):.1f}")
    print(f"  design_fitness (geometry + sets)      {spread(whole)}")
    print(f"  with the Qhull hull (volume)          {spread(hull)}")
    verdict = "met" if np.median(new) <= 1.0 else "MISSED"
    print(f"target: median at most 1 ms for the prepared fitness: {verdict}")
    results.add(
        f"one fitness evaluation, naive 2N, both grasps (StudyFitness; median of {n} per"
        " repeat)", "ms", new,
        baseline=old, baseline_label="previous pipeline", target="median <= 1 ms",
    )  # fmt: skip
    results.add("one design_fitness (grasp geometry and sets; median per repeat)", "ms", whole)
    results.add("one evaluation with the Qhull hull and volume (median per repeat)", "ms", hull)
    results.write(args.json_out)


if __name__ == "__main__":
    main()

"""The whole design study (`tendon-grasp reproduce`) timed, pulley-search scaling, and a
larger study's throughput; each beside the previous fitness pipeline in the same run.

1. The study as users run it (``tendon-grasp reproduce``, all cores), ``--repeats`` times,
   and as many times with the previous fitness pipeline (``bench/fitness_reference.py``,
   Qhull force sets) swapped in; wall times as min / median / max, where one run's time
   goes (the routings, the pulley searches on the process pool, the tension MCMC, the
   figures), and whether both pipelines chose the same designs. Target: at most 15 s on a
   2-core machine.
2. The naive 2N pulley search (4096 evaluations) on 1 and 2 worker processes.
3. With ``--large``: six grasps with 16-face friction pyramids, the fitness of every
   realizable routing (large pulleys, even tensions) in evaluations per second on one
   core and on two (a warm process pool). The six grasps are the two of
   ``config/grasps.yaml`` and two variants of each, drawn with ``--seed``: both fingers
   rolled about the grasp axis by one angle uniform in [-30, 30] deg, each finger's joint
   angles moved by a normal offset of 5 deg (s.d.) and its contact point moved along z by
   a uniform [-3, 3] mm; the study is written to a temporary file.

``--quick``: seconds, every section (``--large`` too) at its smallest, once.

Usage: python bench/bench_design_study.py [--repeats R] [--skip-study] [--large] [--json FILE]
[--quick]
"""

import argparse
import contextlib
import copy
import functools
import io
import json
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import yaml
from fitness_reference import ReferenceFitness, spread
from results import Results, add_option

import tendon_grasp_ros.commands.reproduce as reproduce
import tendon_grasp_ros.design.optimization as design_study
from tendon_grasp_ros.cli import main as cli
from tendon_grasp_ros.common.paths import config_dir
from tendon_grasp_ros.design.study import StudyFitness, load_study
from tendon_grasp_ros.theory.pulley_search import search_pulley_sizes
from tendon_grasp_ros.theory.routing_enumeration import NAIVE_2N, enumerate_routings
from tendon_grasp_ros.theory.tendons import LARGE_PULLEY_M, moment_arm_matrix

#: ``--quick``: the smallest study that runs every stage (:func:`few_routings`, the N+1
#: design optimized, a few MCMC steps), the pulley search over :data:`QUICK_ROUTING`, two
#: routings of each family in the larger study, one pass, a short machine check.
QUICK_STUDY_ARGS = ["--families", "N+1", "--no-naive", "--mcmc-steps", "5"]
#: A realizable N+1 routing of 6 moment arms (64 pulley assignments; its fitness > 0).
QUICK_ROUTING = np.array([[-1, 0, 0, 1], [-1, 0, 1, 0], [-1, 1, 0, 0]])
QUICK = False
RESULTS = Results(__file__)


@contextlib.contextmanager
def few_routings(count: int = 2):
    """The study's routings (``--quick``): :data:`QUICK_ROUTING` alone for N+1 (the design
    optimized: 64 pulley assignments), the first ``count`` of each other family."""
    saved = design_study.enumerate_routings, reproduce.enumerate_routings

    def first(family: str, criterion: str = "exact", unique: bool = True):
        if family == "N+1":
            return [QUICK_ROUTING.copy()]
        return enumerate_routings(family, criterion, unique)[:count]

    design_study.enumerate_routings = reproduce.enumerate_routings = first
    try:
        yield
    finally:
        design_study.enumerate_routings, reproduce.enumerate_routings = saved


#: The stages timed, by the module whose name for them the study calls.
STAGES = {
    reproduce: ("evaluate_routings", "write_figures"),
    design_study: ("search_pulley_sizes", "search_tension_distribution"),
}


def count_evaluations(results: dict) -> int:
    n = sum(len(v) for v in results["routings"].values())
    for e in results["designs"].values():
        n += 2 + e["pulley"]["evaluations"] + e["mcmc"]["steps"]
    return n


@contextlib.contextmanager
def timed_stages():
    """Seconds spent in each stage of the study, accumulated while the block runs."""
    spent: dict[str, float] = {}
    saved = []
    for module, names in STAGES.items():
        for name in names:
            fn = getattr(module, name)
            saved.append((module, name, fn))

            def wrapper(*a, _fn=fn, _name=name, **k):
                t0 = time.perf_counter()
                try:
                    return _fn(*a, **k)
                finally:
                    spent[_name] = spent.get(_name, 0.0) + time.perf_counter() - t0

            setattr(module, name, wrapper)
    try:
        yield spent
    finally:
        for module, name, fn in saved:
            setattr(module, name, fn)


@contextlib.contextmanager
def fitness_class(cls):
    """Run the ``reproduce`` command with ``cls`` as its fitness."""
    saved = reproduce.StudyFitness
    reproduce.StudyFitness = cls
    try:
        yield
    finally:
        reproduce.StudyFitness = saved


def run_study(cls) -> tuple[float, dict, dict]:
    few = few_routings() if QUICK else contextlib.nullcontext()
    with tempfile.TemporaryDirectory() as tmp, fitness_class(cls), few, timed_stages() as spent:
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):  # the command's own tables
            cli(["reproduce", "--out", tmp, "--no-progress", *(QUICK_STUDY_ARGS if QUICK else [])])
        wall = time.perf_counter() - t0
        results = json.loads((Path(tmp) / "results.json").read_text())
    return wall, results, dict(spent)


def chosen_designs(results: dict) -> dict:
    return {
        name: (e["routing"], e["pulley"]["best_mask"], e["mcmc"]["max_tensions_n"])
        for name, e in results["designs"].items()
    }


def whole_study(repeats: int) -> None:
    new, old, same = [], [], True
    for r in range(repeats):
        wall, results, spent = run_study(StudyFitness)
        new.append(wall)
        wall_ref, results_ref, _ = run_study(ReferenceFitness)
        old.append(wall_ref)
        a, b = chosen_designs(results), chosen_designs(results_ref)
        same &= a.keys() == b.keys() and all(
            a[k][:2] == b[k][:2] and np.allclose(a[k][2], b[k][2], rtol=1e-9) for k in a
        )
        print(f"  run {r + 1}: {wall:.1f} s, previous pipeline {wall_ref:.1f} s", flush=True)
    n = count_evaluations(results)
    print(f"\nwhole study (`tendon-grasp reproduce`), {n} evaluations, s (min / median / max)")
    print(f"  prepared fitness    {spread(new)}   ({n / np.median(new):.0f} eval/s)")
    print(f"  previous pipeline   {spread(old)}   ({n / np.median(old):.0f} eval/s)")
    print(f"  ratio (medians)     x{np.median(old) / np.median(new):.1f}")
    print(f"  same designs chosen by both: {'yes' if same else 'NO'}")
    print("  last run of the prepared fitness, by stage: " + ", ".join(
        f"{k} {v:.1f} s" for k, v in spent.items()
    ) + f", other (imports, saves, tables) {new[-1] - sum(spent.values()):.1f} s")  # fmt: skip
    verdict = "met" if np.median(new) <= 15.0 else "MISSED"
    print(f"  target: at most 15 s on 2 cores: {verdict}")
    RESULTS.add(
        f"the whole design study (`tendon-grasp reproduce`, {n} evaluations), wall time",
        "s", new, baseline=old, baseline_label="previous pipeline",
        target="<= 15 s on 2 cores",
    )  # fmt: skip
    RESULTS.add("both pipelines chose the same designs", "1 = yes", 1.0 if same else 0.0)


def spin(n: int) -> int:
    total = 0
    for i in range(n):
        total += i
    return total


def parallel_check(n: int | None = None, where: str = "") -> str:
    """How much of a second core this machine gives now: two pure-Python loops at once
    against one (x2.0 on an idle 2-core machine; less when another load shares it)."""
    n = n or (200_000 if QUICK else 5_000_000)
    with ProcessPoolExecutor(max_workers=2) as pool:
        list(pool.map(spin, [10, 10]))
        t0 = time.perf_counter()
        spin(n)
        one = time.perf_counter() - t0
        t0 = time.perf_counter()
        list(pool.map(spin, [n, n]))
        two = time.perf_counter() - t0
    RESULTS.add(f"machine check{where}: two busy loops at once against one", "x", 2 * one / two)
    return f"machine check: two busy loops at once x{2 * one / two:.2f} of one"


def pulley_scaling(repeats: int) -> None:
    S, label = (QUICK_ROUTING, "a 6-arm N+1") if QUICK else (NAIVE_2N, "naive 2N")
    evaluations = 2 ** int(np.count_nonzero(S))
    print(f"\n{label} pulley search, {evaluations} evaluations, eval/s (min / median / max)")
    study = load_study()
    got = {}
    for name, fitness in (
        ("prepared", StudyFitness(study)),
        ("previous", ReferenceFitness(study)),
    ):
        rates = {1: [], 2: []}
        for _ in range(repeats):
            for workers in (1, 2):
                t0 = time.perf_counter()
                res = search_pulley_sizes(S, fitness, workers=workers)
                rates[workers].append(res.fitness.size / (time.perf_counter() - t0))
        print(
            f"  {name:<9} 1 worker {spread(rates[1])}, 2 workers {spread(rates[2])},"
            f" scaling x{np.median(rates[2]) / np.median(rates[1]):.2f}"
        )
        got[name] = rates
    for workers in (1, 2):
        RESULTS.add(
            f"{label} pulley search ({evaluations} evaluations), {workers} worker(s)",
            "eval/s", got["prepared"][workers], baseline=got["previous"][workers],
            baseline_label="previous pipeline",
        )  # fmt: skip
    print(f"  {parallel_check(where=' (pulley search)')}")


def large_study_file(directory: Path, seed: int) -> Path:
    """The six-grasp study (see the module docstring) written to ``directory``."""
    rng = np.random.default_rng(seed)
    base = yaml.safe_load((config_dir() / "grasps.yaml").read_text())["grasps"]
    grasps = {}
    for name, grasp in base.items():
        for variant in range(3):
            g = copy.deepcopy(grasp)
            g["cone_faces"] = 16
            if variant:
                g["description"] = f"{name} varied (seed {seed}, variant {variant})"
                roll = float(rng.uniform(-30.0, 30.0))
                for f in g["fingers"]:
                    f["base_rpy_deg"][0] = float(f["base_rpy_deg"][0] + roll)
                    f["posture_deg"] = [float(q + rng.normal(0.0, 5.0)) for q in f["posture_deg"]]
                    f["contact_point_m"][2] = float(
                        f["contact_point_m"][2] + rng.uniform(-0.003, 0.003)
                    )
            grasps[f"{name}_{variant}"] = g
    study = {
        "finger": yaml.safe_load((config_dir() / "finger.yaml").read_text())["finger"],
        "grasps": grasps,
        "designs": {
            "naive_2n": {"routing": NAIVE_2N.tolist(), "pulleys": "L", "tension_sum_n": 60.0}
        },
    }
    path = directory / "large_study.yaml"
    path.write_text(yaml.safe_dump(study, sort_keys=False))
    return path


def every_routing() -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    for family in ("N+1", "N+2", "2N"):
        for S in enumerate_routings(family)[: 2 if QUICK else None]:
            out.append(
                (moment_arm_matrix(S, LARGE_PULLEY_M), np.full(S.shape[1], 60.0 / S.shape[1]))
            )
    return out  # fmt: skip


def evaluate_all(fitness, designs) -> list[float]:
    return [fitness(R, F) for R, F in designs]


def rate(fitness, designs, passes: int, pool=None) -> float:
    """Evaluations per second over ``passes`` passes of ``designs``, in this process or
    split in two halves over a warm two-process pool."""
    work = designs * passes
    t0 = time.perf_counter()
    if pool is None:
        evaluate_all(fitness, work)
    else:
        half = len(work) // 2
        list(pool.map(functools.partial(evaluate_all, fitness), [work[:half], work[half:]]))
    return len(work) / (time.perf_counter() - t0)


def large_study(repeats: int, seed: int, passes: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        study = load_study(large_study_file(Path(tmp), seed))
    designs = every_routing()
    fitness, reference = StudyFitness(study), ReferenceFitness(study)
    new_values = np.array(evaluate_all(fitness, designs))
    ref_values = np.array(evaluate_all(reference, designs))
    diff = np.max(np.abs(new_values - ref_values) / np.maximum(np.abs(ref_values), 1e-12))
    print(
        f"\nlarger study: {len(study.grasps)} grasps with 16-face pyramids (seed {seed}), "
        f"{len(designs)} routings; largest relative difference to the previous pipeline "
        f"{diff:.1e}; eval/s (min / median / max over {repeats} repeats)"
    )
    rates = {k: [] for k in ("new1", "new2", "old1", "old2")}
    with ProcessPoolExecutor(max_workers=2) as pool:
        for f in (fitness, reference):  # warm the workers: imports, the fitness unpickled
            list(pool.map(functools.partial(evaluate_all, f), [designs[:2], designs[2:4]]))
        for _ in range(repeats):
            rates["new1"].append(rate(fitness, designs, passes))
            rates["new2"].append(rate(fitness, designs, passes, pool))
            rates["old1"].append(rate(reference, designs, 1))
            rates["old2"].append(rate(reference, designs, 1, pool))
    for label, a, b in (("one core ", "new1", "old1"), ("two cores", "new2", "old2")):
        print(
            f"  {label}: prepared {spread(rates[a])}, previous {spread(rates[b])},"
            f" ratio x{np.median(rates[a]) / np.median(rates[b]):.1f}"
        )
    for label, a, b in (("one core", "new1", "old1"), ("two cores", "new2", "old2")):
        RESULTS.add(
            f"larger study ({len(study.grasps)} grasps, 16-face pyramids, {len(designs)}"
            f" routings), {label}", "eval/s", rates[a], baseline=rates[b],
            baseline_label="previous pipeline",
        )  # fmt: skip
    gain = np.median(rates["new2"]) / np.median(rates["new1"])
    print(
        f"  two cores / one core: prepared x{gain:.2f}; {parallel_check(where=' (larger study)')}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_option(parser)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-study", action="store_true", help="no whole-study runs")
    parser.add_argument("--skip-pulleys", action="store_true", help="no pulley-search scaling")
    parser.add_argument("--large", action="store_true", help="the six-grasp study's rates")
    parser.add_argument("--seed", type=int, default=0, help="of the six grasps' variants")
    parser.add_argument("--passes", type=int, default=4, help="passes over the routings")
    parser.add_argument(
        "--quick", action="store_true", help="seconds: 1 repeat of the smallest runs, --large too"
    )
    if "--quick" in sys.argv[1:]:
        parser.set_defaults(repeats=1, large=True, passes=1)
    args = parser.parse_args()
    global QUICK
    QUICK = args.quick
    if not args.skip_study:
        whole_study(args.repeats)
    if not args.skip_pulleys:
        pulley_scaling(args.repeats)
    if args.large:
        large_study(args.repeats, args.seed, args.passes)
    RESULTS.write(args.json_out)


if __name__ == "__main__":
    main()

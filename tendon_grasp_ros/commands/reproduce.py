"""`tendon-grasp reproduce`: the paper's computational study, resumable, with figures."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from tendon_grasp_ros.design.optimization import (
    FAMILIES,
    NAIVE,
    OptimizationSettings,
    ResultsFile,
    design_targets,
    evaluate_routings,
    markdown_table,
    optimize_design,
    study_fingerprint,
    summary_rows,
)
from tendon_grasp_ros.design.optimization_plots import write_figures
from tendon_grasp_ros.design.rig_losses import load_losses
from tendon_grasp_ros.design.study import StudyFitness, load_study
from tendon_grasp_ros.theory.routing_enumeration import enumerate_routings


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "reproduce",
        help="the paper's design study: all routings, pulley search, tension MCMC, figures",
        description="Fitness of every realizable routing (large pulleys, even tensions), then "
        "the best routing of each family and the naive 2N design through the pulley-size "
        "search and the tension MCMC. Writes results.json, designs.md and PNG figures. "
        "Interrupt with Ctrl-C at any time; rerun with the same --out to resume.",
    )
    p.add_argument("--out", default="results/reproduce", help="output directory")
    p.add_argument("--seed", type=int, default=0, help="seed of the tension MCMC")
    p.add_argument("--scheduler", help="Dask scheduler address for the pulley searches")
    p.add_argument("--workers", type=int, help="local processes (default: all cores)")
    p.add_argument("--study", help="study YAML (default: the package's study.yaml)")
    p.add_argument(
        "--losses",
        help="a rig's measured losses (`calibrate --out`): every design is judged as that"
        " rig builds it",
    )
    p.add_argument("--criterion", default="exact", help="routing null-space criterion")
    p.add_argument("--mcmc-steps", type=int, default=OptimizationSettings.mcmc_max_steps)
    p.add_argument(
        "--mcmc-patience",
        type=int,
        default=OptimizationSettings.mcmc_max_rejections,
        help="stop the MCMC after this many rejected steps in a row",
    )
    p.add_argument(
        "--families",
        nargs="+",
        choices=list(FAMILIES),
        default=list(FAMILIES),
        help="routing families to optimize (all are evaluated)",
    )
    p.add_argument("--no-naive", action="store_true", help="skip the naive 2N design")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def _bar(total: int, desc: str, enabled: bool):
    from tqdm import tqdm

    return tqdm(
        total=total,
        desc=desc,
        unit="eval",
        disable=not enabled,
        dynamic_ncols=True,
        file=sys.stderr,
    )


def _setter(bar):
    """Progress callback for a count of evaluations done so far (not an increment)."""

    def update(done: int) -> None:
        bar.n = done
        bar.refresh()

    return update


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _point_problem(entry, where: str) -> str | None:
    """What is wrong with one stored evaluation (``fitness`` and ``qualities``), or None."""
    if not isinstance(entry, dict):
        return f"{where} is not an object"
    if not _finite(entry.get("fitness")):
        return f"{where} has no finite fitness ({entry.get('fitness')!r})"
    q = entry.get("qualities")
    if not isinstance(q, dict) or not all(_finite(v) for v in q.values()):
        return f"{where} has no finite qualities"
    return None


def results_problems(path: Path) -> list[str]:
    """What makes a ``results.json`` one a study cannot resume from: not JSON, not the
    file's layout, or a stored evaluation that is not a finite number (a resumed study
    would rank designs by it and report it as found). Empty for a file that is sound, or
    none."""
    if not path.exists():
        return []
    try:
        data = json.loads(path.read_text(), parse_constant=lambda c: float("nan"))
    except (OSError, UnicodeDecodeError, ValueError) as err:
        return [f"not JSON ({err})"]
    if not isinstance(data, dict):
        return ["not a JSON object"]
    problems = []
    for key in ("fingerprint", "routings", "designs"):
        if not isinstance(data.get(key), dict):
            problems.append(f"no {key} object")
    if problems:
        return problems
    for family, fam in data["routings"].items():
        if not isinstance(fam, dict):
            problems.append(f"routings of {family} are not an object")
            continue
        for key, entry in fam.items():
            problem = _point_problem(entry, f"routing {key} of {family}")
            if problem:
                problems.append(problem)
    for name, entry in data["designs"].items():
        if not isinstance(entry, dict):
            problems.append(f"design {name} is not an object")
            continue
        for stage in ("initial", "pulley", "mcmc"):
            if stage in entry:
                problem = _point_problem(entry[stage], f"design {name}'s {stage}")
                if problem:
                    problems.append(problem)
    return problems


def run(args: argparse.Namespace) -> int:
    """The study, resumed from ``--out``; a results file it cannot trust is refused, and
    an error of the study is said in one line (status 1), never a traceback."""
    problems = results_problems(Path(args.out) / "results.json")
    if problems:
        shown = "; ".join(problems[:3]) + (
            f"; and {len(problems) - 3} more" if len(problems) > 3 else ""
        )
        print(
            f"tendon-grasp reproduce: {Path(args.out) / 'results.json'} cannot be resumed"
            f" from: {shown}; use another --out directory, or delete the file to start again",
            file=sys.stderr,
        )
        return 1
    try:
        return _run(args)
    except (ValueError, FileNotFoundError):
        raise  # the command line's one-line error (status 2)
    except Exception as err:  # an error of the study: finished work is kept
        print(
            f"tendon-grasp reproduce: error: {type(err).__name__}: {err}; finished work is"
            f" kept in {Path(args.out) / 'results.json'}",
            file=sys.stderr,
        )
        return 1


def _run(args: argparse.Namespace) -> int:
    study = load_study(args.study)
    settings = OptimizationSettings(
        seed=args.seed,
        criterion=args.criterion,
        mcmc_max_steps=args.mcmc_steps,
        mcmc_max_rejections=args.mcmc_patience,
    )
    out = Path(args.out)
    losses = load_losses(args.losses) if args.losses else None
    results = ResultsFile(out, study_fingerprint(study, settings, losses))
    fitness = StudyFitness(study, losses)
    show = not args.no_progress
    t0 = time.perf_counter()
    try:
        total = sum(len(enumerate_routings(f, settings.criterion)) for f in FAMILIES)
        with _bar(total, "routings", show) as bar:
            evaluate_routings(fitness, results, settings, bar.update)
        targets = design_targets(results, args.families, not args.no_naive)
        for name, signs in targets.items():
            k = int((signs != 0).sum())
            with _bar(2**k, f"{name}: pulleys", show) as bar:
                with _bar(settings.mcmc_max_steps + 1, f"{name}: tensions", show) as bar2:
                    optimize_design(
                        name,
                        signs,
                        fitness,
                        results,
                        settings,
                        args.workers,
                        args.scheduler,
                        _setter(bar),
                        bar2.update,
                    )
    except KeyboardInterrupt:
        print(
            f"interrupted: finished work is kept in {results.path}; rerun with "
            f"--out {out} to resume",
            file=sys.stderr,
        )
        return 130
    rows = summary_rows(results)
    bad = [
        r["design"]
        for r in rows
        if not all(_finite(r[k]) for k in ("fitness_initial", "fitness_pulleys", "fitness_final"))
    ]
    if bad:
        print(
            f"tendon-grasp reproduce: designs {bad} have a fitness that is not a finite number;"
            " no table or figure is written from them",
            file=sys.stderr,
        )
        return 1
    table = markdown_table(rows)
    (out / "designs.md").write_text("# Optimized designs\n\n" + table)
    figures = write_figures(results.path, out, NAIVE)
    counts = {f: len(v) for f, v in results.data["routings"].items()}
    print(f"routings evaluated: {counts} ({sum(counts.values())} in all)")
    print(table)
    print(f"wrote {results.path}, {out / 'designs.md'}, " + ", ".join(str(p) for p in figures))
    print(f"wall time {time.perf_counter() - t0:.1f} s")
    return 0

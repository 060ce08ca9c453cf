"""The seed paper's design optimization (Sec. 2.3, 3.1): a resumable computational study.

1. Fitness of every realizable routing with large pulleys and even tensions (60 N per
   finger) in the study's grasps.
2. The best routing of each family, plus the naive 2N design, through the pulley-size
   search (Sec. 2.3.1) and then the tension MCMC (Sec. 2.3.2).

Results accumulate in ``results.json`` in the output directory, rewritten atomically after
every finished unit of work, so an interrupted study keeps what finished and a rerun with
the same directory resumes where it stopped.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tendon_grasp_ros import __version__
from tendon_grasp_ros.design.rig_losses import RigLosses
from tendon_grasp_ros.design.study import Study, StudyFitness
from tendon_grasp_ros.theory.pulley_search import (
    TENSION_SUM_N,
    first_best,
    search_pulley_sizes,
)
from tendon_grasp_ros.theory.routing_enumeration import BASE_PATTERNS, NAIVE_2N, enumerate_routings
from tendon_grasp_ros.theory.tendons import LARGE_PULLEY_M, SMALL_PULLEY_M, moment_arm_matrix
from tendon_grasp_ros.theory.tension_search import search_tension_distribution

FAMILIES = tuple(BASE_PATTERNS)
NAIVE = "naive 2N"


@dataclass(frozen=True)
class OptimizationSettings:
    """What makes two runs of the study comparable (stored with the results)."""

    seed: int = 0
    criterion: str = "exact"
    tension_sum_n: float = TENSION_SUM_N
    mcmc_max_steps: int = 600
    mcmc_max_rejections: int = 150

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


class ResultsFile:
    """``results.json`` of a study directory, saved atomically after every change."""

    def __init__(self, out_dir: Path, fingerprint: dict[str, Any]) -> None:
        self.path = out_dir / "results.json"
        out_dir.mkdir(parents=True, exist_ok=True)
        if self.path.exists():
            data = json.loads(self.path.read_text())
            if data.get("fingerprint") != fingerprint:
                raise ValueError(
                    f"{self.path} holds a study with other settings or another study file;"
                    " use another --out directory, or delete the file to start again"
                )
            self.data = data
        else:
            self.data = {
                "fingerprint": fingerprint,
                "version": __version__,
                "routings": {},
                "designs": {},
            }
            self.save()

    def save(self) -> None:
        tmp = self.path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(self.data, indent=1))
        os.replace(tmp, self.path)


def study_fingerprint(
    study: Study, settings: OptimizationSettings, losses: RigLosses | None = None
) -> dict[str, Any]:
    """What a results file was computed from: the settings, the study, the rig's losses."""
    raw = json.dumps(_jsonable(study.raw), sort_keys=True, default=str)
    out = {"settings": settings.as_dict(), "study": hashlib.sha256(raw.encode()).hexdigest()[:16]}
    if losses is not None:
        text = losses.to_yaml()
        out["losses"] = hashlib.sha256(text.encode()).hexdigest()[:16]
    return out


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj


def routing_key(S: np.ndarray) -> str:
    return json.dumps(np.asarray(S, dtype=int).tolist())


def even_tensions(n: int, total_n: float) -> np.ndarray:
    return np.full(n, total_n / n)


def evaluate_routings(
    fitness: StudyFitness,
    results: ResultsFile,
    settings: OptimizationSettings,
    progress: Callable[[int], None] | None = None,
) -> None:
    """Stage 1: every realizable routing, large pulleys, even tensions."""
    store = results.data["routings"]
    for family in FAMILIES:
        fam = store.setdefault(family, {})
        for S in enumerate_routings(family, settings.criterion):
            key = routing_key(S)
            if key not in fam:
                R = moment_arm_matrix(S, LARGE_PULLEY_M)
                q = fitness.qualities(R, even_tensions(S.shape[1], settings.tension_sum_n))
                fam[key] = {"qualities": q, "fitness": float(sum(q.values()))}
            if progress:
                progress(1)
        results.save()


def best_routings(results: ResultsFile) -> dict[str, np.ndarray]:
    """The best routing of each family (first of equals in enumeration order; fitness
    values within :data:`TIE_RTOL` of the best are equal)."""
    out = {}
    for family, fam in results.data["routings"].items():
        keys = list(fam)
        key = keys[first_best([fam[k]["fitness"] for k in keys])]
        out[family] = np.array(json.loads(key))
    return out


def optimize_design(
    name: str,
    signs: np.ndarray,
    fitness: StudyFitness,
    results: ResultsFile,
    settings: OptimizationSettings,
    workers: int | None,
    scheduler: str | None,
    pulley_progress: Callable[[int], None] | None = None,
    mcmc_progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Stage 2 for one design: pulley-size search, then tension MCMC, each saved when done."""
    entry = results.data["designs"].setdefault(name, {"routing": signs.tolist()})
    n = signs.shape[1]
    F_even = even_tensions(n, settings.tension_sum_n)
    if "initial" not in entry:
        R0 = moment_arm_matrix(signs, LARGE_PULLEY_M)
        entry["initial"] = _point(fitness, R0, F_even)
        results.save()
    if "pulley" not in entry:
        res = search_pulley_sizes(
            signs, fitness, F_even, workers=workers, scheduler=scheduler, progress=pulley_progress
        )
        entry["pulley"] = {
            "best_mask": int(res.best_mask),
            "radii_m": res.best_radii_m.tolist(),
            "small_count": int(np.sum(np.isclose(res.best_radii_m, SMALL_PULLEY_M))),
            "evaluations": int(res.fitness.size),
            "fitness_all": res.fitness.tolist(),
            **_point(fitness, res.best_moment_arms_m, F_even),
        }
        results.save()
    elif pulley_progress:
        pulley_progress(entry["pulley"]["evaluations"])
    if "mcmc" not in entry:
        R = moment_arm_matrix(signs, np.array(entry["pulley"]["radii_m"]))
        counted = _Counting(fitness, mcmc_progress)
        res = search_tension_distribution(
            counted,
            R,
            settings.tension_sum_n,
            seed=settings.seed,
            max_steps=settings.mcmc_max_steps,
            max_rejections=settings.mcmc_max_rejections,
        )
        entry["mcmc"] = {
            "max_tensions_n": res.max_tensions_n.tolist(),
            "stop_reason": res.stop_reason,
            "steps": int(res.proposal_fitness.size),
            "chain_n": res.chain_n.tolist(),
            "chain_fitness": res.chain_fitness.tolist(),
            "chain_qualities": [fitness.qualities(R, F) for F in res.chain_n],
            "proposal_fitness": res.proposal_fitness.tolist(),
            "accepted": res.accepted.astype(bool).tolist(),
            **_point(fitness, R, res.max_tensions_n),
        }
        results.save()
    return entry


class _Counting:
    """A fitness that reports every call (for a progress bar); in-process only."""

    def __init__(self, fitness: StudyFitness, progress: Callable[[int], None] | None) -> None:
        self.fitness, self.progress = fitness, progress

    def __call__(self, R: np.ndarray, F: np.ndarray) -> float:
        if self.progress:
            self.progress(1)
        return self.fitness(R, F)


def _point(fitness: StudyFitness, R: np.ndarray, F: np.ndarray) -> dict[str, Any]:
    q = fitness.qualities(R, F)
    return {
        "qualities": q,
        "fitness": float(sum(q.values())),
        "max_tensions_n": np.asarray(F).tolist(),
    }


def design_targets(
    results: ResultsFile, families: list[str] | tuple[str, ...] = FAMILIES, naive: bool = True
) -> dict[str, np.ndarray]:
    """The four designs of Sec. 2.3.1: best N+1, N+2, 2N, and the naive 2N."""
    best = best_routings(results)
    targets = {f"best {family}": best[family] for family in families}
    if naive:
        targets[NAIVE] = NAIVE_2N.copy()
    return targets


def summary_rows(results: ResultsFile) -> list[dict[str, Any]]:
    """One row per optimized design: before / after fitness and the final design."""
    rows = []
    for name, e in results.data["designs"].items():
        if "mcmc" not in e:
            continue
        before, after = e["initial"]["fitness"], e["mcmc"]["fitness"]
        rows.append(
            {
                "design": name,
                "routing": e["routing"],
                "pulleys": [
                    [
                        "S" if np.isclose(r, SMALL_PULLEY_M) else ("L" if r > 0 else "-")
                        for r in row
                    ]
                    for row in e["pulley"]["radii_m"]
                ],
                "max_tensions_n": e["mcmc"]["max_tensions_n"],
                "fitness_initial": before,
                "fitness_pulleys": e["pulley"]["fitness"],
                "fitness_final": after,
                "improvement_pct": 100.0 * (after - before) / before
                if before > 0
                else float("inf"),
            }
        )
    return rows


def markdown_table(rows: list[dict[str, Any]]) -> str:
    head = (
        "| design | routing (rows: joints) | pulleys | max tensions (N) | fitness before (N)"
        " | after pulleys (N) | after tensions (N) | improvement |\n"
        "|---|---|---|---|---|---|---|---|\n"
    )
    body = ""
    for r in rows:
        routing = "<br>".join(
            " ".join(f"{v:+d}" if v else " 0" for v in row) for row in r["routing"]
        )
        pulleys = "<br>".join(" ".join(row) for row in r["pulleys"])
        tensions = ", ".join(f"{t:.1f}" for t in r["max_tensions_n"])
        body += (
            f"| {r['design']} | `{routing}` | `{pulleys}` | {tensions} |"
            f" {r['fitness_initial']:.4f} | {r['fitness_pulleys']:.4f} |"
            f" {r['fitness_final']:.4f} | {r['improvement_pct']:+.0f} % |\n"
        )
    return head + body

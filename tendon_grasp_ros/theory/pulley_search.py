"""Exhaustive pulley-size search for one routing (seed paper Sec. 2.3.1).

Every moment arm of a routing :math:`S` (one per nonzero entry, :math:`k` in all) takes a
large (8 mm) or a small (4.4 mm) pulley, so there are :math:`2^k` moment-arm matrices
:math:`R_b = S \\circ r_b` (512, 2048 and 4096 for the N+1, N+2 and 2N patterns). The
search evaluates ``fitness(R_b, F_max)`` for all of them and keeps the best.

Bit order: assignment ``b`` gives the ``i``-th nonzero entry of ``S`` in row-major order
(``numpy.flatnonzero(S)[i]``) the small pulley when bit ``i`` of ``b`` is set
(``(b >> i) & 1 == 1``) and the large one when it is clear; ``b = 0`` is all large.

Evaluations run in chunks of consecutive ``b`` on a local process pool, in-process
(``workers=1``) or on a Dask distributed scheduler; every backend computes the same
values in the same order, so results are identical.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass

import numpy as np

from tendon_grasp_ros.theory.tendons import LARGE_PULLEY_M, SMALL_PULLEY_M, moment_arm_matrix

#: Sum of maximal tendon tensions per finger (seed paper Sec. 2.2), N.
TENSION_SUM_N = 60.0
#: Chunks per worker: enough for load balance and progress, few enough for low overhead.
CHUNKS_PER_WORKER = 8
#: Fitness values this close (relative to the largest) are equal: a symmetric routing has
#: assignments of one fitness that differ only in the last bits of its computation.
TIE_RTOL = 1e-9
#: Seconds to wait for a Dask scheduler to answer.
DASK_CONNECT_TIMEOUT_S = 30.0

Fitness = Callable[[np.ndarray, np.ndarray], float]


@dataclass(frozen=True)
class PulleySearchResult:
    """All fitness values of a pulley-size search and its best design.

    ``fitness[b]`` belongs to assignment bitmask ``b`` (see the module docstring); the best
    is the first maximum (the lowest ``b`` among ties: values within :data:`TIE_RTOL` of
    the maximum, so that rounding never decides between designs of equal fitness).
    """

    signs: np.ndarray
    max_tensions_n: np.ndarray
    fitness: np.ndarray
    best_mask: int
    best_radii_m: np.ndarray
    best_moment_arms_m: np.ndarray
    best_fitness: float


def first_best(values: np.ndarray) -> int:
    """Index of the first value within :data:`TIE_RTOL` of the largest."""
    values = np.asarray(values, dtype=float)
    top = float(np.max(values))
    return int(np.argmax(values >= top - TIE_RTOL * abs(top)))


def pulley_radii(signs: np.ndarray, mask: int) -> np.ndarray:
    """Radius matrix (m) of assignment ``mask``: zero where ``signs`` is zero."""
    S = np.asarray(signs)
    idx = np.flatnonzero(S)
    if not 0 <= mask < 2**idx.size:
        raise ValueError(f"assignment {mask} outside [0, {2**idx.size}) for {idx.size} arms")
    small = (mask >> np.arange(idx.size)) & 1
    r = np.zeros(S.size)
    r[idx] = np.where(small == 1, SMALL_PULLEY_M, LARGE_PULLEY_M)
    return r.reshape(S.shape)


def evaluate_assignments(
    signs: np.ndarray, fitness: Fitness, max_tensions_n: np.ndarray, start: int, stop: int
) -> np.ndarray:
    """Fitness of assignments ``start, ..., stop - 1`` (one chunk; runs in any backend)."""
    values = np.empty(stop - start)
    for i, mask in enumerate(range(start, stop)):
        R = moment_arm_matrix(signs, pulley_radii(signs, mask))
        values[i] = float(fitness(R, max_tensions_n))
    return values


def _chunks(total: int, n_workers: int, chunk_size: int | None) -> list[tuple[int, int]]:
    size = max(1, chunk_size or math.ceil(total / (n_workers * CHUNKS_PER_WORKER)))
    return [(a, min(a + size, total)) for a in range(0, total, size)]


def _run_serial(args, total, chunk_size, progress):
    done = {}
    for a, b in _chunks(total, 1, chunk_size):
        done[(a, b)] = evaluate_assignments(*args, a, b)
        if progress is not None:
            progress(b)
    return done


def _run_pool(args, total, workers, chunk_size, progress):
    done = {}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {
            pool.submit(evaluate_assignments, *args, a, b): (a, b)
            for a, b in _chunks(total, workers, chunk_size)
        }
        for fut in as_completed(futures):
            done[futures[fut]] = fut.result()
            if progress is not None:
                progress(sum(b - a for a, b in done))
    return done


def _run_dask(address, args, total, chunk_size, progress):
    from dask.distributed import Client
    from dask.distributed import as_completed as dask_as_completed

    done = {}
    with Client(address, timeout=DASK_CONNECT_TIMEOUT_S) as client:
        n_threads = max(1, sum(client.nthreads().values()))
        futures = {
            client.submit(evaluate_assignments, *args, a, b, pure=False): (a, b)
            for a, b in _chunks(total, n_threads, chunk_size)
        }
        for fut in dask_as_completed(list(futures)):
            done[futures[fut]] = fut.result()
            if progress is not None:
                progress(sum(b - a for a, b in done))
    return done


def search_pulley_sizes(
    signs: np.ndarray,
    fitness: Fitness,
    max_tensions_n: np.ndarray | None = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    chunk_size: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> PulleySearchResult:
    """Evaluate ``fitness`` for all :math:`2^k` large/small pulley assignments of ``signs``.

    Parameters
    ----------
    signs
        Routing sign matrix :math:`S` (joints x tendons).
    fitness
        Picklable ``fitness(R, max_tensions_n) -> float`` (a module-level function or a
        ``functools.partial`` of one); larger is better.
    max_tensions_n
        Maximal tendon tensions :math:`F_{max}` (N); default equal shares of 60 N.
    workers
        Local processes (default: all cores); ``1`` evaluates in this process.
    scheduler
        Address of a Dask distributed scheduler (``"tcp://host:port"``); overrides
        ``workers``.
    chunk_size
        Assignments per task (default: :data:`CHUNKS_PER_WORKER` tasks per worker).
    progress
        Called with the number of evaluations done after each chunk.
    """
    S = np.asarray(signs)
    moment_arm_matrix(S)  # validates the sign matrix
    total = 2 ** int(np.count_nonzero(S))
    if max_tensions_n is None:
        F = np.full(S.shape[1], TENSION_SUM_N / S.shape[1])
    else:
        F = np.asarray(max_tensions_n, dtype=float)
    if F.shape != (S.shape[1],) or np.any(F < 0):
        raise ValueError(f"need {S.shape[1]} non-negative max tensions, got {F.tolist()}")
    n_workers = (os.cpu_count() or 1) if workers is None else int(workers)
    if n_workers < 1:
        raise ValueError(f"workers must be at least 1, got {n_workers}")

    args = (S, fitness, F)
    if scheduler is not None:
        done = _run_dask(scheduler, args, total, chunk_size, progress)
    elif n_workers == 1:
        done = _run_serial(args, total, chunk_size, progress)
    else:
        done = _run_pool(args, total, n_workers, chunk_size, progress)

    values = np.concatenate([done[c] for c in sorted(done)])
    if np.isnan(values).any():
        raise ValueError(f"fitness returned NaN for {int(np.isnan(values).sum())} assignments")
    best = first_best(values)
    radii = pulley_radii(S, best)
    return PulleySearchResult(
        signs=S.copy(),
        max_tensions_n=F.copy(),
        fitness=values,
        best_mask=best,
        best_radii_m=radii,
        best_moment_arms_m=moment_arm_matrix(S, radii),
        best_fitness=float(values[best]),
    )

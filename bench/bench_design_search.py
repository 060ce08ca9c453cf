"""Throughput of the exhaustive pulley-size search (evaluations per second).

Runs :func:`search_pulley_sizes` on one routing (the naive 2N, 4096 evaluations, by
default) with a synthetic fitness that spins for a set time per call, for each worker
count, and prints evaluations/s and the speed-up over one worker. ``--fitness
module:function`` swaps in any picklable ``fitness(R, max_tensions_n) -> float``.

    python bench/bench_design_search.py --cost-ms 0.5 --workers 1 2 [--json FILE]
    python bench/bench_design_search.py --quick
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import importlib
import os
import sys
import time

import numpy as np
from results import Results, add_option

from tendon_grasp_ros.theory.pulley_search import search_pulley_sizes
from tendon_grasp_ros.theory.routing_enumeration import NAIVE_2N, enumerate_routings


def synthetic_fitness(R: np.ndarray, max_tensions_n: np.ndarray, cost_s: float) -> float:
    """Busy for ``cost_s`` seconds, then a cheap value that depends on both arguments."""
    deadline = time.perf_counter() + cost_s
    while time.perf_counter() < deadline:
        pass
    return float(np.abs(R @ max_tensions_n).min() - np.abs(R).sum())


def _load_fitness(spec: str | None, cost_s: float):
    if spec is None:
        return functools.partial(synthetic_fitness, cost_s=cost_s)
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


def _routing(name: str) -> np.ndarray:
    if name == "naive-2N":
        return NAIVE_2N
    return enumerate_routings(name)[0]  # first routing of a family: N+1, N+2 or 2N


def main(argv: list[str] | None = None) -> int:
    results = Results(__file__, None if argv is None else [__file__, *argv])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_option(parser)
    parser.add_argument("--routing", default="naive-2N", help="naive-2N, N+1, N+2 or 2N")
    parser.add_argument("--cost-ms", type=float, default=0.5, help="synthetic cost per call")
    parser.add_argument("--fitness", help="module:function to benchmark instead")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--chunk-size", type=int, default=None)
    parser.add_argument("--scheduler", help="also time a Dask scheduler at this address")
    parser.add_argument(
        "--local-dask", type=int, metavar="N", help="also time a loopback Dask LocalCluster"
    )
    parser.add_argument("--progress", action="store_true", help="show a tqdm bar")
    parser.add_argument(
        "--quick", action="store_true", help="seconds: the N+1 routing (512), 0.05 ms a call"
    )
    if "--quick" in (sys.argv[1:] if argv is None else argv):
        parser.set_defaults(routing="N+1", cost_ms=0.05)
    args = parser.parse_args(argv)

    S = _routing(args.routing)
    fitness = _load_fitness(args.fitness, args.cost_ms * 1e-3)
    total = 2 ** int(np.count_nonzero(S))
    print(f"routing {args.routing}: {total} evaluations, {os.cpu_count()} cores")
    backends = [(f"pool x{w}" if w > 1 else "serial", {"workers": w}) for w in args.workers]
    if args.scheduler:
        backends.append((f"dask {args.scheduler}", {"scheduler": args.scheduler}))
    with contextlib.ExitStack() as stack:
        if args.local_dask:
            from dask.distributed import LocalCluster

            cluster = stack.enter_context(
                LocalCluster(
                    n_workers=args.local_dask,
                    threads_per_worker=1,
                    host="127.0.0.1",
                    dashboard_address=None,
                )
            )
            label = f"dask local x{args.local_dask}"
            backends.append((label, {"scheduler": cluster.scheduler_address}))
        _time_backends(S, fitness, total, backends, args, results)
    results.write(args.json_out)
    return 0


def _time_backends(S, fitness, total, backends, args, results) -> None:
    baseline = None
    for label, kwargs in backends:
        bar = None
        if args.progress:
            from tqdm import tqdm

            bar = tqdm(total=total, desc=label, leave=False)
            kwargs["progress"] = lambda done, bar=bar: bar.update(done - bar.n)
        start = time.perf_counter()
        result = search_pulley_sizes(S, fitness, chunk_size=args.chunk_size, **kwargs)
        elapsed = time.perf_counter() - start
        if bar is not None:
            bar.close()
        rate = total / elapsed
        cost = f"{args.cost_ms:g} ms synthetic fitness" if args.fitness is None else args.fitness
        results.add(
            f"pulley search, {args.routing} ({total} evaluations, {cost}), {label}",
            "eval/s", rate, baseline=baseline, baseline_label=baseline and "serial",
        )  # fmt: skip
        baseline = baseline or rate
        print(
            f"{label:>24}: {elapsed:7.3f} s  {rate:10.1f} eval/s  x{rate / baseline:4.2f}"
            f"  best mask {result.best_mask}"
        )


if __name__ == "__main__":
    raise SystemExit(main())

"""Processes that each spin a core, the load the benchmarks measure beside ("--busy N").

Imported by the benchmark scripts, which run from this folder (``python bench/NAME.py``)."""

from __future__ import annotations

import contextlib
import subprocess
import sys
from collections.abc import Iterator

SPIN = "while True: pass"


@contextlib.contextmanager
def busy_processes(count: int) -> Iterator[list[subprocess.Popen]]:
    """Start ``count`` interpreters spinning a core each; on leaving, stop them by their pids
    (only those started here) and reap them."""
    procs = [subprocess.Popen([sys.executable, "-c", SPIN]) for _ in range(count)]
    try:
        yield procs
    finally:
        for p in procs:
            p.kill()
            p.wait()

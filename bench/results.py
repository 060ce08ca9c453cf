"""The figures of a benchmark, machine-readable: what ``--json FILE`` writes.

Every ``bench_*.py`` takes ``--json FILE`` (:func:`add_option`), makes a :class:`Results`
when it starts (the machine's load is read then), adds each figure it prints with
:meth:`Results.add` and writes them at its end (:meth:`Results.write`). The file:

``bench``
    the script's name (``bench_fitness.py``);
``command``
    the command as run (``python bench/bench_fitness.py --json ...``);
``date``
    when it started, UTC, ISO 8601;
``machine``
    ``nproc`` (the cores this process may use), ``cpu`` (the model of ``/proc/cpuinfo``)
    and ``load`` (the 1, 5 and 15 minute load averages when it started);
``figures``
    one per figure: ``name``, ``unit``, ``min``, ``median``, ``max`` and ``runs`` (over the
    repeats of a bench that repeats; a single run gives ``runs`` 1 and one value thrice),
    ``baseline`` (the comparison the bench measures in the same run: ``label``, ``min``,
    ``median``, ``max``; or null) and ``target`` (text, or null).

``bench/tabulate.py`` makes ``docs/benchmarks.md`` of the files in ``bench/results/``. A file
written by hand from figures of an older text carries ``source`` instead of a measurement's
certainty: ``median`` may be null where that text gives only a range.
"""

from __future__ import annotations

import json
import os
import shlex
import statistics
import sys
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Significant digits kept in the file (more than any bench resolves).
DIGITS = 6


def add_option(parser) -> None:
    """``--json FILE`` on a bench's argument parser."""
    parser.add_argument(
        "--json",
        metavar="FILE",
        dest="json_out",
        help="also write the figures to FILE as JSON (bench/results.py; bench/tabulate.py"
        " makes docs/benchmarks.md of bench/results/)",
    )


def json_path(argv: list[str] | None = None) -> str | None:
    """The ``--json FILE`` of ``argv`` (default ``sys.argv``), for a bench that parses its
    arguments where it cannot return them."""
    argv = sys.argv[1:] if argv is None else argv
    for k, arg in enumerate(argv):
        if arg == "--json" and k + 1 < len(argv):
            return argv[k + 1]
        if arg.startswith("--json="):
            return arg.split("=", 1)[1]
    return None


def command(argv: list[str] | None = None) -> str:
    """The command as run, its script named from the repository's root."""
    argv = list(sys.argv if argv is None else argv)
    script = Path(argv[0]).resolve()
    if script.is_relative_to(ROOT):
        argv[0] = script.relative_to(ROOT).as_posix()
    return shlex.join(["python", *argv])


def cpu_model() -> str | None:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return None
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() in ("model name", "Model", "cpu model"):
            return value.strip()
    return None


def machine() -> dict:
    try:
        nproc = len(os.sched_getaffinity(0))
    except AttributeError:  # (not Linux)
        nproc = os.cpu_count()
    return {
        "nproc": nproc,
        "cpu": cpu_model(),
        "load": [round(x, 2) for x in os.getloadavg()],
    }


def _num(x) -> float | None:
    if x is None:
        return None
    x = float(x)
    if x != x or x in (float("inf"), float("-inf")):
        return None  # JSON has no NaN: a figure not measured
    return float(f"{x:.{DIGITS}g}")


def spread(values) -> dict:
    """``min``, ``median``, ``max`` and ``runs`` of one value or a list of them."""
    if isinstance(values, (int, float)):
        values = [values]
    v = [float(x) for x in values if x is not None and float(x) == float(x)]
    if not v:
        return {"min": None, "median": None, "max": None, "runs": 0}
    return {
        "min": _num(min(v)),
        "median": _num(statistics.median(v)),
        "max": _num(max(v)),
        "runs": len(v),
    }


class Results:
    """The figures of one run of a bench (see the module's docstring)."""

    def __init__(self, bench_file: str, argv: list[str] | None = None) -> None:
        self.bench = Path(bench_file).name
        self.command = command(argv)
        self.date = datetime.now(UTC).replace(microsecond=0).isoformat()
        self.machine = machine()
        self.figures: list[dict] = []

    def add(
        self,
        name: str,
        unit: str,
        values,
        *,
        baseline=None,
        baseline_label: str | None = None,
        target: str | None = None,
    ) -> None:
        """A figure: ``values`` one value or one per repeat; ``baseline`` likewise (the
        comparison measured in the same run, ``baseline_label`` saying what it is)."""
        figure = {"name": name, "unit": unit, **spread(values)}
        if baseline is not None:
            b = spread(baseline)
            del b["runs"]
            figure["baseline"] = {"label": baseline_label, **b}
        else:
            figure["baseline"] = None
        figure["target"] = target
        self.figures.append(figure)

    def as_dict(self) -> dict:
        return {
            "bench": self.bench,
            "command": self.command,
            "date": self.date,
            "machine": self.machine,
            "figures": self.figures,
        }

    def write(self, path: str | os.PathLike | None) -> None:
        """The file (nothing without a path: the bench ran without ``--json``)."""
        if not path:
            return
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.as_dict(), indent=1, ensure_ascii=False) + "\n")

"""Make ``docs/benchmarks.md`` of the benchmarks' result files (``bench/results/*.json``).

Each result file is what a bench writes with ``--json FILE`` (``bench/results.py`` describes
its fields). The page is one table, a row per figure, benches in the order of their names.
``test/project/test_benchmarks_doc.py`` checks the page is what this makes of the files.

Usage: python bench/tabulate.py [--check]  (``--check``: exit 1 if the page differs)
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
PAGE = ROOT / "docs" / "benchmarks.md"

INTRO = """\
# Benchmarks

The latest figures of every benchmark in `bench/`, one row a figure. The page is made by
`python bench/tabulate.py` from the result files in `bench/results/`, one per benchmark;
`test/project/test_benchmarks_doc.py` checks that it is what the script makes of them, that every
benchmark has a result file and that every result file names a benchmark.

To reproduce a row, run its command from the repository's root with the project's
environment (`. scripts/env.sh`); add `--json bench/results/<benchmark>.json` and the
benchmark writes its result file again (`bench/results.py` describes the fields), then
`python bench/tabulate.py` remakes this page. [bench/README.md](../bench/README.md) has
every benchmark's full and quick command and what it measures. The test suite runs every
benchmark with `--quick` (`test/project/test_benches_quick.py`): that they run, not their figures.

The columns: min / median / max over the benchmark's runs of the figure, their number in
brackets (one value where they are equal); the baseline, the comparison the benchmark
measures in the same run (the previous code, another library, a plain rclpy timer), blank
where it has none; the target, where the figure has one; the date of the run (UTC); the
machine: its cores, CPU model and the one-minute load average when the run started (two
cores shared with other work read slower figures). A row dated *transcribed* comes from a
run older than the result files: its figures were copied from the account of that run,
which named no CPU or load; where it gave a range only, the median reads `-`.
"""

HEADER = (
    "| figure | command | min / median / max (runs) | baseline (same run) | target | date"
    " | machine |\n|---|---|---|---|---|---|---|"
)


def load(folder: Path = RESULTS) -> list[dict]:
    """The result files of ``folder``, in the order of their benches' names."""
    out = []
    for path in sorted(folder.glob("*.json")):
        data = json.loads(path.read_text())
        data["_file"] = path.name
        out.append(data)
    return sorted(out, key=lambda d: (d["bench"], d["_file"]))


def number(x) -> str:
    """A figure as the page gives it: four significant digits at most, thousands whole."""
    if x is None:
        return "-"
    x = float(x)
    if abs(x) >= 1000:
        return f"{x:,.0f}"
    return f"{x:.4g}"


def spread(d: dict, unit: str) -> str:
    """min / median / max with the unit; one value where the three read the same."""
    values = [d.get("min"), d.get("median"), d.get("max")]
    if unit == "1 = yes":  # a figure that is a yes or a no
        texts, unit = [{1: "yes", 0: "no"}.get(v, number(v)) for v in values], ""
    else:
        texts = [number(v) for v in values]
    text = texts[0] if values[0] is not None and len(set(texts)) == 1 else " / ".join(texts)
    return f"{text} {unit}".strip()


def command(text: str) -> str:
    """The command without its ``--json FILE`` (what a reader runs to see the figures)."""
    try:
        words = shlex.split(text)
    except ValueError:
        return text
    out, skip = [], False
    for w in words:
        if skip:
            skip = False
        elif w == "--json":
            skip = True
        elif not w.startswith("--json="):
            out.append(w)
    return shlex.join(out) if out != words else text


def cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def machine(m: dict | None) -> str:
    if not m:
        return ""
    parts = []
    if m.get("nproc"):
        parts.append(f"{m['nproc']} cores")
    if m.get("cpu"):
        parts.append(m["cpu"])
    if m.get("load"):
        parts.append(f"load {m['load'][0]:.1f}")
    return ", ".join(parts)


def row(result: dict, figure: dict) -> str:
    unit = figure.get("unit") or ""
    runs = figure.get("runs")
    values = f"{spread(figure, unit)} ({runs if runs is not None else '-'})"
    base = figure.get("baseline")
    baseline = ""
    if base:
        label = base.get("label")
        baseline = (f"{label}: " if label else "") + spread(base, unit)
    date = (figure.get("date") or result["date"])[:10]
    if "source" in result:
        date += ", *transcribed*"
    cmd = command(figure.get("command") or result["command"])
    cells = [
        figure["name"],
        f"`{cmd}`",
        values,
        baseline,
        figure.get("target") or "",
        date,
        machine(result.get("machine")),
    ]
    return "| " + " | ".join(cell(c) for c in cells) + " |"


def render(results: list[dict]) -> str:
    lines = [INTRO, HEADER]
    for result in results:
        lines += [row(result, f) for f in result["figures"]]
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the page differs")
    args = ap.parse_args()
    results = load()
    text = render(results)
    if args.check:
        same = PAGE.read_text() == text
        print(f"{PAGE.relative_to(ROOT)} is {'' if same else 'NOT '}what the results make")
        return 0 if same else 1
    PAGE.write_text(text)
    print(f"wrote {PAGE.relative_to(ROOT)}: {sum(len(r['figures']) for r in results)} rows")
    return 0


if __name__ == "__main__":
    sys.exit(main())

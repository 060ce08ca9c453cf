"""``docs/benchmarks.md`` is what ``bench/tabulate.py`` makes of the result files in
``bench/results/``; every benchmark has a result file, every result file names a benchmark
that exists, and each holds the fields ``bench/results.py`` writes."""

from __future__ import annotations

import importlib.util
import json
import shlex
from datetime import datetime
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "bench" / "results"
BENCHES = sorted(p.name for p in (ROOT / "bench").glob("bench_*.py"))
FILES = sorted(RESULTS.glob("*.json"))
FIGURE_KEYS = {"name", "unit", "min", "median", "max", "runs", "baseline", "target"}


def _tabulate():
    spec = importlib.util.spec_from_file_location("tabulate", ROOT / "bench" / "tabulate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_page_is_what_tabulate_makes_of_the_results() -> None:
    tabulate = _tabulate()
    made = tabulate.render(tabulate.load(RESULTS))
    page = (ROOT / "docs" / "benchmarks.md").read_text()
    assert page == made, "docs/benchmarks.md is stale: run python bench/tabulate.py"


def test_every_bench_has_a_results_file() -> None:
    assert len(BENCHES) > 20, BENCHES
    have = {p.stem + ".py" for p in FILES}
    assert [b for b in BENCHES if b not in have] == []


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_a_results_file_names_an_existing_bench(path: Path) -> None:
    data = json.loads(path.read_text())
    assert data["bench"] == path.stem + ".py", (data["bench"], path.name)
    assert data["bench"] in BENCHES, data["bench"]
    words = shlex.split(data["command"])
    assert words[:2] == ["python", f"bench/{data['bench']}"], data["command"]


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_a_results_file_has_the_fields_results_py_writes(path: Path) -> None:
    data = json.loads(path.read_text())
    transcribed = "source" in data
    datetime.fromisoformat(data["date"])
    assert {"nproc", "cpu", "load"} <= set(data["machine"]), data["machine"]
    if not transcribed:  # a measurement knows its machine
        assert data["machine"]["nproc"] >= 1 and data["machine"]["load"], data["machine"]
    assert data["figures"], "no figures"
    for f in data["figures"]:
        assert set(f) >= FIGURE_KEYS, f
        values = [f["min"], f["median"], f["max"]]
        known = [v for v in values if v is not None]
        assert known == sorted(known), f
        if not transcribed:
            assert f["runs"] is not None, f
        if f["runs"] is not None:
            assert f["runs"] >= (1 if known else 0), f
        if f["baseline"] is not None:
            b = [f["baseline"][k] for k in ("min", "median", "max")]
            b = [v for v in b if v is not None]
            assert b == sorted(b), f

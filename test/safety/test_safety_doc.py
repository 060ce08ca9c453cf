"""docs/SAFETY.md names, for every hazard, the test that proves it: each name is a test of
the suite, and each README safety promise is a row of the table."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SAFETY = ROOT / "docs" / "SAFETY.md"
REF = re.compile(r"`(?:(test_\w+\.py))?::(test_\w+)")


def rows() -> dict[str, str]:
    out = {}
    for line in SAFETY.read_text().splitlines():
        m = re.match(r"\|\s*([A-Z]\d+)\s*\|", line)
        if m:
            out[m.group(1)] = line
    return out


def test_every_hazard_names_tests_that_exist() -> None:
    table = rows()
    assert len(table) >= 40
    for row_id, line in table.items():
        test_cell = line.rstrip(" |").rsplit("|", 1)[-1]
        refs = REF.findall(test_cell)
        assert refs, f"{row_id}: no test named"
        file = None
        for named, test in refs:
            file = named or file
            assert file, f"{row_id}: {test} without its file"
            found = sorted((ROOT / "test").rglob(file))
            assert len(found) == 1, f"{row_id}: {file} is not a test file of the suite"
            source = found[0].read_text()
            assert re.search(rf"^(?:def|    def) {test}\b|^{test} = ", source, re.M), (
                f"{row_id}: {file}::{test} is not a test of the suite"
            )


def test_each_readme_promise_is_a_row() -> None:
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Safety", 1)[1].split("\n## ", 1)[0]
    assert "docs/SAFETY.md" in section
    cited = re.findall(
        r"\(([A-Z]\d+(?:[-,]\s*[A-Z]?\d+)*(?:,\s*[A-Z]\d+(?:-[A-Z]\d+)?)*)\)", section
    )
    assert cited, "the promises cite no row"
    table = rows()
    for group in cited:
        for part in re.split(r",\s*", group):
            ends = part.split("-")
            prefix = ends[0][0]
            lo = int(ends[0][1:])
            hi = int(ends[-1].lstrip(prefix)) if len(ends) > 1 else lo
            for k in range(lo, hi + 1):
                assert f"{prefix}{k}" in table, f"the README cites {prefix}{k}, not a row"

"""bench/bench_hazards.py in its quick mode: every hazard it provokes ends in the safe state
its target names (the script's own exit status), and its table is printed whole."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.rig  # the bench starts rclpy (its replay and session hazards)

BENCH = Path(__file__).resolve().parents[2] / "bench" / "bench_hazards.py"


def test_every_hazard_of_the_bench_meets_its_target_in_quick_mode() -> None:
    run = subprocess.run(
        [sys.executable, str(BENCH), "--quick"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert "Traceback" not in run.stderr, run.stderr[-3000:]
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    table = run.stdout.splitlines()
    rows = [line.split()[0] for line in table[1:-1]]
    from importlib.util import module_from_spec, spec_from_file_location

    spec = spec_from_file_location("bench_hazards", BENCH)
    module = module_from_spec(spec)
    spec.loader.exec_module(module)
    assert rows == list(module.SCENARIOS)
    assert table[-1] == f"targets met in every repeat: {len(rows)} of {len(rows)} hazards"

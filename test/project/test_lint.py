"""Lint as a test, as ROS packages run their linters under ``colcon test``: ruff's checks
(``ruff.toml``) and its formatter pass on every Python file of the repository."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("ruff", reason="ruff is in the test extra: pip install -e .[test]")

ROOT = Path(__file__).resolve().parents[2]
#: Every folder of Python code (README code blocks are prose, not checked here).
PYTHON = ["tendon_grasp_ros", "test", "bench", "launch", "scripts", "setup.py"]


def ruff(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ruff", *args, *PYTHON],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_ruff_check_passes() -> None:
    run = ruff("check", "--no-cache")
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]


def test_ruff_format_check_passes() -> None:
    run = ruff("format", "--check", "--no-cache")
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]

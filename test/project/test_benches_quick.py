"""Every benchmark runs as written: each ``bench/bench_*.py`` in its quick mode (``--quick``:
seconds, every figure of the full run printed from the smallest run that makes it) ends with
status 0 and no traceback. A benchmark added to ``bench/`` is found here without an edit.

The benchmarks that start ROS processes or join DDS (their text names rclpy, the package's
nodes, a trial or a ROS domain of their own) are of the rig tier; they run on this module's
domain, which the suite found free and watches (``TENDON_GRASP_DOMAIN_CHECKED``: they keep
it without probing it). ``bench_hazards.py`` is run by ``test_bench_hazards.py``, which
also checks its table.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tendon_grasp_ros.common.ros_env import DOMAIN_CHECKED_ENV

ROOT = Path(__file__).resolve().parents[2]
BENCHES = sorted((ROOT / "bench").glob("bench_*.py"))
#: Run by another test file, with a stronger check.
ELSEWHERE = {"bench_hazards.py": "test_bench_hazards.py"}
#: What a benchmark that starts ROS processes or joins DDS names in its text.
ROS_WORDS = ("rclpy", "tendon_grasp_ros.nodes", "run_trial", "use_free_domain", "ros_environment")
#: Seconds a quick run may take: the unit tier's are a few seconds each, a rig
#: benchmark's trials over DDS tens of seconds on a loaded two-core machine.
TIMEOUT_S = {"unit": 60, "rig": 240}


def starts_ros(path: Path) -> bool:
    text = path.read_text()
    return any(w in text for w in ROS_WORDS)


def _params():
    """Every bench but those run elsewhere (left out, not skipped: CI allows no skip)."""
    for path in BENCHES:
        if path.name in ELSEWHERE:
            continue
        marks = [pytest.mark.rig] if starts_ros(path) else []
        yield pytest.param(path, marks=marks, id=path.stem)


def test_the_benches_are_found_and_those_run_elsewhere_exist():
    names = {b.name for b in BENCHES}
    assert len(names) > 20, sorted(names)
    assert set(ELSEWHERE) <= names
    assert all(len(list((ROOT / "test").rglob(t))) == 1 for t in ELSEWHERE.values())


@pytest.mark.parametrize("bench", list(_params()))
def test_the_quick_mode_runs(bench: Path):
    rig = starts_ros(bench)
    env = dict(os.environ)
    if rig:  # the module's own domain, set by the suite: found free, watched by its guard
        assert env.get("ROS_DOMAIN_ID", "").isdigit(), env.get("ROS_DOMAIN_ID")
        env[DOMAIN_CHECKED_ENV] = "1"
    t0 = time.monotonic()
    run = subprocess.run(
        [sys.executable, str(bench), "--quick"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S["rig" if rig else "unit"],
    )
    took = time.monotonic() - t0
    out = run.stdout + run.stderr
    print(f"{bench.name} --quick: {took:.1f} s, status {run.returncode}")
    assert "Traceback" not in out, out[-4000:]
    assert run.returncode == 0, out[-4000:]
    assert run.stdout.strip(), f"{bench.name} --quick printed no figures"

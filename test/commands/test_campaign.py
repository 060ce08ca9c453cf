"""`tendon-grasp campaign`: lockstep tests in parallel, resumed, and stopped cleanly."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from trial_config import PHASES, STEPS, UNIFORM_EFFICIENCY, uniform_loss_config

from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.common.ros_env import ros_environment

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS


def test_campaign_runs_lockstep_tests_in_parallel_and_resumes(tmp_path):
    out = tmp_path / "campaign"
    cmd = [
        sys.executable, "-m", "tendon_grasp_ros.cli", "campaign", "--out", str(out),
        "--designs", "naive_2n", "--steps", str(STEPS), "--jobs", "2", "--json",
        "--phases", *map(str, PHASES), "--sim-config", uniform_loss_config(tmp_path),
    ]  # fmt: skip
    env = ros_environment()
    first = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr[-2000:]
    summary = json.loads((out / "campaign_summary.json").read_text())
    runs = {Path(r["run"]).name: r for r in summary["runs"]}
    assert set(runs) == {"naive_2n__grasp_1", "naive_2n__grasp_2"}
    for r in runs.values():
        assert r["holds_used"] == STEPS
        assert r["quality_ratio"] == pytest.approx(UNIFORM_EFFICIENCY, abs=0.03)
    # the parity plots of Figs. 9 and 10, with the regression over the two tests
    assert summary["summary"]["quality_slope"] == pytest.approx(UNIFORM_EFFICIENCY, abs=0.03)
    for name in ("fig9_quality_parity.png", "fig10_volume_parity.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    again = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0
    assert again.stderr.count("already recorded") == 2


def test_campaign_stops_cleanly_on_sigterm(tmp_path):
    import os
    import signal
    import time

    out = tmp_path / "campaign"
    cmd = [
        sys.executable,
        "-m",
        "tendon_grasp_ros.cli",
        "campaign",
        "--out",
        str(out),
        "--designs",
        "naive_2n",
        "best_2n_pulleys",  # 4 tests on 2 workers: two are queued when the signal comes
        "--jobs",
        "2",
    ]  # fmt: skip  (full plans: minutes, far longer than this test waits)
    proc = subprocess.Popen(
        cmd, env=ros_environment(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, start_new_session=True,
    )  # fmt: skip
    bags = [out / "naive_2n__grasp_1", out / "naive_2n__grasp_2"]
    try:
        deadline = time.monotonic() + 90.0
        while not all(
            any(f.stat().st_size > 50_000 for f in b.glob("*.mcap")) for b in bags if b.exists()
        ) or not all(b.exists() for b in bags):
            assert proc.poll() is None, proc.stderr.read()[-2000:]
            assert time.monotonic() < deadline, "the tests did not start recording"
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)  # the queued tests are not run
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err[-2000:]
    assert "finished tests are kept" in err
    for b in bags:
        bag = read_bag(b)
        assert not bag.truncated and bag.count("/tendons/setpoint") > 0  # closed by its worker
        assert not (b / "result.json").exists()
    assert sorted(p.name for p in out.iterdir()) == sorted(b.name for b in bags)


def test_a_campaign_with_faulted_tests_leaves_them_out_and_a_rerun_retries_them(tmp_path):
    """A JR3 whose full scale every test exceeds: each trial aborts at its first saturated
    sample. The campaign says INVALID for each, fits no regression over them, exits 1, and
    keeps their bags; a rerun with a sound rig sets them aside (kept) and runs them again."""
    import yaml

    out = tmp_path / "campaign"
    good = uniform_loss_config(tmp_path)
    data = yaml.safe_load(Path(good).read_text())
    data["jr3"].update(force_full_scale_n=[1.0, 1.0, 1.0], force_bias_n=[0.0, 0.0, 0.0])
    bad = tmp_path / "saturating.yaml"
    bad.write_text(yaml.safe_dump(data))

    def campaign(sim: str) -> subprocess.CompletedProcess:
        cmd = [
            sys.executable, "-m", "tendon_grasp_ros.cli", "campaign", "--out", str(out),
            "--designs", "naive_2n", "--steps", str(STEPS), "--jobs", "2", "--json",
            "--phases", *map(str, PHASES), "--sim-config", sim, "--no-progress",
        ]  # fmt: skip
        return subprocess.run(cmd, env=ros_environment(), capture_output=True, text=True,
                              timeout=300)  # fmt: skip

    first = campaign(str(bad))
    assert first.returncode == 1, first.stderr[-2000:]
    assert first.stderr.count("INVALID: ") == 2, first.stderr[-2000:]
    assert "the JR3 saturated" in first.stderr
    summary = json.loads((out / "campaign_summary.json").read_text())["summary"]
    assert len(summary["runs_invalid"]) == 2 and summary["runs_analysed"] == 0
    assert "quality_slope" not in summary  # nothing fitted over faulted runs
    again = campaign(good)
    assert again.returncode == 0, again.stderr[-2000:]
    assert again.stderr.count("the recorded run is invalid (kept as") == 2, again.stderr
    summary = json.loads((out / "campaign_summary.json").read_text())["summary"]
    assert summary["runs_invalid"] == [] and summary["runs_analysed"] == 2
    assert summary["quality_slope"] == pytest.approx(UNIFORM_EFFICIENCY, abs=0.03)
    for name in ("naive_2n__grasp_1", "naive_2n__grasp_2"):
        kept = out / f"{name}.invalid-1"
        assert json.loads((kept / "result.json").read_text())["valid"] is False
        assert read_bag(kept).count("/tendons/setpoint") > 0  # the faulted bag, readable

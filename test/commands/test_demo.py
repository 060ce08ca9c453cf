"""`tendon-grasp demo` (``commands/demo.py``) as a user runs it: what it prints, its exit
status for a valid, an invalid, a failed and an interrupted trial, and a one-line error for
a request it cannot run. (Over DDS, an e-stop during the demo: ``test_trial_integrity``.)"""

import argparse
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tendon_grasp_ros.cli import main
from tendon_grasp_ros.commands import demo
from tendon_grasp_ros.design.study import evaluate_design, load_study
from tendon_grasp_ros.experiment.request import TrialFailed, TrialRequest


def run_demo(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "tendon_grasp_ros.cli", "demo", "--no-progress", *args],
        capture_output=True, text=True, timeout=timeout_s,
    )  # fmt: skip


@pytest.mark.rig
def test_the_demo_runs_a_trial_and_prints_what_its_bag_says(tmp_path):
    """The lockstep engine (one process, no DDS), 12 vertex pairs: exit 0; the printed
    numbers are the bag's result.json, the full set's quality the theory's own."""
    proc = run_demo("--engine", "lockstep", "--steps", "12", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "grasp grasp_1, design naive_2n: 12 of 12 steps measured (done)" in out
    assert "INVALID" not in out and "Traceback" not in proc.stderr
    bag = Path(re.search(r"bag: (\S+)", out).group(1))
    result = json.loads((bag / "result.json").read_text())
    assert result["valid"] is True and result["holds_used"] == 12
    q = re.search(r"predicted quality (\S+) N\s+measured (\S+) N\s+ratio (\S+)", out)
    keys = ("predicted_quality", "measured_quality", "quality_ratio")
    for printed, key in zip(q.groups(), keys):
        assert float(printed) == pytest.approx(result[key], abs=5e-5), key
    assert 0.0 < result["quality_ratio"] <= 1.0  # the simulated rig loses force, never gains
    full = evaluate_design(load_study())["grasp_1"].quality
    assert f"full set {full:.4f} N" in out


@pytest.mark.parametrize(
    ("args", "said"),
    [
        (["--steps", "2"], "needs at least 6 steps"),
        (["--grasp", "grasp_7"], "grasp 'grasp_7' is not in the study"),
        (["--real-time-factor", "nan"], "real_time_factor = nan: expected a finite value"),
        (["--real-time-factor", "0", "--engine", "lockstep"], "real_time_factor = 0.0"),
        (["--study", "no_such_study.yaml"], "no_such_study.yaml"),
        (["--process-priority", "10"], "process_priority = 10: expected below thread_priority"),
        (["--clock-lag-limit-s", "0.6"], "clock_lag_limit_s = 0.6: expected a finite value in"),
    ],
)
def test_a_demo_it_cannot_run_is_one_line_and_status_2(tmp_path, capsys, args, said):
    """In this process (the command's own main), so no node process could hide a
    traceback; the first case also as a user runs it."""
    status = main(["demo", "--no-progress", "--out", str(tmp_path / "runs"), *args])
    err = capsys.readouterr().err
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tendon-grasp demo: error:"), err
    assert said in lines[0]
    if args == ["--steps", "2"]:
        proc = run_demo("--out", str(tmp_path / "runs"), *args, timeout_s=60.0)
        assert proc.returncode == 2 and proc.stderr.strip() == lines[0], proc.stderr
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


def test_a_request_is_checked_before_either_engine_starts():
    for bad in (
        {"real_time_factor": math.inf},
        {"jr3_rate_hz": 0.0},
        {"telemetry_rate_hz": 0.5},
        {"timeout_s": math.nan},
        {"hold_s": -1.0},
        {"engine": "threads"},
        {"thread_priority": 100},
        {"thread_priority": 5.0},
        {"process_priority": 10},  # not below thread_priority 0
        {"process_priority": 50, "thread_priority": 50},
        {"clock_lag_limit_s": 0.0},
        {"clock_lag_limit_s": 0.6},  # beyond 0.5 s the rig gives the time up: no limit
    ):
        with pytest.raises(ValueError, match=next(iter(bad))):
            TrialRequest(**bad).check()
    TrialRequest().check()
    TrialRequest(telemetry_rate_hz=0.0, real_time_factor=8.0, engine="lockstep").check()
    TrialRequest(thread_priority=50, process_priority=10).check()


def test_a_trial_is_held_to_the_rigs_own_lag_limit_unless_asked():
    """An operator's trial is judged by the simulated rig's default lag limit (50 ms), and
    a request cannot ask past the lag at which the rig gives its time up."""
    from tendon_grasp_ros.hardware.sim.rig import MAX_LAG_WALL_S
    from tendon_grasp_ros.nodes.params import SIM_RIG_SETTINGS

    rig_default = next(p.default for p in SIM_RIG_SETTINGS if p.name == "clock_lag_limit_s")
    assert TrialRequest().clock_lag_limit_s == rig_default == 0.05
    assert TrialRequest.REQUEST_RANGES["clock_lag_limit_s"][1] == MAX_LAG_WALL_S


def test_the_rigs_priorities_go_to_its_nodes_as_ros_arguments():
    """``thread_priority`` / ``process_priority`` of a nodes-engine trial: the controller's
    loop on the one and the rig process on the other, the JR3 stream one below the loop; the
    default (0) leaves the rig's nodes their own parameters."""
    from tendon_grasp_ros.trial_processes.trial import rig_priority_args

    assert rig_priority_args(0, 0) == []
    args = rig_priority_args(50, 10)
    given = dict(a.split(":=") for a in args[1::2])
    assert args[::2] == ["-p"] * 3
    assert given == {
        "tension_controller:thread_priority": "50",
        "tension_controller:process_priority": "10",
        "jr3_node:thread_priority": "49",
    }


RESULT = {
    "grasp": "grasp_1", "design": "naive_2n", "holds_used": 12, "steps_planned": 12,
    "state": "done", "valid": True, "predicted_quality": 0.5, "measured_quality": 0.4,
    "quality_ratio": 0.8, "dimension": 5, "predicted_volume_root": 1.3,
    "measured_volume_root": 1.2, "bag": "runs/x",
    "exit_status": {"experiment_node": 0, "theory_node": 0, "sim_rig": 0},
}  # fmt: skip


def demo_args(**kw) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    demo.register(parser.add_subparsers())
    return parser.parse_args(["demo", "--no-progress", *kw.get("argv", [])])


@pytest.mark.parametrize(
    ("outcome", "status", "said"),
    [
        ({**RESULT}, 0, ""),
        (
            {**RESULT, "valid": False, "state": "aborted", "reasons": ["an e-stop", "no holds"]},
            1,
            "INVALID RESULT",
        ),
        (TrialFailed("the simulated rig did not start"), 1, "the trial failed: the simulated"),
        (KeyboardInterrupt(), 130, "interrupted; every process stopped, the bag is closed"),
    ],
)
def test_the_exit_status_says_whether_the_number_can_be_trusted(
    monkeypatch, capsys, outcome, status, said
):
    def fake_run_trial(req, progress):
        if isinstance(outcome, BaseException):
            raise outcome
        return outcome

    monkeypatch.setattr(demo, "run_trial", fake_run_trial)
    assert demo.run(demo_args()) == status
    got = capsys.readouterr()
    assert said in got.out + got.err
    if status == 1 and isinstance(outcome, dict):
        for reason in outcome["reasons"]:
            assert f"  reason: {reason}" in got.out


def test_the_demo_warns_of_a_process_that_did_not_end_cleanly(capsys):
    result = {**RESULT, "exit_status": {"experiment_node": 0, "theory_node": 0, "sim_rig": -6}}
    demo.print_result(result)
    err = capsys.readouterr().err
    assert "sim_rig did not end cleanly (exit status -6)" in err
    assert "theory_node" not in err and "experiment_node" not in err


def _defaults_of(register, command: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    return parser.parse_args([command])


def test_every_entry_point_defaults_a_trial_setting_as_the_request_does():
    """One default per setting, the trial request's (``experiment/request.py``): the demo,
    the launch file, the campaign, the ``sim_rig`` and ``experiment_node`` parameters and the
    rig the lockstep engine builds ask for the same trial when nothing is given. The
    exceptions say what they are: the campaign's engine (eighteen trials, lockstep by
    default) and the simulated rig's telemetry rate (0: its sim config's own)."""
    import dataclasses
    import importlib.util

    from tendon_grasp_ros.commands import campaign
    from tendon_grasp_ros.experiment.request import QUICK_STEPS, TrialSettings
    from tendon_grasp_ros.nodes.params import EXPERIMENT_NODE_PARAMS, SIM_RIG_SETTINGS
    from tendon_grasp_ros.nodes.sim_rig import RigOptions

    quick = TrialRequest(max_steps=QUICK_STEPS)
    assert demo.trial_request(_defaults_of(demo.register, "demo")) == quick
    path = Path(__file__).resolve().parents[2] / "launch" / "sim_trial.launch.py"
    spec = importlib.util.spec_from_file_location("sim_trial_launch", path)
    launch = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch)
    assert launch.trial_request({n: d for n, d, _ in launch.ARGUMENTS}) == quick

    r = TrialRequest()
    ns = _defaults_of(campaign.register, "campaign")
    assert (ns.steps, ns.real_time_factor, ns.clock_lag_limit_s, ns.sim_config) == (
        r.max_steps, r.real_time_factor, r.clock_lag_limit_s, r.sim_config
    )  # fmt: skip
    assert tuple(ns.phases) == (r.ramp_up_s, r.hold_s, r.ramp_down_s)
    assert ns.engine == "lockstep"  # the campaign's own

    fields = {f.name for f in dataclasses.fields(TrialRequest)}
    rig = {p.name: p.default for p in SIM_RIG_SETTINGS if p.name in fields}
    assert rig.pop("telemetry_rate_hz") == 0.0  # the sim config's own rate
    assert rig == {k: getattr(r, k) for k in rig} and "real_time_factor" in rig
    opts = RigOptions()
    assert (opts.grasp, opts.real_time_factor) == (r.grasp, r.real_time_factor)
    assert (opts.study, opts.design, opts.sim_config) == (None, None, None) == (
        r.study or None, r.design or None, r.sim_config or None
    )  # fmt: skip
    settings = {f.name for f in dataclasses.fields(TrialSettings)}
    node = {p.name: p.default for p in EXPERIMENT_NODE_PARAMS if p.name in settings}
    assert node == {k: getattr(r, k) for k in settings - {"extra"}}

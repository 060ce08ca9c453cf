"""The pre-flight check (experiment/preflight_checks.py, nodes/preflight_probe.py, `tendon-grasp
preflight`): every check fails closed on what it did not see, each fault fails its own
check with a fix, and a healthy simulated rig passes all seven, e-stop round trip included."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from rig_watch import SimRigProcess

from tendon_grasp_ros.experiment.preflight_checks import (
    ARRAY_STATUS,
    CHECKS,
    EstopTrip,
    Observation,
    PreflightRules,
    run_checks,
)

RULES = PreflightRules(window_s=1.0)
NAMES = [f"f{f}_t{t}" for f in (1, 2) for t in range(1, 7)]


def healthy() -> Observation:
    """What a healthy rig shows in a 1 s window."""
    array = {"bus_state": "ACTIVE", "can_error_frames": "0", "frames_lost": "0"}
    return Observation(
        window_s=1.0,
        controller={
            "lifecycle": "active",
            "enabled": False,
            "fault": None,
            "rate_hz": 100.0,
            "limits": {
                "tension_ceiling_n": [28.0] * 12,
                "absolute": {"tension_ceiling_n": 30.0},
                "driver_current_limit_a": 3.0,
                "absolute_from": "config/rig.yaml",
            },
        },
        jr3={"lifecycle": "active", "rate_hz": 250.0},
        diagnostics={ARRAY_STATUS: (0, "ok", dict(array))},
        diagnostics_at_start=dict(array),
        tension_names=list(NAMES),
        tension_counts=dict.fromkeys(NAMES, 100),
        tension_max_abs=dict.fromkeys(NAMES, 0.1),
        wrench_count=250,
        estop=EstopTrip(
            (True, "stopped"), [], "emergency stop requested", (True, "cleared"), None
        ),
        prediction=(True, "grasp_1, design naive_2n"),
    )


def failing(obs: Observation) -> list[str]:
    return [c.name for c in run_checks(obs, RULES) if not c.ok]


def test_a_healthy_rig_passes_every_check_in_order():
    checks = run_checks(healthy(), RULES)
    assert [c.name for c in checks] == list(CHECKS) and all(c.ok for c in checks)


def test_nothing_seen_fails_every_check_each_with_a_fix():
    checks = run_checks(Observation(window_s=1.0), RULES)
    assert [c.name for c in checks if not c.ok] == list(CHECKS)
    assert all(c.fix for c in checks)


FAULTS = {
    "can_bus": lambda o: o.diagnostics[ARRAY_STATUS][2].update(bus_state="BUS_OFF"),
    "telemetry": lambda o: o.tension_counts.update(f1_t3=20),
    "slack": lambda o: o.tension_max_abs.update(f2_t1=2.5),
    "jr3": lambda o: setattr(o, "saturated_count", 3),
    "limits": lambda o: o.controller.update(limits=None),
    "estop": lambda o: setattr(o.estop, "zero_missing", ["f1_t2"]),
    "prediction": lambda o: setattr(o, "prediction", (False, "no design 'x'")),
}


@pytest.mark.parametrize("check", CHECKS)
def test_each_fault_fails_its_own_check_and_no_other(check):
    obs = copy.deepcopy(healthy())
    FAULTS[check](obs)
    assert failing(obs) == [check]


def test_error_frames_during_the_window_fail_the_bus_check():
    obs = healthy()
    obs.diagnostics[ARRAY_STATUS][2].update(can_error_frames="4")
    (c,) = [c for c in run_checks(obs, RULES) if not c.ok]
    assert c.name == "can_bus" and "4 can error frames in the window" in c.detail


def test_an_enabled_controller_fails_slack_and_is_not_stopped():
    obs = healthy()
    obs.controller["enabled"] = True
    obs.estop = EstopTrip(requested=(False, "the controller is enabled (a trial runs)"))
    assert failing(obs) == ["slack", "estop"]


def test_an_estop_that_latches_nothing_or_does_not_clear_fails():
    for change in ({"latched_fault": None}, {"cleared": (False, "still silent")},
                   {"fault_after_clear": "tendon broken"}, {"zero_missing": None}):  # fmt: skip
        obs = healthy()
        for k, v in change.items():
            setattr(obs.estop, k, v)
        assert failing(obs) == ["estop"], change


def test_bad_rules_are_refused():
    for kwargs in ({"window_s": 0.1}, {"slack_n": 0.0}, {"min_rate_fraction": 1.5}):
        with pytest.raises(ValueError):
            PreflightRules(**kwargs)


def preflight(tmp_path) -> tuple[int, dict, str]:
    out = tmp_path / "checks.json"
    run = subprocess.run(
        [sys.executable, "-m", "tendon_grasp_ros.cli", "preflight", "--window", "1",
         "--json", str(out)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert "Traceback" not in run.stderr, run.stderr
    return run.returncode, json.loads(out.read_text()), run.stdout


def enable_and_release() -> None:
    """Enable the rig's controller and release the session it opened, as a trial that ends
    done leaves it: enabled, holding the pretension, no session."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import SetBool, Trigger

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("preflight_enabler", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        for srv, name, req in (
            (SetBool, "/tension_controller/enable", SetBool.Request(data=True)),
            (Trigger, "/tension_controller/release", Trigger.Request()),
        ):
            client = node.create_client(srv, name)
            assert client.wait_for_service(timeout_sec=20.0), name
            future = client.call_async(req)
            executor.spin_until_future_complete(future, timeout_sec=20.0)
            assert future.result() is not None and future.result().success, name
    finally:
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown(context=context)


@pytest.mark.rig
def test_the_simulated_rig_passes_then_a_saturated_jr3_fails_its_check(tmp_path):
    rig = SimRigProcess()
    try:
        rig.wait_ready()
        rc, doc, out = preflight(tmp_path)
        assert rc == 0 and doc["passed"], out
        assert [c["name"] for c in doc["checks"]] == list(CHECKS)
        assert "pre-flight PASSED: 7 of 7" in out
        # a controller left enabled at the pretension with no session (a trial that ended
        # done releases its session) is disabled first, and the rig passes
        enable_and_release()
        rc, doc, out = preflight(tmp_path)
        assert rc == 0, out
        slack = next(c for c in doc["checks"] if c["name"] == "slack")
        assert "disabled first" in slack["detail"], out
    finally:
        assert rig.stop() == 0
    rig = SimRigProcess(
        "--ros-args", "-p", "fault_external_wrench:=[0.0, 0.0, 5000.0, 0.0, 0.0, 0.0]"
    )
    try:
        rig.wait_ready()
        rc, doc, out = preflight(tmp_path)
        assert rc == 1 and not doc["passed"]
        failed = {c["name"]: c for c in doc["checks"] if not c["ok"]}
        assert "jr3" in failed and "saturated" in failed["jr3"]["detail"], out
        assert failed["jr3"]["fix"]
    finally:
        rig.stop()


def offset_cells_config(tmp_path) -> str:
    """The simulator with every load cell reading 1.2 N with its tendon slack."""
    from trial_config import sim_config

    path = Path(sim_config(tmp_path, "offset"))
    data = yaml.safe_load(path.read_text())
    data["load_cell"]["offset_n"] = 1.2
    path.write_text(yaml.safe_dump(data))
    return str(path)


def trial(tmp_path, name: str, engine: str, **kwargs) -> dict:
    from trial_config import CLOCK_LAG_LIMIT_S, PHASES, REAL_TIME_FACTOR, SETTLE_S

    from tendon_grasp_ros.experiment.request import TrialRequest
    from tendon_grasp_ros.trial_processes.trial import run_trial

    return run_trial(
        TrialRequest(
            engine=engine, max_steps=12, real_time_factor=REAL_TIME_FACTOR,
            clock_lag_limit_s=CLOCK_LAG_LIMIT_S, output_dir=str(tmp_path / "runs"),
            bag_name=name, sim_config=offset_cells_config(tmp_path), ramp_up_s=PHASES[0],
            hold_s=PHASES[1], ramp_down_s=PHASES[2], settle_s=SETTLE_S, timeout_s=240.0,
            **kwargs,
        )
    )  # fmt: skip


#: Both engines check the rig before its motors are enabled: the experiment node with its
#: probe over DDS, the lockstep engine on its in-process rig (nodes/lockstep_preflight.py).
ENGINES = pytest.mark.parametrize("engine", ["nodes", "lockstep"])


@pytest.mark.rig
@ENGINES
def test_a_trial_on_a_failed_preflight_is_refused_before_any_motor_moves(tmp_path, engine):
    from tendon_grasp_ros.bag.reader import read_bag
    from tendon_grasp_ros.bag.run_info import PREFLIGHT_RECORD

    result = trial(tmp_path, "refused", engine)
    assert result["valid"] is False
    assert result["reasons"][0].startswith("start refused: the pre-flight failed (slack:")
    assert result["preflight"]["passed"] is False and result["preflight"]["override"] is False
    checks = result["preflight"]["checks"]
    assert [c["name"] for c in checks] == list(CHECKS)
    assert [c["name"] for c in checks if not c["ok"]] == ["slack"]  # that fault, nothing else
    bag = read_bag(result["bag"])
    record = json.loads(bag.metadata[PREFLIGHT_RECORD]["json"])
    assert record == result["preflight"]
    commands = [m.effort for _, m in bag.decode("/tendons/motor_command")]
    assert commands and all(v == 0.0 for c in commands for v in c)  # never enabled


@pytest.mark.rig
@ENGINES
def test_the_operators_override_runs_the_trial_and_makes_it_invalid(tmp_path, engine):
    result = trial(tmp_path, "overridden", engine, preflight_override=True)
    assert result["state"] == "done" and result["valid"] is False
    assert result["preflight"] == {**result["preflight"], "passed": False, "override": True}
    assert any(r.startswith("the pre-flight failed and the operator overrode it (slack:")
               for r in result["reasons"]), result["reasons"]  # fmt: skip

"""Whole grasp trials, every node in its own process, over DDS on this host."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ros_probe import call, probe_node
from trial_config import (
    CLOCK_LAG_LIMIT_S,
    PHASES,
    REAL_TIME_FACTOR,
    SETTLE_S,
    assert_uniform_loss_measured,
    sim_config,
    uniform_loss_config,
)
from waits import wait_for

from tendon_grasp_ros.bag.bag_repair import repair_bag
from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.common.ros_env import ros_environment
from tendon_grasp_ros.experiment.request import TrialRequest
from tendon_grasp_ros.trial_processes.trial import NodeProcess, run_trial

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS

#: Vertex pairs per trial: 12 span each grasp's set (a smaller plan is refused at the start),
#: and every expectation here holds for any such subset (a loss scales its quality; the
#: per-pulley volume ratio lies between the routings' efficiencies).
STEPS = 12


def trial(tmp_path, name, sim, **kw):
    req = TrialRequest(
        max_steps=STEPS,
        real_time_factor=REAL_TIME_FACTOR,
        clock_lag_limit_s=CLOCK_LAG_LIMIT_S,
        output_dir=str(tmp_path / "runs"),
        bag_name=name,
        sim_config=sim,
        ramp_up_s=PHASES[0],
        hold_s=PHASES[1],
        ramp_down_s=PHASES[2],
        settle_s=SETTLE_S,
        timeout_s=300.0,
        **kw,
    )
    return run_trial(req)


@pytest.fixture(scope="module")
def lossless(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("lossless")
    return trial(tmp, "lossless", sim_config(tmp, "lossless", noise=False, model="none"))


def test_without_loss_the_measurement_equals_the_prediction(lossless):
    r = lossless
    assert r["state"] == "done" and r["holds_used"] == STEPS
    assert r["measured_quality"] == pytest.approx(r["predicted_quality"], rel=0.02)
    assert r["measured_volume_root"] == pytest.approx(r["predicted_volume_root"], rel=0.02)


def test_uniform_efficiency_is_measured(tmp_path):
    r = trial(tmp_path, "uniform", uniform_loss_config(tmp_path))
    assert_uniform_loss_measured(r)
    # Offline, with no ROS graph, the analysis of the bag finds the same configured loss.
    from tendon_grasp_ros.analysis.run_analysis import analyze_run

    offline = analyze_run(r["bag"], SETTLE_S)
    assert offline.quality_ratio == pytest.approx(r["quality_ratio"], rel=1e-9)


def test_per_pulley_friction_loses_quality(tmp_path):
    sim = sim_config(
        tmp_path, "pulleys", model="per_pulley", pulley_efficiency=0.97, base_pulleys=2,
        pulleys_per_joint=1,
    )  # fmt: skip
    r = trial(tmp_path, "pulleys", sim, grasp="grasp_2")
    print(
        f"per-pulley friction (0.97 per pulley, 2 base pulleys): quality ratio "
        f"{r['quality_ratio']:.3f}, volume^(1/5) ratio "
        f"{r['measured_volume_root'] / r['predicted_volume_root']:.3f}"
    )
    # Friction that differs from joint to joint changes the shape of the set, not only its
    # size: the worst-case quality (one facet) may even grow, while the volume, an average,
    # shrinks by between the loss of the two base pulleys and that of the longest routing.
    assert r["quality_ratio"] > 0.5
    volume_ratio = r["measured_volume_root"] / r["predicted_volume_root"]
    assert 0.97**5 - 0.02 < volume_ratio < 0.97**2 + 0.02


def test_the_bag_holds_every_channel(lossless):
    from rosbags.highlevel import AnyReader

    bag_dir = Path(lossless["bag"])
    bag = read_bag(bag_dir)
    assert not bag.truncated
    duration = STEPS * sum(PHASES)
    rate = {
        "/tendons/setpoint": 100,
        "/tendons/tension": 100,
        "/tendons/motor_command": 100,
        "/tendons/controller_state": 100,
        "/jr3/wrench": 100,
    }
    for topic, hz in rate.items():
        assert bag.count(topic) >= 0.8 * hz * duration, topic
    # Nothing the rig published between its first and last recorded state was lost on the
    # way into the bag (counted against the counts its nodes publish in their states).
    losses = lossless["recording_losses"]
    for topic in ("/tendons/tension", "/tendons/motor_command", "/jr3/wrench"):
        published, recorded = losses[topic]
        assert published == recorded > 50 * duration, (topic, losses)
    assert bag.count("/experiment/phase") == 3 * STEPS + 1
    from tendon_grasp_ros.nodes.experiment_node import theory_topics

    theory = sorted(t for t in bag.topics if t.startswith("/theory/"))
    assert theory == sorted(theory_topics("grasp_1"))  # every prediction, latched: once each
    assert all(bag.count(t) == 1 for t in theory), {t: bag.count(t) for t in theory}
    assert bag.count("/diagnostics") > 0
    # The request's lag limit reached the rig, and the bag says which limit judged the run.
    states = [json.loads(m.data) for _, m in bag.decode("/sim_rig/state")]
    assert states and all(s["clock_lag_limit_s"] == CLOCK_LAG_LIMIT_S for s in states)
    assert {
        "tendon_grasp_ros",
        "tendon_grasp_ros.prediction",
        "tendon_grasp_ros.plan",
        "rosbag2",
    } <= set(bag.metadata)
    with AnyReader([bag_dir]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == {t: bag.count(t) for t in bag.topics}
        # every message of every topic reads with rosbags' own deserializer (which refuses
        # the stray bytes rclpy's serialize_message leaves after an empty float64 sequence)
        msgs, setpoints = [], 0
        for c, _, raw in reader.messages():
            msg = reader.deserialize(raw, c.msgtype)
            if c.topic == "/jr3/wrench":
                msgs.append(msg)
            elif c.topic == "/tendons/setpoint":
                setpoints += len(msg.effort) == 12 and len(msg.position) == 0
        assert setpoints == bag.count("/tendons/setpoint")
        assert all(m.header.frame_id == "jr3_sensor" for m in msgs)
        stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in msgs]
        assert np.all(np.diff(stamps) > 0)


def test_interrupted_recording_stays_readable(tmp_path):
    """Ctrl-C ends the trial with a complete bag; kill -9 leaves one that reads to the cut.
    Either way the rig falls back to the pretension once its set-points stop: the
    controller's set-points all at it, and after kill -9 (the controller left enabled) the
    measured tensions too."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    pretension_n = TrialRequest().pretension_n
    env = ros_environment()
    out = tmp_path / "runs"
    rig = NodeProcess(
        "sim_rig",
        [
            "tendon_grasp_ros.nodes.sim_rig",
            "--real-time-factor",
            str(REAL_TIME_FACTOR),
            "--ros-args",
            "-p",
            f"sim_rig:clock_lag_limit_s:={CLOCK_LAG_LIMIT_S}",
        ],
        env,
        tmp_path / "sim_rig.log",
    )
    procs = []
    last: dict[str, object] = {}
    probe = probe_node("e2e_interrupt_probe")
    node = probe.__enter__()
    node.create_subscription(
        Float64MultiArray, "/tendons/controller_state", lambda m: last.update(state=m), 10
    )
    node.create_subscription(JointState, "/tendons/tension", lambda m: last.update(t=m), 10)

    def setpoints():  # row 0 of the controller's state: the set-point it follows
        m = last.get("state")
        return None if m is None else np.asarray(m.data[: m.layout.dim[1].size])

    def tensions():
        m = last.get("t")
        return None if m is None else np.asarray(m.effort)

    def at_pretension(values, tol_n: float) -> bool:
        return values is not None and bool(np.all(np.abs(values - pretension_n) <= tol_n))

    try:
        deadline = time.monotonic() + 90  # checked whether or not the rig prints anything
        while not any(line.startswith("sim_rig ready") for line in list(rig.lines)):
            assert rig.alive() and time.monotonic() < deadline, "\n".join(rig.lines)
            time.sleep(0.05)
        for name, sig in (("sigint", signal.SIGINT), ("sigkill", signal.SIGKILL)):
            # This test's own rig: a fault it latched meanwhile (a machine loaded beyond the
            # 50 ms telemetry limit trips it, rightly) is cleared, so the next trial starts.
            from std_srvs.srv import Trigger

            clear = call(node, Trigger, "/tension_controller/clear_fault", Trigger.Request())
            assert clear.success, clear.message
            exp_log = tmp_path / f"{name}_experiment.log"
            log = exp_log.open("w")
            exp = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "tendon_grasp_ros.nodes.experiment_node",
                    "--ros-args",
                    "-p",
                    "use_sim_time:=true",
                    "-p",
                    "autostart:=true",
                    "-p",
                    f"output_dir:={out}",
                    "-p",
                    f"bag_name:={name}",
                ],
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
            log.close()  # the child has its own
            procs.append(exp)

            def why(exp=exp, exp_log=exp_log) -> str:  # what the nodes said, for a failure
                tail = exp_log.read_text(errors="replace")[-3000:]
                return f"experiment node ({exp.poll()=}):\n{tail}\nrig:\n" + "\n".join(
                    list(rig.lines)[-30:]
                )

            mcap = out / name / f"{name}_0.mcap"
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:  # until the first flushed chunk of messages
                if exp.poll() is not None:
                    break  # ended before it recorded: the assertion below says why
                if mcap.exists() and read_bag(mcap).count("/tendons/setpoint") > 50:
                    break
                time.sleep(0.5)
            driving = lambda: setpoints() is not None and not at_pretension(setpoints(), 1e-6)  # noqa: E731
            # a trial that ended (refused, aborted) before it drove anything fails at once
            wait_for(lambda d=driving, e=exp: d() or e.poll() is not None, 60.0)
            assert driving(), "the trial never drove the tendons; " + why()
            exp.send_signal(sig)
            exp.wait(timeout=30)
            assert wait_for(lambda: at_pretension(setpoints(), 1e-6), 10.0), setpoints()
            if sig == signal.SIGKILL:
                assert wait_for(lambda: at_pretension(tensions(), 0.2), 10.0), tensions()
            bag = read_bag(out / name)
            assert bag.count("/tendons/setpoint") > 50
            if sig == signal.SIGINT:
                assert not bag.truncated  # the node closed the bag on its way out
            else:
                assert bag.truncated
                report = repair_bag(out / name)
                assert report.message_count >= bag.count("/tendons/setpoint")
            from rosbags.highlevel import AnyReader

            with AnyReader([out / name]) as reader:
                assert sum(c.msgcount for c in reader.connections) > 50
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
                try:
                    p.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
        probe.__exit__(None, None, None)
        rig.stop()


def test_campaign_on_the_nodes_engine(tmp_path):
    out = tmp_path / "campaign"
    cmd = [
        sys.executable, "-m", "tendon_grasp_ros.cli", "campaign", "--out", str(out),
        "--engine", "nodes", "--designs", "naive_2n", "--grasps", "grasp_1",
        "--steps", str(STEPS), "--real-time-factor", str(REAL_TIME_FACTOR),
        "--clock-lag-limit-s", str(CLOCK_LAG_LIMIT_S),
        "--phases", *map(str, PHASES), "--sim-config", uniform_loss_config(tmp_path),
    ]  # fmt: skip
    proc = subprocess.run(cmd, env=ros_environment(), capture_output=True, text=True, timeout=300)
    # one test: no regression to fit, but the run is analysed and summarized
    assert proc.returncode == 0, proc.stderr[-2000:]
    data = json.loads((out / "campaign_summary.json").read_text())
    assert data["summary"]["runs_analysed"] == 1 and "regression" in data["summary"]
    (row,) = data["runs"]
    assert row["holds_used"] == STEPS
    assert_uniform_loss_measured(row)

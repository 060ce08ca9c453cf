"""The lockstep trial: rig, controller and JR3 nodes, runner and recorder on one thread."""

from pathlib import Path

import numpy as np
import pytest
from trial_config import (
    PHASES,
    SETTLE_S,
    STEPS,
    assert_uniform_loss_measured,
    sim_config,
    uniform_loss_config,
)

from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.experiment.request import TrialRequest
from tendon_grasp_ros.trial_processes.trial import run_trial

pytestmark = pytest.mark.rig  # starts ROS processes or joins DDS


def lockstep(tmp_path, name, sim, **kw):
    progress = kw.pop("progress", None)
    req = TrialRequest(
        max_steps=kw.pop("max_steps", STEPS),
        output_dir=str(tmp_path / "runs"),
        bag_name=name,
        sim_config=sim,
        ramp_up_s=PHASES[0],
        hold_s=PHASES[1],
        ramp_down_s=PHASES[2],
        settle_s=SETTLE_S,
        engine="lockstep",
        **kw,
    )
    return run_trial(req, progress)


def test_lockstep_serializes_the_node_messages_readably():
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray

    from tendon_grasp_ros.nodes import ros_common as rc
    from tendon_grasp_ros.nodes.ros_common import serialize

    rows = np.arange(10.0).reshape(5, 2)
    msg = rc.state_array(rows, ("a", "b", "c", "d", "e"), ["t1", "t2"])
    back = deserialize_message(serialize(msg), Float64MultiArray)
    assert list(back.data) == list(msg.data)
    assert [(d.label, d.size, d.stride) for d in back.layout.dim] == [
        (d.label, d.size, d.stride) for d in msg.layout.dim
    ]


# -- rig and drivers without threads --------------------------------------------------------
def _rig(telemetry_rate_hz):
    from tendon_grasp_ros.nodes.sim_rig import RigOptions, build_rig

    rig, names, _ = build_rig(RigOptions(telemetry_rate_hz=telemetry_rate_hz))
    return rig, names


@pytest.mark.parametrize("rate_hz", [100.0, 250.0])
def test_polled_rig_and_driver_exchange_frames_at_the_telemetry_rate(rate_hz):
    import logging

    from tendon_grasp_ros.hardware import make_motor_array
    from tendon_grasp_ros.nodes import ros_common as rc

    rig, names = _rig(rate_hz)
    try:
        cfg = rc.rig_config("", names)
        array = make_motor_array(
            "sim", cfg, logging.getLogger("test"), receive_thread=False, watchdog=False
        )
        try:
            with make_motor_array("sim", cfg, logging.getLogger("t2")) as threaded:
                with pytest.raises(RuntimeError, match="own thread"):
                    threaded.poll()
            polled = 0
            for _ in range(1000):  # one simulated second
                rig.step()
                polled += array.poll()
            received = [s.received for s in array.stats().values()]
            # one frame at the start, then one per period of the second
            assert received == [round(rate_hz) + 1] * len(array.channels)
            assert polled >= sum(received)
            # a command reaches the firmware at the next step, without any thread
            array.enable()
            array.set_currents([0.5] * len(array.tendon_names))
            rig.step()
            assert array.channels == rig.channels
            assert np.allclose(rig.firmware.setpoint_a, 0.5)
        finally:
            array.close()
    finally:
        rig.close()


def test_a_telemetry_rate_above_the_physics_rate_is_refused():
    with pytest.raises(ValueError, match="exceeds the physics rate"):
        _rig(5000.0)


# -- whole trials ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def lossless(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("lockstep_lossless")
    sim = sim_config(tmp, "lossless", noise=False, model="none")
    return lockstep(tmp, "a", sim), lockstep(tmp, "b", sim)


def test_lockstep_without_loss_measures_the_prediction(lossless):
    r = lossless[0]
    assert r["state"] == "done" and r["holds_used"] == STEPS
    assert r["measured_quality"] == pytest.approx(r["predicted_quality"], rel=0.02)
    assert r["measured_volume_root"] == pytest.approx(r["predicted_volume_root"], rel=0.02)


def test_the_result_records_the_limits_in_force_and_their_source(lossless):
    """Every protective limit the controller ran with, the rig's absolute limits beside
    them and the rig.yaml they came from; each operating limit within its absolute one."""
    lim = lossless[0]["limits"]
    absolute = lim["absolute"]
    assert lim["absolute_from"].endswith("rig.yaml")
    assert "tension_controller parameters" in lim["operating_from"]
    assert max(lim["tension_ceiling_n"]) <= absolute["tension_ceiling_n"]
    assert 0 < lim["output_max_a"] <= absolute["current_limit_a"]
    assert lim["driver_current_limit_a"] <= absolute["current_limit_a"]
    assert lim["output_min_a"] >= (
        -absolute["current_limit_a"] if absolute["drivers_can_push"] else 0
    )
    assert lim["pretension_n"] < min(lim["tension_ceiling_n"])
    for watchdog in ("stale_telemetry_s", "telemetry_timeout_s", "heartbeat_period_s",
                     "session_timeout_s", "max_output_step_a"):  # fmt: skip
        assert 0 < lim[watchdog] < 10.0, watchdog


def test_lockstep_runs_repeat_exactly(lossless):
    a, b = lossless
    assert a["measured_quality"] == b["measured_quality"]
    assert a["measured_volume"] == b["measured_volume"]


def test_lockstep_uniform_efficiency_is_measured(tmp_path):
    assert_uniform_loss_measured(lockstep(tmp_path, "uniform", uniform_loss_config(tmp_path)))


def test_lockstep_bag_reads_like_a_recorded_one(lossless):
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    bag_dir = Path(lossless[0]["bag"])
    bag = read_bag(bag_dir)
    assert not bag.truncated
    duration = STEPS * sum(PHASES)
    # the bag's time: the rig's checks and pre-flight, the pretension settling, the plan
    # and the tail
    times = [t for ts in bag.messages.values() for t, _ in ts]
    span_s = (max(times) - min(times)) * 1e-9
    assert duration < span_s < duration + 8.0
    for topic in ("/tendons/setpoint", "/tendons/tension", "/tendons/motor_command",
                  "/tendons/controller_state", "/jr3/wrench"):  # fmt: skip
        # 100 Hz over the whole bag, and no more
        assert 100 * duration <= bag.count(topic) <= 100 * span_s + 1, topic
    assert bag.count("/experiment/phase") == 3 * STEPS + 1
    # every message the rig published between its first and last recorded state is in it
    losses = lossless[0]["recording_losses"]
    for topic in ("/tendons/tension", "/tendons/motor_command", "/jr3/wrench"):
        published, recorded = losses[topic]
        assert published == recorded > 50 * duration, (topic, losses)
    assert losses["/jr3/wrench_saturated"] == [0, 0]
    assert all(bag.count(t) == 1 for t in bag.topics if t.startswith("/theory/"))
    assert len([t for t in bag.topics if t.startswith("/theory/")]) == 8
    assert bag.count("/diagnostics") >= 2 * int(duration)  # both nodes, once a second
    with AnyReader([bag_dir]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {
            t: bag.count(t) for t in bag.topics
        }
        for c, _, raw in reader.messages():  # every message has the exact CDR size
            reader.deserialize(raw, c.msgtype)
        sp = [c for c in reader.connections if c.topic == "/tendons/setpoint"]
        first = reader.deserialize(next(reader.messages(connections=sp))[2], sp[0].msgtype)
        assert len(first.position) == 0 and len(first.effort) == len(first.name) == 12
    mcap_file = next(bag_dir.glob("*.mcap"))
    seen = {}
    with mcap_file.open("rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        for schema, channel, _ in reader.iter_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
    assert seen == {t: bag.count(t) for t in bag.topics if bag.count(t)}


def test_interrupted_lockstep_trial_leaves_a_readable_bag(tmp_path):
    calls = []

    def stop_after_a_while(info):
        calls.append(info)
        if len(calls) == 40:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        lockstep(tmp_path, "cut", "", progress=stop_after_a_while)
    bag = read_bag(tmp_path / "runs" / "cut")
    assert not bag.truncated  # closed on the way out
    assert 300 <= bag.count("/tendons/setpoint") <= 420  # 40 progress reports, 10 ticks each
    assert not (tmp_path / "runs" / "cut" / "result.json").exists()


def trial_with(tmp_path, name: str, action, after=None):
    """A short lockstep trial with ``action(trial)`` done at its 30th progress report of
    the running plan (well into it: the pretension settles in 10; the pre-flight and the
    rig's checks before it report too), ``after(trial)`` before it is closed; its result
    and the trial."""
    from tendon_grasp_ros.nodes.lockstep_trial import LockstepTrial, ros_context

    req = TrialRequest(
        max_steps=STEPS, output_dir=str(tmp_path), bag_name=name, ramp_up_s=PHASES[0],
        hold_s=PHASES[1], ramp_down_s=PHASES[2], engine="lockstep",
    )  # fmt: skip
    with ros_context():
        trial = LockstepTrial(req)
        reports = []

        def at_report(info):
            if info.get("state") == "running":
                reports.append(info)
                if len(reports) == 30:
                    action(trial)

        try:
            result = trial.run(at_report)
            if after is not None:
                after(trial)
        finally:
            trial.close()
    return result, trial


@pytest.mark.parametrize("fault", ["break_tendon", "silence"])
def test_a_rig_fault_in_a_lockstep_trial_stops_the_motors_and_aborts(tmp_path, fault):
    seen = {}

    def inject(trial):
        getattr(trial.rig.faults, fault)(trial.names[3])

    def after(trial):
        seen.update(driven=trial.rig.firmware.driven(), fault=trial.ctrl.loop.fault)

    result, trial = trial_with(tmp_path, "fault", inject, after)
    driven, fault_text = seen["driven"], seen["fault"]
    assert result["state"] == "aborted"
    assert fault_text is not None and trial.names[3] in fault_text
    assert not driven.any()  # every motor off once the loop tripped
    bag = read_bag(Path(result["bag"]))
    assert not bag.truncated and bag.count("/experiment/phase") < 3 * STEPS + 1


def test_a_request_refuses_unknown_settings_and_engines(tmp_path):
    with pytest.raises(TypeError, match="nope"):
        TrialRequest(output_dir=str(tmp_path), engine="lockstep", nope=1)
    with pytest.raises(ValueError, match="unknown engine"):
        run_trial(TrialRequest(output_dir=str(tmp_path), engine="warp"))


def test_a_tare_by_another_mid_trial_aborts_it(tmp_path):
    """``ros2 service call /jr3_node/bias`` during a trial moves the zero every later hold
    is measured from: the trial is aborted and invalid, with that reason."""
    from std_srvs.srv import Trigger

    def meddle(trial):
        assert trial.jr3.on_bias(Trigger.Request(), Trigger.Response()).success

    result, _ = trial_with(tmp_path, "tare", meddle)
    assert result["state"] == "aborted" and not result["valid"]
    assert any("JR3 was tared again" in r for r in result["reasons"]), result["reasons"]

"""The lockstep trial: rig, controller and JR3 nodes, runner and recorder on one thread."""

import json
import subprocess
import sys
from pathlib import Path

import can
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

from tendon_grasp_ros.bag.cdr import encode_joint_state
from tendon_grasp_ros.bag.reader import read_bag
from tendon_grasp_ros.common.ros_env import ros_environment
from tendon_grasp_ros.experiment.request import TrialRequest
from tendon_grasp_ros.hardware.sim.bus import SimBus
from tendon_grasp_ros.launch.trial import run_trial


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


# -- CDR ------------------------------------------------------------------------------------
def _rosbags_joint_state(sec, nanosec, frame_id, names, position, velocity, effort):
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    js, header, time = (
        ts.types[t]
        for t in (
            "sensor_msgs/msg/JointState",
            "std_msgs/msg/Header",
            "builtin_interfaces/msg/Time",
        )
    )
    msg = js(
        header=header(stamp=time(sec=sec, nanosec=nanosec), frame_id=frame_id),
        name=list(names),
        position=np.array(position, dtype=float),
        velocity=np.array(velocity, dtype=float),
        effort=np.array(effort, dtype=float),
    )
    return bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


@pytest.mark.parametrize(
    "case",
    [
        (0, 0, "", [], [], [], []),
        (12, 5, "", ["a", "bb"], [], [], [1.0, 2.0]),
        (1797068226, 999_999_999, "jr3", ["f1_t1", "f2_t6", "xyz"], [0.5], [], [3.0, -1.0, 2.5]),
        (7, 1, "odd", ["é"], [1.0, 2.0, 3.0], [4.0], []),
    ],
)
def test_joint_state_bytes_equal_an_independent_serializer(case):
    ours = encode_joint_state(*case)
    assert ours == _rosbags_joint_state(*case)
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    back = deserialize_message(ours, JointState)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == case[:2]
    assert back.header.frame_id == case[2] and list(back.name) == case[3]
    assert list(back.position) == case[4] and list(back.effort) == case[6]


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


@pytest.mark.parametrize("frame_id", ["", "jr3_sensor", "abc"])
def test_wrench_stamped_bytes_equal_an_independent_serializer(frame_id):
    from tendon_grasp_ros.bag.cdr import encode_wrench_stamped

    ts = _typestore()
    T = ts.types
    msg = T["geometry_msgs/msg/WrenchStamped"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=3, nanosec=4), frame_id=frame_id
        ),
        wrench=T["geometry_msgs/msg/Wrench"](
            force=T["geometry_msgs/msg/Vector3"](x=1.0, y=-2.0, z=3.5),
            torque=T["geometry_msgs/msg/Vector3"](x=0.1, y=0.2, z=-0.3),
        ),
    )
    ours = encode_wrench_stamped(3, 4, frame_id, (1.0, -2.0, 3.5), (0.1, 0.2, -0.3))
    assert ours == bytes(ts.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped"))


@pytest.mark.parametrize(
    "dims,data",
    [([], []), ([("quality_n,volume_n^d,dimension", 3, 3)], [0.5, 2.0, 5.0]),
     ([("field", 2, 6), ("tendon[a,b,c]", 3, 3)], [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
     ([("x", 0, 0)], [])],
)  # fmt: skip
def test_multi_array_bytes_equal_an_independent_serializer(dims, data):
    from tendon_grasp_ros.bag.cdr import encode_float64_multi_array

    ts = _typestore()
    T = ts.types
    msg = T["std_msgs/msg/Float64MultiArray"](
        layout=T["std_msgs/msg/MultiArrayLayout"](
            dim=[
                T["std_msgs/msg/MultiArrayDimension"](label=a, size=b, stride=c)
                for a, b, c in dims
            ],
            data_offset=7,
        ),
        data=np.array(data, dtype=float),
    )
    ours = encode_float64_multi_array(dims, 7, data)
    assert ours == bytes(ts.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray"))


def test_lockstep_serializes_the_node_messages_readably():
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray

    from tendon_grasp_ros.nodes import ros_common as rc
    from tendon_grasp_ros.nodes.lockstep_trial import serialize

    rows = np.arange(10.0).reshape(5, 2)
    msg = rc.state_array(rows, ("a", "b", "c", "d", "e"), ["t1", "t2"])
    back = deserialize_message(serialize(msg), Float64MultiArray)
    assert list(back.data) == list(msg.data)
    assert [(d.label, d.size, d.stride) for d in back.layout.dim] == [
        (d.label, d.size, d.stride) for d in msg.layout.dim
    ]


# -- the simulated bus ------------------------------------------------------------------------
def test_sim_bus_talks_to_the_virtual_bus_and_hands_out_copies():
    with (
        SimBus(channel="lockstep_bus_test") as a,
        can.Bus(interface="virtual", channel="lockstep_bus_test") as b,
    ):
        frame = can.Message(arbitration_id=0x123, data=[1, 2, 3], is_extended_id=False)
        assert not a.pending()
        a.send(frame)
        frame.data[0] = 99  # the receiver owns its copy
        got = b.recv(1.0)
        assert got.arbitration_id == 0x123 and bytes(got.data) == b"\x01\x02\x03"
        assert got.is_rx and not got.is_extended_id and got.channel == "lockstep_bus_test"
        b.send(can.Message(arbitration_id=0x7, data=[4]))
        assert a.pending()
        assert bytes(a.recv(0.0).data) == b"\x04"
        assert a.recv(0.0) is None and not a.pending()


def test_frame_queue_blocks_only_while_empty():
    import queue
    import threading

    from tendon_grasp_ros.hardware.sim.bus import FrameQueue

    q = FrameQueue()
    with pytest.raises(queue.Empty):
        q.get(timeout=0.02)
    with pytest.raises(queue.Empty):
        q.get_nowait()
    got = []
    reader = threading.Thread(target=lambda: got.append(q.get(timeout=5.0)))
    reader.start()
    q.put("frame")  # wakes the waiting reader
    reader.join(5.0)
    assert got == ["frame"] and q.empty()
    for k in range(3):
        q.put(k)
    assert q.qsize() == 3 and [q.get(), q.get(), q.get()] == [0, 1, 2]


# -- rig and drivers without threads --------------------------------------------------------
def _rig(telemetry_rate_hz):
    import argparse

    from tendon_grasp_ros.nodes.sim_rig import build_rig

    ns = argparse.Namespace(
        study=None, design=None, grasp="grasp_1", sim_config=None, rig_config="",
        real_time_factor=1.0, telemetry_rate_hz=telemetry_rate_hz,
    )  # fmt: skip
    return build_rig(ns, receive_thread=False)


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
    for topic in ("/tendons/setpoint", "/tendons/tension", "/tendons/motor_command",
                  "/tendons/controller_state", "/jr3/wrench"):  # fmt: skip
        # 100 Hz over the plan, the pretension settling and the tail, and no more
        assert 100 * duration <= bag.count(topic) <= 100 * (duration + 2.0), topic
    assert bag.count("/experiment/phase") == 3 * STEPS + 1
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


@pytest.mark.parametrize("fault", ["break_tendon", "silence"])
def test_a_rig_fault_in_a_lockstep_trial_stops_the_motors_and_aborts(tmp_path, fault):
    from tendon_grasp_ros.nodes.lockstep_trial import LockstepTrial, ros_context

    req = TrialRequest(
        max_steps=STEPS, output_dir=str(tmp_path), bag_name="fault", ramp_up_s=PHASES[0],
        hold_s=PHASES[1], ramp_down_s=PHASES[2], engine="lockstep",
    )  # fmt: skip
    with ros_context():
        trial = LockstepTrial(req)
        reports = []

        def inject(info):
            reports.append(info)
            if len(reports) == 30:  # well into the plan: the pretension settles in 10
                getattr(trial.rig.faults, fault)(trial.names[3])

        try:
            result = trial.run(inject)
            driven = trial.rig.firmware.driven()
            fault_text = trial.ctrl.loop.fault
        finally:
            trial.close()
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


def test_campaign_runs_lockstep_tests_in_parallel_and_resumes(tmp_path):
    out = tmp_path / "campaign"
    cmd = [
        sys.executable, "-m", "tendon_grasp_ros.cli", "campaign", "--out", str(out),
        "--designs", "naive_2n", "--steps", str(STEPS), "--jobs", "2", "--json",
        "--phases", *map(str, PHASES),
    ]  # fmt: skip
    env = ros_environment()
    first = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr[-2000:]
    summary = json.loads((out / "campaign_summary.json").read_text())
    runs = {Path(r["run"]).name: r for r in summary["runs"]}
    assert set(runs) == {"naive_2n__grasp_1", "naive_2n__grasp_2"}
    for r in runs.values():
        assert r["holds_used"] == STEPS
        assert 0.6 < r["quality_ratio"] < 0.8  # config/sim.yaml: uniform 0.7, with noise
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
        _, err = proc.communicate(timeout=60)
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

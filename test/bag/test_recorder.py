"""The rosbag2 MCAP recorder: readable by mcap and rosbags, like rosbag2's, and after a kill -9."""

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from tendon_grasp_ros.bag.bag_repair import repair_bag, scan_mcap
from tendon_grasp_ros.bag.metadata import read_metadata_yaml
from tendon_grasp_ros.bag.qos import QosProfile, parse_qos_yaml, qos_profiles_yaml
from tendon_grasp_ros.bag.recorder import BagRecorder

rclpy = pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String  # noqa: E402

REFERENCE = Path(__file__).resolve().parents[1] / "data" / "rosbag2_only_topics.mcap"
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def sample_messages():
    """(topic, type, qos, message) of every kind the rig records, all sequences non-empty."""
    js = JointState(name=["f1_t1", "f1_t2"], position=[0.1, 0.2], velocity=[0.0, 1.0])
    js.effort = [3.0, 4.5]
    js.header.frame_id = "tendons"
    js.header.stamp.sec = 12
    ws = WrenchStamped()
    ws.header.frame_id = "jr3_sensor"
    ws.wrench.force.x, ws.wrench.torque.z = 1.25, -0.5
    arr = Float64MultiArray(data=[1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    arr.layout.dim = [
        MultiArrayDimension(label="vertex", size=2, stride=6),
        MultiArrayDimension(label="wrench", size=3, stride=3),
    ]
    diag = DiagnosticArray()
    diag.status = [
        DiagnosticStatus(name="rig", message="ok", values=[KeyValue(key="k", value="v")])
    ]
    return [
        ("/tendons/tension", "sensor_msgs/msg/JointState", "sensor_data", js),
        ("/jr3/wrench", "geometry_msgs/msg/WrenchStamped", "sensor_data", ws),
        ("/theory/grasp_1/vertices", "std_msgs/msg/Float64MultiArray", "latched", arr),
        ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "reliable", diag),
        ("/experiment/phase", "std_msgs/msg/String", "reliable", String(data="hold")),
    ]


def record_samples(bag: Path, repeats: int = 3) -> dict[str, int]:
    counts = {}
    with BagRecorder(bag, config={"grasp": "grasp_1", "design": "naive_2n"}) as rec:
        for topic, msgtype, qos, _ in sample_messages():
            rec.add_topic(topic, msgtype, qos)
        t = 1_700_000_000_000_000_000
        for r in range(repeats):
            for topic, _, _, msg in sample_messages():
                rec.write(topic, serialize_message(msg), t + r * 1000, t + r * 1000 - 7)
                counts[topic] = counts.get(topic, 0) + 1
    return counts


def test_bag_reads_with_rosbags_and_every_message_deserializes(tmp_path):
    bag = tmp_path / "run"
    counts = record_samples(bag)
    originals = {topic: msg for topic, _, _, msg in sample_messages()}
    seen = {}
    with AnyReader([bag]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == counts
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            seen[conn.topic] = seen.get(conn.topic, 0) + 1
            ref = originals[conn.topic]
            if conn.topic == "/tendons/tension":
                assert list(msg.name) == ref.name and list(msg.effort) == list(ref.effort)
                assert msg.header.stamp.sec == 12
            elif conn.topic == "/jr3/wrench":
                assert (msg.wrench.force.x, msg.wrench.torque.z) == (1.25, -0.5)
            elif conn.topic.endswith("vertices"):
                assert [d.label for d in msg.layout.dim] == ["vertex", "wrench"]
                assert list(msg.data) == list(ref.data)
            elif conn.topic == "/diagnostics":
                assert msg.status[0].values[0].value == "v"
            else:
                assert msg.data == "hold"
    assert seen == counts and sum(seen.values()) == 15


def test_bag_reads_with_mcap_and_matches_the_reference_layout(tmp_path):
    bag = tmp_path / "run"
    counts = record_samples(bag)
    with REFERENCE.open("rb") as f:
        ref = make_reader(f)
        ref_header, ref_summary = ref.get_header(), ref.get_summary()
        ref_meta = {m.name: set(m.metadata) for m in ref.iter_metadata()}
    with (bag / "run_0.mcap").open("rb") as f:
        reader = make_reader(f)
        header, summary = reader.get_header(), reader.get_summary()
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = {a.name: a.data for a in reader.iter_attachments()}
        got = {}
        for _, channel, message in reader.iter_messages():
            got[channel.topic] = got.get(channel.topic, 0) + 1
            assert message.publish_time == message.log_time - 7
    assert got == counts and summary.statistics.message_count == 15
    assert header.profile == ref_header.profile == "ros2"
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    ref_keys = {k for c in ref_summary.channels.values() for k in c.metadata}
    for ch in summary.channels.values():
        assert ch.message_encoding == "cdr" and set(ch.metadata) == ref_keys
        assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
    assert set(meta["rosbag2"]) == ref_meta["rosbag2"] == {"serialized_metadata"}
    stored = yaml.safe_load(meta["rosbag2"]["serialized_metadata"])
    assert stored["version"] == 9 and stored["message_count"] == 15
    assert stored["ros_distro"] == "jazzy"
    run = meta["tendon_grasp_ros"]
    assert run["version"] and yaml.safe_load(run["config_yaml"])["grasp"] == "grasp_1"
    assert yaml.safe_load(attachments["config.yaml"])["design"] == "naive_2n"
    js = next(s for s in summary.schemas.values() if s.name == "sensor_msgs/msg/JointState")
    text = js.data.decode()
    assert text.startswith("# This is a message") and "\nMSG: std_msgs/Header\n" in text
    assert "\nMSG: builtin_interfaces/Time\n" in text and "=" * 80 + "\nMSG:" in text


def wire_bytes(msg, topic: str) -> bytes:
    """The bytes a publisher puts on the wire, as a raw subscription receives them."""
    node = rclpy.create_node("wire_probe")
    got: list[bytes] = []
    try:
        node.create_subscription(type(msg), topic, got.append, 10, raw=True)
        pub = node.create_publisher(type(msg), topic, 10)
        deadline = time.monotonic() + 20.0
        while not got and time.monotonic() < deadline:
            pub.publish(msg)
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        node.destroy_node()
    assert got, "no message came back over the local DDS loop within 20 s"
    return got[0]


@pytest.fixture
def ros_context():
    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.mark.rig
def test_empty_sequences_recorded_as_received_read_with_rosbags(tmp_path, ros_context):
    msg = JointState(name=["f1_t1", "f1_t2"], effort=[2.0, 3.0])  # position, velocity empty
    on_wire = wire_bytes(msg, "/probe/joint_state")
    padded = serialize_message(msg)
    canonical = bytes(
        TYPESTORE.serialize_cdr(
            TYPESTORE.deserialize_cdr(on_wire, "sensor_msgs/msg/JointState"),
            "sensor_msgs/msg/JointState",
        )
    )
    # The trap: serialize_message pads after each empty float64 sequence; the wire does not.
    assert on_wire == canonical and len(padded) > len(on_wire)
    with pytest.raises(Exception, match="size mismatch"):
        TYPESTORE.deserialize_cdr(padded, "sensor_msgs/msg/JointState")
    bag = tmp_path / "empty"
    with BagRecorder(bag) as rec:
        rec.add_topic("/tendons/setpoint", "sensor_msgs/msg/JointState", "reliable")
        rec.write("/tendons/setpoint", on_wire, 1)
    with AnyReader([bag]) as reader:
        (conn, _, raw), *rest = list(reader.messages())
        out = reader.deserialize(raw, conn.msgtype)
    assert not rest and list(out.effort) == [2.0, 3.0] and len(out.position) == 0


def test_metadata_yaml_qos_must_match_the_channel_qos(tmp_path):
    bag = tmp_path / "qos"
    counts = record_samples(bag, repeats=2)
    meta = read_metadata_yaml(bag)
    with (bag / "qos_0.mcap").open("rb") as f:
        channels = {c.topic: c for c in make_reader(f).get_summary().channels.values()}
    for entry in meta["topics_with_message_count"]:
        tm = entry["topic_metadata"]
        yaml_qos = parse_qos_yaml(yaml.safe_dump(tm["offered_qos_profiles"]))
        assert yaml_qos == parse_qos_yaml(channels[tm["name"]].metadata["offered_qos_profiles"])
        assert tm["type_description_hash"] == channels[tm["name"]].metadata["topic_type_hash"]
        assert entry["message_count"] == counts[tm["name"]] > 0
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == sum(counts.values())
    # Change one topic's QoS in metadata.yaml only: rosbags then drops its messages silently.
    path = bag / "metadata.yaml"
    data = yaml.safe_load(path.read_text())
    first = data["rosbag2_bagfile_information"]["topics_with_message_count"][0]
    profile = first["topic_metadata"]["offered_qos_profiles"][0]
    assert profile["reliability"] != "reliable"  # so the edit below is a change
    profile["reliability"] = "reliable"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    with AnyReader([bag]) as reader:
        lost = sum(
            1 for c, _, _ in reader.messages() if c.topic == first["topic_metadata"]["name"]
        )
    assert counts[first["topic_metadata"]["name"]] > 0 and lost == 0


def test_qos_yaml_has_the_rosbag2_layout():
    text = qos_profiles_yaml([QosProfile(depth=1, durability="transient_local")])
    assert text.splitlines()[:4] == [
        "- history: keep_last",
        "  depth: 1",
        "  reliability: reliable",
        "  durability: transient_local",
    ]
    assert "  deadline:\n    sec: 9223372036\n    nsec: 854775807" in text
    with REFERENCE.open("rb") as f:
        ref = make_reader(f).get_summary().channels
    rosout = next(c for c in ref.values() if c.topic == "/rosout").metadata
    (profile,) = parse_qos_yaml(rosout["offered_qos_profiles"])  # a version 8 string
    assert (profile.history, profile.durability, profile.lifespan) == (
        "unknown",
        "transient_local",
        (10, 0),
    )
    assert qos_profiles_yaml([profile]).count("\n") == rosout["offered_qos_profiles"].count("\n")


def test_concurrent_writers_lose_nothing(tmp_path):
    """Four threads writing at once: every message of each in the bag (the write rate is
    bench material: bench/bench_recorder.py)."""
    bag = tmp_path / "threads"
    data = serialize_message(String(data="x" * 16))
    per_thread, threads = 5000, 4
    with BagRecorder(bag) as rec:
        for i in range(threads):
            rec.add_topic(f"/t{i}", "std_msgs/msg/String")

        def work(i):
            for k in range(per_thread):
                rec.write(f"/t{i}", data, 1_000 + k)

        workers = [threading.Thread(target=work, args=(i,)) for i in range(threads)]
        for w in workers:
            w.start()
        for w in workers:
            w.join()
    with AnyReader([bag]) as reader:
        assert sorted(c.msgcount for c in reader.connections) == [per_thread] * threads


def test_bad_use_raises_clear_errors(tmp_path):
    rec = BagRecorder(tmp_path / "b")
    with pytest.raises(KeyError, match="add_topic"):
        rec.write("/nope", b"", 0)
    with pytest.raises(ValueError, match="package/msg/Name"):
        rec.add_topic("/x", "JointState")
    with pytest.raises(LookupError, match="no_such_pkg"):
        rec.add_topic("/x", "no_such_pkg/msg/Thing")
    with pytest.raises(ValueError, match="QoS preset"):
        rec.add_topic("/x", "std_msgs/msg/String", "fast")
    rec.close()
    rec.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        rec.add_topic("/y", "std_msgs/msg/String")
    with pytest.raises(FileExistsError, match="not empty"):
        BagRecorder(tmp_path / "b")


CHILD = """
import sys, time
from tendon_grasp_ros.bag.recorder import BagRecorder
bag, data = sys.argv[1], bytes.fromhex(sys.argv[2])
rec = BagRecorder(bag, config={"run": "killed"}, flush_period_s=0.2)
rec.add_topic("/experiment/phase", "std_msgs/msg/String")
for i in range(2000):
    rec.write("/experiment/phase", data, 1_000_000 + i)
rec.flush()
print("flushed 2000", flush=True)
for i in range(2000, 3000):
    rec.write("/experiment/phase", data, 1_000_000 + i)
print("wrote 3000", flush=True)
time.sleep(60)
"""


def read_line(proc, timeout_s=30.0) -> str:
    out: list[str] = []
    reader = threading.Thread(target=lambda: out.append(proc.stdout.readline()), daemon=True)
    reader.start()
    reader.join(timeout_s)
    assert out and out[0], f"child said nothing in {timeout_s} s: {proc.stderr.read1(4096)!r}"
    return out[0].strip()


def test_killed_recording_reads_up_to_the_kill_and_repairs(tmp_path):
    bag = tmp_path / "killed"
    data = serialize_message(String(data="ramp_up"))
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(bag), data.hex()],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ),
    )
    try:
        assert read_line(proc) == "flushed 2000"
        assert read_line(proc) == "wrote 3000"
        # The timer flush (0.2 s) brings the last 1000 to the file without an explicit flush.
        deadline = time.monotonic() + 10.0
        while len(scan_mcap(bag / "killed_0.mcap").messages) < 3000:
            assert time.monotonic() < deadline, "the periodic flush did not happen within 10 s"
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    mcap_path = bag / "killed_0.mcap"
    with mcap_path.open("rb") as f:
        times = []
        with pytest.raises(EndOfFile):  # no footer: the stream just ends
            for _, _, message in NonSeekingReader(f).iter_messages(log_time_order=False):
                times.append(message.log_time)
    assert times == [1_000_000 + i for i in range(3000)]
    assert read_metadata_yaml(bag)["message_count"] == 3000  # as of the last flush
    with pytest.raises(Exception, match="end magic"), AnyReader([bag]):
        pass  # rosbags needs the footer: hence repair_bag
    report = repair_bag(bag)
    assert not report.was_complete and report.message_count == 3000
    assert report.backup_path.exists()
    with mcap_path.open("rb") as f:
        reader = make_reader(f)
        assert reader.get_summary().statistics.message_count == 3000
        assert "tendon_grasp_ros" in {m.name for m in reader.iter_metadata()}
    with AnyReader([bag]) as reader:
        msgs = [reader.deserialize(raw, c.msgtype).data for c, _, raw in reader.messages()]
    assert msgs == ["ramp_up"] * 3000
    assert read_metadata_yaml(bag)["message_count"] == 3000
    assert repair_bag(bag).was_complete  # a second repair finds nothing to do

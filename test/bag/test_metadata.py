"""rosbag2 metadata (``bag/metadata.py``): the text written at every flush is, byte for byte,
the YAML dump of the mapping it describes, whatever the topics, counts and times, and it
follows every change of them."""

import random

import yaml

from tendon_grasp_ros.bag.metadata import NO_START_NS, BagInfo, TopicRecord, _dump
from tendon_grasp_ros.bag.qos import PRESETS, QosProfile


def dumped(info: BagInfo, wrapped: bool) -> str:
    d = info.to_dict()
    return _dump({"rosbag2_bagfile_information": d} if wrapped else d)


def random_info(rng: random.Random) -> BagInfo:
    topics = [
        TopicRecord(
            f"/topic_{k}/{rng.choice(['a', 'b'])}",
            rng.choice(["sensor_msgs/msg/JointState", "std_msgs/msg/String"]),
            [rng.choice(list(PRESETS.values())) for _ in range(rng.randrange(3))],
            f"RIHS01_{rng.getrandbits(64):016x}",
            rng.choice([0, 1, rng.randrange(10**9)]),
        )
        for k in range(rng.randrange(12))
    ]
    start = rng.choice([None, rng.randrange(2**62)])
    end = None if start is None else start + rng.randrange(10**12)
    custom = rng.choice([{}, {"tendon_grasp_ros": "x: 1", "note": "a b"}])
    return BagInfo(f"bag_{rng.randrange(100)}_0.mcap", topics, start, end, custom)


def test_the_text_is_the_dump_of_the_mapping_for_any_bag():
    rng = random.Random(7)
    for _ in range(200):
        info = random_info(rng)
        for wrapped in (True, False):
            assert info._yaml(wrapped) == dumped(info, wrapped)


def test_the_text_follows_new_counts_times_topics_and_custom_data(tmp_path):
    info = BagInfo("b_0.mcap")
    assert f"nanoseconds_since_epoch: {NO_START_NS}" in info.serialized()
    for k in range(5):
        info.topics.append(TopicRecord(f"/t{k}", "std_msgs/msg/String", [QosProfile()], "h"))
        for n, topic in enumerate(info.topics):
            topic.message_count += n + k
        info.start_ns, info.end_ns = 10**9, 10**9 + 10**6 * k
        assert info.serialized() == dumped(info, False)
        path = info.write_yaml(tmp_path)
        assert path.read_text() == dumped(info, True) + "\n"
        assert yaml.safe_load(path.read_text()) == {"rosbag2_bagfile_information": info.to_dict()}
    info.serialized()
    info.custom_data["added"] = "later"  # nothing else changed
    assert info.serialized() == dumped(info, False) and "added: later" in info.serialized()
    info.topics[0].qos.append(PRESETS["latched"])  # a profile added to a topic
    assert info.serialized() == dumped(info, False)

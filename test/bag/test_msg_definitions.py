"""Message definitions and type hashes (``bag/msg_definitions.py``) against two independent
sources: the schemas and hashes rosbag2 itself wrote into the reference bag, and rosbags'
own RIHS01 hashes of every type a trial records.

(rosbags can also generate a definition, but from its parsed types: the ``.msg`` text
without its comments, 12 characters for ``std_msgs/msg/String`` where rosbag2 writes the
file's 263. The schemas here are rosbag2's: the installed files, verbatim.)"""

from pathlib import Path

import pytest
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_typestore

from tendon_grasp_ros.bag.msg_definitions import (
    SEPARATOR,
    message_definition,
    normalize_type_name,
    split_type_name,
    type_hash,
)
from tendon_grasp_ros.nodes.experiment_node import STREAMS, theory_topics

REFERENCE = Path(__file__).resolve().parents[1] / "data" / "rosbag2_only_topics.mcap"


def recorded_types() -> list[str]:
    """Every message type the experiment node records."""
    kinds = {**STREAMS, **theory_topics("grasp_1")}.values()
    return sorted({f"{k.__module__.split('.')[0]}/msg/{k.__name__}" for k in kinds})


@pytest.fixture(scope="module")
def reference():
    with REFERENCE.open("rb") as f:
        summary = make_reader(f).get_summary()
    schemas = {s.name: s.data.decode() for s in summary.schemas.values()}
    hashes = {
        summary.schemas[c.schema_id].name: c.metadata["topic_type_hash"]
        for c in summary.channels.values()
    }
    return schemas, hashes


def definitions(schema: str) -> list[list[str]]:
    """A schema's type blocks, each as its lines without comments and blank lines."""
    return [
        [line for line in (raw.split("#", 1)[0].rstrip() for raw in block.splitlines()) if line]
        for block in schema.split(f"\n{SEPARATOR}\n")
    ]


@pytest.mark.parametrize(
    "type_name", ["rcl_interfaces/msg/Log", "rcl_interfaces/msg/ParameterEvent"]
)
def test_the_schema_is_the_one_rosbag2_writes(reference, type_name):
    """ParameterEvent depends on Parameter, ParameterValue and builtin_interfaces/Time:
    the nested definitions, their order and separators are rosbag2's, and each is the
    installed file's text, comments included. (The reference bag was recorded with an
    earlier release of the message packages, whose comments differ in a few words; its
    fields and hashes are the same.)"""
    schemas, hashes = reference
    ours, theirs = message_definition(type_name), schemas[type_name]
    assert definitions(ours) == definitions(theirs)
    assert ours.count(f"\n{SEPARATOR}\n") == theirs.count(f"\n{SEPARATOR}\n")
    assert ours.startswith(theirs.split("\n", 1)[0])  # the file's first (comment) line
    assert type_hash(type_name) == hashes[type_name]


def test_nested_types_follow_their_parent_once_each():
    text = message_definition("diagnostic_msgs/msg/DiagnosticArray")
    blocks = text.split(f"\n{SEPARATOR}\n")
    names = [b.splitlines()[0] for b in blocks[1:]]
    assert names == [
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
        "MSG: diagnostic_msgs/DiagnosticStatus",
        "MSG: diagnostic_msgs/KeyValue",
    ]
    assert len(names) == len(set(names))


@pytest.mark.parametrize("type_name", recorded_types())
def test_every_recorded_type_has_the_hash_rosbags_computes(type_name):
    store = get_typestore(Stores.ROS2_JAZZY)
    assert type_hash(type_name) == store.hash_rihs01(type_name)
    assert type_hash(type_name).startswith("RIHS01_")


def test_type_names_are_checked_and_normalized():
    assert split_type_name("sensor_msgs/JointState") == ("sensor_msgs", "JointState")
    assert normalize_type_name("sensor_msgs/JointState") == "sensor_msgs/msg/JointState"
    with pytest.raises(ValueError, match="package/msg/Name"):
        split_type_name("JointState")
    with pytest.raises(LookupError, match="no_such_msgs"):
        message_definition("no_such_msgs/msg/Thing")


def test_without_an_ament_prefix_the_interpreters_own_is_searched(monkeypatch):
    """A process started without the environment script (no ``AMENT_PREFIX_PATH``) finds the
    message packages where the venv's ROS wheels put them, ``<sys.prefix>/share``; one that
    is nowhere is refused in one line naming the fix."""
    import sys

    from tendon_grasp_ros.bag.msg_definitions import ament_prefixes, share_directory

    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    assert ament_prefixes() == [Path(sys.prefix)]
    assert share_directory("sensor_msgs") == Path(sys.prefix) / "share" / "sensor_msgs"
    with pytest.raises(LookupError) as err:
        share_directory("no_such_msgs")
    assert "\n" not in str(err.value) and "scripts/env.sh" in str(err.value)
    assert str(Path(sys.prefix)) in str(err.value)


@pytest.mark.rig
def test_a_node_started_without_the_environment_script_runs(tmp_path):
    """``python -m tendon_grasp_ros.nodes.experiment_node`` from a plain venv, with
    ``AMENT_PREFIX_PATH`` unset: the node records its bag (every schema found under the
    venv's prefix) and ends its trial (no rig: aborted), without a traceback."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "AMENT_PREFIX_PATH"}
    done = subprocess.run(
        [sys.executable, "-m", "tendon_grasp_ros.nodes.experiment_node", "--ros-args",
         "-p", "autostart:=true", "-p", "exit_when_done:=true", "-p", "rig_wait_s:=0.5",
         "-p", f"output_dir:={tmp_path}"],
        env=env, capture_output=True, text=True, timeout=90,
    )  # fmt: skip
    out = done.stdout + done.stderr
    assert "Traceback" not in out and "not installed in any ament prefix" not in out, out
    assert done.returncode == 1, out  # the trial ran and was aborted: no rig
    (bag,) = tmp_path.iterdir()
    assert (bag / "metadata.yaml").is_file() and list(bag.glob("*.mcap")), sorted(bag.iterdir())

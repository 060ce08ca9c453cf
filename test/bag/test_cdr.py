"""The exact CDR encoders of the rig's streams against rosbags' independent serializer."""

import numpy as np
import pytest

from tendon_grasp_ros.bag.cdr import encode_joint_state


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


@pytest.mark.parametrize("sec,nanosec", [(0, 0), (1797068226, 5_000_000), (7, 999_999_999)])
def test_clock_bytes_equal_an_independent_serializer(sec, nanosec):
    from tendon_grasp_ros.bag.cdr import encode_clock

    ts = _typestore()
    T = ts.types
    msg = T["rosgraph_msgs/msg/Clock"](
        clock=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
    )
    assert encode_clock(sec, nanosec) == bytes(ts.serialize_cdr(msg, "rosgraph_msgs/msg/Clock"))


#: Stamps (s since the epoch): whole seconds, fractions, and one a hair below the next second
#: (its nanoseconds are capped, not rounded up into a second of their own).
STAMPS = [0.0, 1797068226.25, 1797068226.0000001, 12.9999999999]


@pytest.mark.parametrize("t_s", STAMPS)
def test_the_rig_streams_published_as_bytes_carry_their_messages(t_s):
    """The controller and the JR3 publish CDR bytes built without a message object; rclpy's
    own decoder reads from them the message object the same arguments build, and rosbags
    reads them too (its serializer writes the same bytes back)."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from tendon_grasp_ros.nodes import ros_common as rc

    ts = _typestore()
    rng = np.random.default_rng(round(t_s))
    names = [f"f{k // 6 + 1}_t{k % 6 + 1}" for k in range(12)]
    effort = rng.normal(5.0, 3.0, 12)
    data = rc.joint_state_cdr(names, effort, t_s)
    assert deserialize_message(data, JointState) == rc.joint_state(names, effort, t_s)
    back = ts.deserialize_cdr(data, "sensor_msgs/msg/JointState")
    assert bytes(ts.serialize_cdr(back, "sensor_msgs/msg/JointState")) == data

    rows = np.vstack([rng.normal(size=(4, 12)), rng.random(12) > 0.5])  # a bool row too
    fields = ("setpoint_n", "error_n", "integral_a", "current_a", "saturated")
    data = rc.state_array_cdr(rows, fields, names)
    assert deserialize_message(data, Float64MultiArray) == rc.state_array(rows, fields, names)

    force, torque = rng.normal(size=3), rng.normal(size=3)
    data = rc.wrench_stamped_cdr(force, torque, t_s, "jr3_sensor")
    msg = deserialize_message(data, WrenchStamped)
    assert msg.header.stamp == rc.stamp(t_s) and msg.header.frame_id == "jr3_sensor"
    w = msg.wrench
    assert [w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z] == [
        *force.tolist(),
        *torque.tolist(),
    ]


def test_messages_are_serialized_as_the_wire_carries_them():
    """What the nodes record or publish as bytes has no stray bytes (rclpy's
    ``serialize_message`` leaves some after an empty float64 sequence: a JointState of
    efforts only, as every set-point is); bytes pass as they are; other types go through
    rclpy."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from tendon_grasp_ros.nodes import ros_common as rc

    ts = _typestore()
    setpoint = rc.joint_state(["f1_t1", "f1_t2"], [5.0, 6.5], 100.5)
    data = rc.serialize(setpoint)
    assert len(serialize_message(setpoint)) > len(data)  # the trap this avoids
    assert list(ts.deserialize_cdr(data, "sensor_msgs/msg/JointState").effort) == [5.0, 6.5]
    assert rc.serialize(data) is data
    assert rc.serialize(String(data="x")) == serialize_message(String(data="x"))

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

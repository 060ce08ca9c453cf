"""D-H forward kinematics and the fingertip Jacobian."""

import numpy as np
import pytest

from tendon_grasp_ros.theory.kinematics import (
    DHLink,
    check_posture,
    fingertip_jacobian,
    forward_kinematics,
)

FINGER = [DHLink(0.015, np.pi / 2), DHLink(0.05, 0.0), DHLink(0.04, 0.0)]


def test_planar_two_link_tip_by_hand():
    links = [DHLink(0.0, np.pi / 2), DHLink(0.05, 0.0), DHLink(0.04, 0.0)]
    q = np.radians([0.0, 30.0, 60.0])
    tip, _ = forward_kinematics(links, q)
    # Flexion plane is x-z: x = l2 cos q2 + l3 cos(q2+q3), z = l2 sin q2 + l3 sin(q2+q3).
    x = 0.05 * np.cos(q[1]) + 0.04 * np.cos(q[1] + q[2])
    z = 0.05 * np.sin(q[1]) + 0.04 * np.sin(q[1] + q[2])
    assert np.allclose(tip, [x, 0.0, z])


def test_jacobian_matches_finite_differences():
    q = np.radians([10.0, 40.0, 60.0])
    J = fingertip_jacobian(FINGER, q)
    h = 1e-7
    num = np.column_stack(
        [
            (forward_kinematics(FINGER, q + h * e)[0] - forward_kinematics(FINGER, q - h * e)[0])
            / (2 * h)
            for e in np.eye(3)
        ]
    )
    assert np.allclose(J, num, atol=1e-8)


def test_straight_finger_is_singular():
    J = fingertip_jacobian(FINGER, np.zeros(3))
    with pytest.raises(ValueError, match="singular"):
        check_posture(J)


def test_bent_finger_is_not_singular():
    assert check_posture(fingertip_jacobian(FINGER, np.radians([0, 40, 60]))) > 0.1


def test_posture_length_checked():
    with pytest.raises(ValueError, match="joint angles"):
        forward_kinematics(FINGER, np.zeros(2))

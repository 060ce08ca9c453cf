"""A plausible two-finger, twelve-tendon set-up for demos, benchmarks and tests.

Each finger is a planar-ish 3-joint finger with the naive 2N routing of the seed paper
(Sec. 2.3.1) on large pulleys; the Jacobians are fixed, well-conditioned postures
expressed in the object frame, the contact points 30 mm either side of the object origin.
"""

from __future__ import annotations

import numpy as np

from tendon_grasp_ros.hardware.sim.statics import SimFinger
from tendon_grasp_ros.theory.tendons import LARGE_PULLEY_M, moment_arm_matrix

#: Naive 2N routing (joints x tendons): each joint has its own flexor/extensor pair.
NAIVE_2N_SIGNS = np.array(
    [
        [1, -1, 1, -1, 1, -1],
        [0, 0, 1, -1, 1, -1],
        [0, 0, 0, 0, 1, -1],
    ]
)


def demo_fingers() -> list[SimFinger]:
    """Two fingers ``f1`` and ``f2`` with tendons ``f1_t1..f1_t6`` and ``f2_t1..f2_t6``."""
    R = moment_arm_matrix(NAIVE_2N_SIGNS, LARGE_PULLEY_M)
    J1 = np.array([[0.0, -0.05, -0.02], [0.09, 0.05, 0.02], [0.02, 0.01, 0.025]])
    J2 = np.array([[0.0, 0.05, 0.02], [-0.09, -0.05, -0.02], [0.02, 0.01, 0.025]])
    return [
        SimFinger(
            "f1", tuple(f"f1_t{k}" for k in range(1, 7)), J1, R, np.array([0.03, 0.0, 0.01])
        ),
        SimFinger(
            "f2", tuple(f"f2_t{k}" for k in range(1, 7)), J2, R, np.array([-0.03, 0.0, 0.01])
        ),
    ]

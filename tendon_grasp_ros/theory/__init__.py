"""The grasp-quality model of the seed paper (Sec. 2.2-2.3): numpy and scipy only."""

from tendon_grasp_ros.theory.force_sets import (
    FeasibleForceSet,
    ObjectForceSet,
    compute_feasible_force_set,
    intersect_with_cone,
    solve_tensions,
)
from tendon_grasp_ros.theory.friction import FrictionPyramid, friction_pyramid
from tendon_grasp_ros.theory.grasp import (
    FingerContact,
    GraspEvaluation,
    evaluate_grasp,
    object_wrench_map,
)
from tendon_grasp_ros.theory.kinematics import DHLink, fingertip_jacobian, forward_kinematics
from tendon_grasp_ros.theory.tendons import (
    LARGE_PULLEY_M,
    SMALL_PULLEY_M,
    fingertip_force,
    moment_arm_matrix,
)

__all__ = [
    "LARGE_PULLEY_M",
    "SMALL_PULLEY_M",
    "DHLink",
    "FeasibleForceSet",
    "FingerContact",
    "FrictionPyramid",
    "GraspEvaluation",
    "ObjectForceSet",
    "compute_feasible_force_set",
    "evaluate_grasp",
    "fingertip_force",
    "fingertip_jacobian",
    "forward_kinematics",
    "friction_pyramid",
    "intersect_with_cone",
    "moment_arm_matrix",
    "object_wrench_map",
    "solve_tensions",
]

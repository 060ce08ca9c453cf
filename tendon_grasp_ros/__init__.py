"""tendon_grasp_ros: the motor-array grasp test rig of a tendon-driven robotic hand."""

__version__ = "0.5.0"

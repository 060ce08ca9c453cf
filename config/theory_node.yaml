# Parameters of the theory node: `ros2 run tendon_grasp_ros theory_node --ros-args
# --params-file config/theory_node.yaml`. After `ros2 param set /theory_node design <name>`,
# call `ros2 service call /theory_node/recompute std_srvs/srv/Trigger` to republish.
# Every parameter is optional (a missing one takes the node's default); each is checked
# before the node starts: the study must load, design and grasp must be in it.
theory_node:
  ros__parameters:
    study: ""                    # study YAML path; empty: the package's config/study.yaml
    design: ""                   # a design of the study; empty: the study's default design
    grasp: ""                    # a grasp of the study; empty: every grasp of the study
    frame_id: jr3_sensor         # frame of the force-set marker (the object/sensor frame)
    marker_scale_m_per_n: 0.005  # [1e-06, 1] m/N; marker size: metres drawn per newton
    losses_file: ""              # a rig's measured losses (`tendon-grasp calibrate --out`):
                                 # predict what that rig measures; empty: none

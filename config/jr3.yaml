# jr3_node: the JR3 6-axis force/torque sensor under the object (ROS 2 params file).
# ros2 run tendon_grasp_ros jr3_node --ros-args --params-file config/jr3.yaml
# Every parameter is optional (a missing one takes the node's default); each is checked
# against the range in its comment before the node starts (a double with a dot: 1000.0).
jr3_node:
  ros__parameters:
    driver: pci                # pci: jr3pci receiver card | sim: the simulated rig (sim_rig)
    rig_config: ""             # rig.yaml (jr3 section: device, units); "": package default
    frame_id: jr3_sensor       # sensor frame = object frame; not empty
    publish_rate_hz: 250.0     # [1, 1000] Hz; /jr3/wrench rate (1000.0 holds 99 % only with
                               # thread_priority 49 and process_priority 10)
    thread_priority: 0         # [0, 99]; SCHED_FIFO priority of the stream's thread (below the
                               # control loop's); 0: normal scheduling; refused: normal, warned
    process_priority: 0        # [0, 98]; SCHED_FIFO priority of the process's other threads,
                               # below thread_priority; 0: normal scheduling
    filter_stage: 2            # [0, 6]; low-pass stage, n > 0 cuts at 500/4^(n-1) Hz
    tare_samples: 50           # [1, 10000]; readings averaged by ~/bias
    tare_on_start: false       # true | false; tare at start (only with the object unloaded)
    diagnostics_period_s: 1.0  # [0.1, 10] s
    autostart: true        # configure and activate at start; false: a managed node,
                           # unconfigured until `ros2 lifecycle set <node> configure`

# tension_controller: PI tension loop of the motor array (ROS 2 params file).
#   ros2 run tendon_grasp_ros tension_controller \
#     --ros-args --params-file config/tension_controller.yaml
# SI units, named in the keys. Gains, limits, pretension, ceiling and set-point timeout can be
# changed at run time (ros2 param set /tension_controller kp_a_per_n 0.08). Every parameter
# is optional (a missing one takes the node's default); each is checked against the range
# in its comment before the node starts: a double is written with a dot (100.0), every number
# must be finite (no .inf, .nan), and no value here or at run time can go beyond the rig's
# absolute limits (rig.yaml limits: tension_ceiling_n 30 N, current_limit_a 3 A,
# drivers_can_push false). A refused value stops the node with a one-line reason naming this
# file and the parameter, or fails the ros2 param set.
tension_controller:
  ros__parameters:
    driver: can                      # can: SocketCAN rig | sim: the simulated rig (sim_rig)
    rig_config: ""                   # rig.yaml (bus, DBC, channel map); "": package default
    can_interface: ""                # "" (rig.yaml bus.interface) or a python-can interface
    can_channel: ""                  # "": rig.yaml bus.channel (can0)
    tendon_names: [""]               # [""]: every tendon of rig.yaml channels; else names
    motor_channels: [-1]             # [-1]: channels from rig.yaml; else [0, 63] each, one per
                                     # tendon name
    rate_hz: 100.0                   # [10, 1000] Hz; control and sampling rate of the paper
    spin_margin_s: 0.002             # [0, 0.005] s; wake 2 ms early, poll to the deadline
    thread_priority: 0               # [0, 99]; SCHED_FIFO priority of the loop thread (50:
                                     # ros2_control's); 0: normal scheduling; refused: normal, warned
    process_priority: 0              # [0, 98]; SCHED_FIFO priority of the process's other threads,
                                     # below thread_priority (10 beside 50): in Python a thread holding
                                     # the interpreter lock must not wait behind a normal process; 0: normal
    kp_a_per_n: 0.05                 # [0, 10] A/N
    ki_a_per_n_s: 2.0                # [0, 100] A/(N s)
    antiwindup: back_calculation     # back_calculation | conditional_integration | none
    tracking_time_constant_s: 0.05   # [0.0001, 10] s; back calculation
    reference_time_constant_s: 0.01  # [0, 1] s; P and I act on (reference model - tension);
                                     # 0: raw error
    max_output_step_a: 0.06          # [0, 10] A; at most 0.06 A (0.6 N, 60 N/s) more per
                                     # step, stalls included (0: any)
    output_min_a: 0.0                # [-10, 10] A, >= 0: a tendon cannot push
                                     # (limits.drivers_can_push false)
    output_max_a: 2.9                # [0, 10] A, in (0, limits.current_limit_a = 3 A]; 29 N
                                     # at steady state
    pretension_n: 1.0                # [0, 10] N, below every ceiling; floor of every
                                     # set-point: strings never go slack
    tension_ceiling_n: [28.0]        # (0, 30] N each (limits.tension_ceiling_n); one value,
                                     # or one per tendon (designs go to 27.5 N)
    max_dt_s: 0.05                   # [0.001, 1] s; longer steps (a stall) count as this long
    torque_constant_nm_per_a: 0.06   # [0.0001, 10] N m/A; feed-forward: current =
                                     # tension * spool_radius / k_t
    spool_radius_m: 0.006            # [0.0001, 0.1] m
    setpoint_timeout_s: 0.5          # [0, 60] s; no set-point for this long: back to
                                     # pretension (0: never)
    stale_telemetry_s: 0.05          # [0.005, 1] s; older load-cell telemetry trips the motors
    diagnostics_period_s: 1.0        # [0.1, 10] s
    autostart: true              # configure and activate at start; false: a managed node,
                                 # unconfigured until `ros2 lifecycle set <node> configure`

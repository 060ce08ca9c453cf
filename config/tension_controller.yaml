# tension_controller: PI tension loop of the motor array (ROS 2 params file).
# ros2 run tendon_grasp_ros tension_controller --ros-args --params-file config/tension_controller.yaml
# SI units, named in the keys. Gains, limits, pretension, ceiling and set-point timeout can be
# changed at run time (ros2 param set /tension_controller kp_a_per_n 0.08). Every number must
# be finite (no .inf, .nan), and no value here or at run time can go beyond the rig's absolute
# limits (rig.yaml limits: tension_ceiling_n 30 N, current_limit_a 3 A, drivers_can_push false);
# a refused value stops the node with a one-line reason, or fails the ros2 param set.
tension_controller:
  ros__parameters:
    driver: can                      # can: SocketCAN rig | sim: the simulated rig (sim_rig)
    rig_config: ""                   # rig.yaml (bus, DBC, channel map); "": package default
    can_interface: ""                # "": rig.yaml bus.interface (socketcan)
    can_channel: ""                  # "": rig.yaml bus.channel (can0)
    tendon_names: [""]               # [""]: every tendon of rig.yaml channels
    motor_channels: [-1]             # [-1]: channels from rig.yaml; else one per tendon name
    rate_hz: 100.0                   # control and sampling rate of the seed paper
    spin_margin_s: 0.002             # wake 2 ms early and poll to the deadline (wall clock)
    kp_a_per_n: 0.05
    ki_a_per_n_s: 2.0
    antiwindup: back_calculation     # back_calculation | conditional_integration | none
    tracking_time_constant_s: 0.05   # back calculation
    reference_time_constant_s: 0.01  # P and I act on (reference model - tension); 0: raw error
    max_output_step_a: 0.06          # at most 0.06 A (0.6 N, 60 N/s) more per step, stalls included
    output_min_a: 0.0                # >= 0: a tendon cannot push (limits.drivers_can_push)
    output_max_a: 2.9                # 29 N at steady state; (0, limits.current_limit_a = 3 A]
    pretension_n: 1.0                # floor of every set-point, below every ceiling: strings
                                     # never go slack
    tension_ceiling_n: [28.0]        # one value, or one per tendon (designs go to 27.5 N);
                                     # each in (0, limits.tension_ceiling_n = 30 N]
    max_dt_s: 0.05                   # longer steps (a stall) are integrated as this long
    torque_constant_nm_per_a: 0.06   # feed-forward: current = tension * spool_radius / k_t
    spool_radius_m: 0.006
    setpoint_timeout_s: 0.5          # no set-point for this long: back to pretension
    stale_telemetry_s: 0.05          # load-cell telemetry older than this trips the motors
    diagnostics_period_s: 1.0

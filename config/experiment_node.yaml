# Parameters of the experiment node: `ros2 run tendon_grasp_ros experiment_node --ros-args
# --params-file config/experiment_node.yaml`. The defaults live once, in the code
# (experiment/request.py TrialSettings, with each rule's range); this file lists them with
# their ranges. Every parameter is optional; each is checked before the node starts (type:
# a double is written with a dot, range, choices, finite numbers, a known name).
experiment_node:
  ros__parameters:
    study: ""                      # study YAML; empty: the package's config/study.yaml
    grasp: grasp_1                 # grasp of the study
    design: ""                     # design of the study; empty: the study's selected design
    # the plan: a ramp up to each vertex pair's tensions, a hold, a ramp down, a rest
    pretension_n: 1.0              # [0, 100] N; every tendon between steps (<= the ceiling)
    ramp_up_s: 0.5                 # [0.01, 60] s
    hold_s: 1.0                    # [0.01, 600] s
    ramp_down_s: 0.5               # [0.01, 60] s
    rest_s: 0.0                    # [0, 600] s; at the pretension after each step
    max_steps: 0                   # [0, 100000]; steps of a quick subset; 0: every vertex pair
    subset: informative            # with max_steps: informative | first | random
    shuffle_seed: -1               # [-1, 2147483647]; random subset or order; < 0: plan order
    output_dir: runs               # directory of the bags
    bag_name: ""                   # empty: <time>_<grasp>_<design>
    rig_id: ""                     # the rig to run on; empty: the one rig on the graph
    # when a hold counts
    settle_s: 0.3                  # [0, 60] s; start of each hold not analysed
    tension_tolerance_n: 0.3       # [0, 10] N; each tendon's RMS error <= this ...
    tension_tolerance_fraction: 0.03  # [0, 1]; ... plus this fraction of its set-point
    min_sample_fraction: 0.5       # [0, 1]; of the tension and JR3 samples due
    min_valid_hold_fraction: 0.9   # [0, 1]; a run needs valid holds for this share of steps
    max_hold_retries: 1            # [0, 10]; a step with a rejected hold is run again
    # what aborts a trial
    pretension_settle_s: 1.0       # [0, 60] s at the pretension before the JR3 is tared
    liveness_periods: 20.0         # [2, 1000] control periods without a tension/JR3 sample
    min_controller_rate_fraction: 0.5  # [0, 1] of the controller's rate
    saturation_abort_s: 0.0        # [0, 60] s saturated; 0: the first saturated sample
    rig_wait_s: 60.0               # [0, 3600] s for the rig to come up after the start
    liveness_wall_s: 0.5           # [0.05, 60] s of wall time without a rig sample
    preflight: true                # check the rig before enabling (tendon-grasp preflight)
    preflight_override: false      # run on a failed pre-flight (recorded; result invalid)
    # the node
    autostart: false               # start by itself (as ~/start)
    exit_when_done: false          # exit after the trial
    progress_stdout: false         # print progress lines on stdout

# Simulated motor-array rig. SI units, named in the keys. Every motor/tendon value applies to
# all tendons alike. The losses (friction, load_cell calibration, mounting) are chosen within
# physical ranges so that the 18-test campaign reproduces the seed paper's Figs. 9 and 10
# (quality slope 0.70, volume^(1/5) slope 0.91): `python bench/bench_loss_model.py`. Every value is checked on load against the range in its
# comment (a key without "default" is required); an unknown key is refused.

physics_rate_hz: 1000.0     # [100, 100000] Hz; fixed physics step rate
seed: 0                     # [0, 4294967295], default 0; seed of the rig (gains, mountings) and, with each test's fingers, of its noise

motor:                      # DC motor + current-controlled driver, values at the spool shaft
  torque_constant_nm_per_a: 0.06      # (0, 10] N m/A; shaft torque per ampere (gear included)
  spool_radius_m: 0.006               # [0.0005, 0.1] m; winding radius: tension = k_t i / r
  rotor_inertia_kg_m2: 2.0e-6         # (0, 0.01] kg m^2; rotor + gear + spool at the shaft
  viscous_damping_nm_s_per_rad: 1.0e-3  # [0, 1] N m s/rad; bearing/gear viscous friction
  current_time_constant_s: 0.0005     # [0, 0.1] s; current loop of the driver (first order)
  overspeed_rad_per_s: 200.0          # (0, 10000] rad/s; driver faults (Overspeed) above it

tendon:                     # 0.4 mm braided polyester twine, ~0.5 m motor to finger
  stiffness_n_per_m: 3000.0           # (0, 1000000] N/m; tension per metre of stretch
  damping_n_s_per_m: 2.0              # [0, 1000] N s/m; a tendon cannot push (tension >= 0)

friction:                   # loss of tension between the load cell and the joints
  # capstan (default): each pulley a tendon passes keeps exp(-mu theta) of its tension
  # (Euler-Eytelwein). A tendon passes base_pulleys from its load cell to the finger base,
  # then pulleys_per_joint at every joint it wraps; the tension acting at a joint has passed
  # base + per_joint x (joints wrapped before it) + per_joint // 2 pulleys. With 3 and 3, a
  # tendon to the last joint passes 12 pulleys in all, as in the seed paper's reconfigurable
  # finger (Sec. 4: "as many as 12 pulleys"). mu 0.0042 over 180 deg: 0.987 per pulley, a
  # ball-bearing pulley's efficiency (0.98-0.995 for bearing pulleys); 0.89 at the last
  # joint of the longest routing.
  # Other models: none; uniform (every joint sees transmission_efficiency x the tension);
  # per_tendon (tendon_efficiencies by tendon name, the others transmission_efficiency);
  # per_pulley (pulley_efficiency per pulley, the count above).
  model: capstan                      # none | uniform | per_tendon | per_pulley | capstan
  transmission_efficiency: 0.7        # (0, 1], default 0.7; uniform, per_tendon
  tendon_efficiencies: {}             # per_tendon: tendon name (f1_t1 ...) to efficiency, each
                                      # (0, 1]; default empty
  pulley_efficiency: 0.97             # (0, 1], default 0.97; per_pulley: factor per pulley
  pulley_friction_coefficient: 0.0042 # [0, 0.5], default 0.005; capstan: mu of one pulley
  wrap_angle_deg: 180.0               # [0, 720] deg, default 180; capstan: wrap per pulley
  base_pulleys: 3                     # [0, 50], default 0; load cell to finger base
  pulleys_per_joint: 3                # [1, 10], default 1; guide, joint pulley, guide

load_cell:                  # Interface SML-25 + amplifier, motor side; each channel reads
  noise_std_n: 0.01                   # [0, 10] N;      gain x tension + offset + noise
  offset_n: 0.0                       # [-100, 100] N, default 0
  resolution_n: 0.002                 # [0, 1] N; quantization step (0: none)
  # Calibration error of each channel, drawn once from the seed: gain 1 + N(0, std). The
  # cell sits under a routing pulley, so its reading depends on the tendon's wrap there: a
  # few per cent per channel. The offset cancels in the JR3 tare at the pretension.
  gain_error_std: 0.03                # [0, 0.2], default 0
  offset_error_std_n: 0.05            # [0, 5] N, default 0; offset N(offset_n, std)

mounting:                   # how fingers and JR3 sit, fixed per mounting; default: as designed
  # Each fingertip ball seats off its designed contact point by N(0, std) per axis, drawn
  # from the seed and the finger's design and placement (every test of a campaign is its own
  # mounting; a rerun the same one), or exactly contact_offsets_m ([x, y, z] per finger, in
  # the grasp's order). 1.5 mm: a printed socket and a finger base placed by hand.
  contact_offset_std_m: 0.0015        # [0, 0.005] m, default 0
  contact_offsets_m: []               # each axis [-0.005, 0.005] m, default [] (drawn)
  # The JR3 frame against the object frame: roll, pitch, yaw (deg, fixed axes) and its
  # origin in the object frame (m): the object printed and bolted on by hand.
  jr3_rotation_deg: [0.3, -0.4, 0.5]  # [-5, 5] deg each, default 0
  jr3_offset_m: [0.002, 0.001, 0.0015]  # [-0.01, 0.01] m each, default 0

jr3:                        # 6-axis sensor under the object; frame = object frame
  force_full_scale_n: [100.0, 100.0, 200.0]  # (0, 10000] N each
  torque_full_scale_nm: [5.0, 5.0, 5.0]      # (0, 1000] N m each
  force_noise_std_n: 0.02                    # [0, 100] N
  torque_noise_std_nm: 0.0005                # [0, 10] N m
  force_bias_n: [0.3, -0.2, 1.5]             # each within +-force_full_scale_n of its axis;
                                             # offset of the unloaded sensor (tare removes it)
  torque_bias_nm: [0.01, -0.02, 0.005]       # each within +-torque_full_scale_nm of its axis
  near_saturation_fraction: 0.9              # (0, 1], default 0.9
  filter_stage: 0                            # [0, 6], default 0; stage n cuts at 500/4^(n-1) Hz

firmware:                   # simulated motor-driver firmware on the virtual CAN bus
  telemetry_rate_hz: 200.0            # [1, 10000] Hz, <= physics_rate_hz
  heartbeat_timeout_s: 0.5            # [0, 60] s; motors disabled without heartbeat (0: off)
  flag_stale_load_cell: true          # default true; a frozen load cell is flagged in its
                                      # telemetry (LoadCellStale) from the next frame on;
                                      # false: its reading repeats unflagged, as from drivers
                                      # without the bit (the host's slower check then tells it)

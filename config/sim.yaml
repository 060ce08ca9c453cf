# Simulated motor-array rig. SI units, named in the keys. Every motor/tendon/load-cell value
# applies to all tendons alike. Every value is checked on load against the range in its
# comment (a key without "default" is required); an unknown key is refused.

physics_rate_hz: 1000.0     # [100, 100000] Hz; fixed physics step rate
seed: 0                     # [0, 4294967295], default 0; seed of all noise and frame drops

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

friction:                   # loss between load cell and the joints
  model: uniform                      # none | uniform | per_pulley
  transmission_efficiency: 0.7        # (0, 1], default 0.7; uniform: joints see 0.7 x tension
  pulley_efficiency: 0.97             # (0, 1], default 0.97; per_pulley: factor per pulley
  base_pulleys: 2                     # [0, 50], default 0; per_pulley: before the first joint

load_cell:                  # Interface SML-25 + amplifier, motor side
  noise_std_n: 0.01                   # [0, 10] N
  offset_n: 0.0                       # [-100, 100] N, default 0
  resolution_n: 0.002                 # [0, 1] N; quantization step (0: none)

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

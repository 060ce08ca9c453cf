# Rig configuration: the CAN bus of the motor array, its frame layout, the tendon -> motor
# channel map, the safety checks of the motor-array driver, and the JR3 receiver card.
# Units are SI and in the key names. Every value is checked on load against the range in
# its comment (a key without "default" is required); an unknown key is refused.

bus:
  interface: socketcan      # socketcan | virtual | pcan | kvaser | slcan | vector | gs_usb
  channel: can0             # SocketCAN device
  bitrate_bps: 1000000      # [10000, 8000000], default 1000000; set with `ip link`

dbc_file: tendon_rig.dbc    # frame layout; an existing file, relative to this file

# Tendon name -> motor channel (MotorCommand_NN / MotorTelemetry_NN in the DBC), each
# channel [0, 63] and used once. Order here is the order in which tensions are reported.
# Finger 1 then finger 2.
channels:                   # one or more tendons, by name
  f1_t1: 0                  # [0, 63]
  f1_t2: 1
  f1_t3: 2
  f1_t4: 3
  f1_t5: 4
  f1_t6: 5
  f2_t1: 6
  f2_t2: 7
  f2_t3: 8
  f2_t4: 9
  f2_t5: 10
  f2_t6: 11

# The rig's absolute limits. No parameter, params file or service can raise a controller
# limit above these; each is checked on load against a physical maximum hard-coded in
# hardware/rig_config.py (load cells 100 N, motor drivers 10 A).
limits:
  # Most any tendon may be asked to carry (N), the bound of every set-point ceiling. 30 N is
  # what 3 A holds at steady state (k_t / r = 0.06 / 0.006 = 10 N/A): just above the
  # controller's 28 N ceiling and the designs' 27.5 N, far below the SML-25 load cells'
  # 111 N. Raise it only as far as the 0.4 mm braided polyester tendon is rated.
  tension_ceiling_n: 30.0   # (0, 100] N
  current_limit_a: 3.0      # (0, 10] A; drivers' absolute current limit: bounds output_max_a
  drivers_can_push: false   # true | false; a tendon cannot push: output_min_a >= 0

motor:
  current_limit_a: 3.0                    # (0, 10] A, <= limits.current_limit_a, default
                                          # limits.current_limit_a; operating limit: |command|
                                          # above it is refused by the driver
  heartbeat_period_s: 0.02                # [0.001, 1] s, < telemetry_timeout_s; host heartbeat
  telemetry_timeout_s: 0.1                # [0.001, 10] s; older telemetry of an enabled
                                          # channel trips it
  telemetry_skew_s: 0.012                 # [0, 10] s, default 0.012; a channel whose latest
                                          # frame is this much older than the bus's newest
                                          # trips (0: off): more than one telemetry period of
                                          # the drivers (5 ms at 200 Hz), on bus timestamps
  max_consecutive_lost_frames: 5          # [0, 10000], default 5; a counter gap above this
                                          # trips (0: off)
  frozen_load_cell_frames: 10             # [0, 10000], default 10; identical tension for this
                                          # many frames ... (0: off); with 0.01 N of noise at
                                          # 0.002 N resolution, 10 equal readings in a row
                                          # happen by chance about once in 1e11 frames;
                                          # for drivers without the DBC's LoadCellStale
                                          # bit (with it, the next frame trips)
  frozen_load_cell_current_change_a: 0.1  # [0, 10] A, default 0.1; ... while motor current
                                          # moved by more than this
  broken_tendon_tension_n: 0.2            # [0, 100] N, default 0.2; tension below this ...
  broken_tendon_current_a: 0.3            # [0, 10] A, default 0.3; ... with current above this
  broken_tendon_frames: 20                # [0, 10000], default 20; ... for this many frames
                                          # trips (0: off)
  broken_tendon_taut_n: 1.0               # [0, 100] N, default 1.0; a tendon that read at
                                          # least this just before it went slack ...
  broken_tendon_sudden_frames: 2          # [0, 10000], default 2; ... trips after this many
                                          # slack, driven frames (0: off): a taut tendon does
                                          # not go slack within 10 ms unless it breaks

jr3:
  device: /dev/jr3                # character device of the jr3pci kernel driver
  sensor_index: 0                 # [0, 3], default 0; sensor on the receiver card
  filter_stage: 2                 # [0, 6], default 2; low-pass stage, n>0 cuts at 500/4^(n-1) Hz
  force_unit_n: 1.0               # (0, 100] N, default 1.0; one full-scale force unit (metric: N)
  torque_unit_nm: 0.1             # (0, 100] N m, default 0.1; one full-scale torque unit (dN*m)
  ioctl_commands_per_sensor: 10   # [10, 11], default 10; 10: original jr3pci, 11: with
                                  # SET_FULL_SCALES
  near_saturation_fraction: 0.9   # (0, 1], default 0.9; above this fraction of full scale: flagged
  tare_samples: 50                # [1, 100000], default 50; readings averaged by tare()

sim:
  bus_channel: tendon_rig_sim     # python-can virtual channel of the simulated rig

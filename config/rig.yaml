# Rig configuration: the CAN bus of the motor array, its frame layout, the tendon -> motor
# channel map, the safety checks of the motor-array driver, and the JR3 receiver card.
# Units are SI and in the key names.

bus:
  interface: socketcan      # python-can interface: socketcan on the rig
  channel: can0             # SocketCAN device
  bitrate_bps: 1000000      # set on the device with `ip link`; used by interfaces that need it

dbc_file: tendon_rig.dbc    # frame layout; relative to this file

# Tendon name -> motor channel (MotorCommand_NN / MotorTelemetry_NN in the DBC).
# Order here is the order in which tensions are reported. Finger 1 then finger 2.
channels:
  f1_t1: 0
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
  tension_ceiling_n: 30.0
  current_limit_a: 3.0      # drivers' absolute current limit (A): bounds output_max_a
  drivers_can_push: false   # a tendon cannot push: no negative current command (output_min_a >= 0)

motor:
  current_limit_a: 3.0                    # operating limit, <= limits.current_limit_a: |command|
                                          # above it is refused by the driver
  heartbeat_period_s: 0.02                # host heartbeat and watchdog check period
  telemetry_timeout_s: 0.1                # older telemetry on an enabled channel trips it
  max_consecutive_lost_frames: 5          # counter gap above this trips (0: off)
  frozen_load_cell_frames: 40             # identical tension for this many frames ... (0: off)
  frozen_load_cell_current_change_a: 0.1  # ... while motor current moved by more than this
  broken_tendon_tension_n: 0.2            # tension below this ...
  broken_tendon_current_a: 0.3            # ... with motor current above this ...
  broken_tendon_frames: 20                # ... for this many frames trips (0: off)

jr3:
  device: /dev/jr3                # character device of the jr3pci kernel driver
  sensor_index: 0                 # sensor on the receiver card (0..3)
  filter_stage: 2                 # low-pass stage 0 (none) .. 6; stage n>0 cuts at 500/4^(n-1) Hz
  force_unit_n: 1.0               # SI value of one full-scale force unit (metric sensor: N)
  torque_unit_nm: 0.1             # SI value of one full-scale torque unit (metric: dN*m)
  ioctl_commands_per_sensor: 10   # 10: original jr3pci ioctl table; 11 with SET_FULL_SCALES
  near_saturation_fraction: 0.9   # |reading| above this fraction of full scale is flagged
  tare_samples: 50                # readings averaged by tare()

sim:
  bus_channel: tendon_rig_sim     # python-can virtual channel of the simulated rig

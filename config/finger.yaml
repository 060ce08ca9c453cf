# Geometry of one reconfigurable finger (both fingers are identical).
#
# ASSUMPTIONS: the seed paper shows the finger only in its Fig. 1, which is not in the text.
# The values below are plausible for a human-sized finger and are all configurable:
#   joint 1: abduction-adduction at the base, its axis z0 pointing "up" in the finger base
#            frame; a 15 mm link to the flexion axis (standard D-H a_1, twist 90 deg);
#   joint 2: MCP flexion, proximal phalanx 50 mm;
#   joint 3: PIP flexion, middle + distal phalanx with the fingertip ball, 40 mm.
# Convention: standard (distal) Denavit-Hartenberg, A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i).
#
# Every value is checked on load against the range in its comment (SI units; a key without
# "default" is required). A link also takes theta_offset_deg, [-180, 180] deg, default 0.
finger:
  joint_names: [abduction, mcp_flexion, pip_flexion]  # 3 names, each once; default these
  links:                # exactly 3 D-H links, from the base
    - a_m: 0.015        # [0, 0.2] m; link length (a finger's links are 15-50 mm)
      alpha_deg: 90.0   # [-180, 180] deg, default 0; link twist
      d_m: 0.0          # [-0.2, 0.2] m, default 0; link offset along z
    - a_m: 0.050        # [0, 0.2] m
      alpha_deg: 0.0    # [-180, 180] deg, default 0
      d_m: 0.0          # [-0.2, 0.2] m, default 0
    - a_m: 0.040        # [0, 0.2] m
      alpha_deg: 0.0    # [-180, 180] deg, default 0
      d_m: 0.0          # [-0.2, 0.2] m, default 0
  # Centre of the fingertip ball in the last D-H frame (m).
  tip_offset_m: [0.0, 0.0, 0.0]  # [-0.05, 0.05] m each, default 0

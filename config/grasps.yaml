# The two finger placements of the seed paper's Fig. 2 (object frame: origin at the object
# centre, which is the JR3 sensor origin; z up along the sensor axis).
#
# ASSUMPTIONS: Fig. 2 is not in the text. Both grasps put the two ball-and-socket fingertips
# on opposite sides of a 40 mm wide printed object, each pushing through its contact normal
# (pointing into the object); all values are configurable:
#   grasp_1: opposition pinch, contacts on the x axis, both fingers flexing in the x-z plane;
#   grasp_2: offset pinch, contacts 5 mm above/below the x axis, both fingers rolled 90 deg
#            about the grasp axis (flexing in a horizontal plane).
# base_rpy_deg: orientation of the finger base frame (D-H frame 0) in the object frame,
#   fixed-axis roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)). The base position follows
#   from the posture and the contact point, so it is not given.
# mu: Coulomb friction (0.5 in the paper); cone_faces: friction pyramid faces (GraspIt: 8);
# torque_scale_m: torque scaling length L, (0, 0.5] m (omitted: the largest contact radius).
# tangent (optional): a 3-vector across the normal, the first edge of the friction pyramid.
#
# Every value is checked on load against the range in its comment (SI units, angles in deg;
# a key without "default" is required); the ranges of grasp_1 hold for every grasp.
grasps:                 # one or more grasps, by name
  grasp_1:
    description: Opposition pinch (Fig. 2, grasp 1)  # free text, default ""
    mu: 0.5             # (0, 2]; required: friction depends on object and fingertip
    cone_faces: 8       # [3, 64], default 8
    fingers:            # exactly 2 (the rig's two fingers; one contact cannot hold)
      - name: finger_1                          # default finger_<k>
        posture_deg: [0.0, 40.0, 60.0]          # [-180, 180] deg each; not singular
        base_rpy_deg: [0.0, 0.0, 180.0]         # [-180, 180] deg each; roll, pitch, yaw
        contact_point_m: [-0.020, 0.0, 0.0]     # [-0.2, 0.2] m each, 0.001-0.2 m from the centre
        contact_normal: [1.0, 0.0, 0.0]         # [-1, 1] each, not zero; into the object
      - name: finger_2
        posture_deg: [0.0, 40.0, 60.0]
        base_rpy_deg: [0.0, 0.0, 0.0]
        contact_point_m: [0.020, 0.0, 0.0]
        contact_normal: [-1.0, 0.0, 0.0]
  grasp_2:
    description: Offset pinch, fingers rolled 90 deg (Fig. 2, grasp 2)
    mu: 0.5
    cone_faces: 8
    fingers:
      - name: finger_1
        posture_deg: [0.0, 40.0, 60.0]
        base_rpy_deg: [90.0, 0.0, 180.0]
        contact_point_m: [-0.020, 0.0, -0.005]
        contact_normal: [1.0, 0.0, 0.0]
      - name: finger_2
        posture_deg: [0.0, 40.0, 60.0]
        base_rpy_deg: [90.0, 0.0, 0.0]
        contact_point_m: [0.020, 0.0, 0.005]
        contact_normal: [-1.0, 0.0, 0.0]

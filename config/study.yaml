# The default study: the finger, the two grasps of the seed paper's Fig. 2 and the designs.
# Each section is a path (relative to this file) or an inline mapping; each is required.
# Every file is checked on load: a key given twice or not known, or a value out of the
# range in its comment, is refused, naming the file and the key.
finger: finger.yaml     # a path or a mapping with the finger
grasps: grasps.yaml     # a path or a mapping of grasp name -> grasp
designs: designs.yaml   # a path or a mapping of design name -> design
# The design evaluated when none is named: the naive 2N design of Sec. 2.3.1.
design: naive_2n        # a name of designs.yaml, default the first design

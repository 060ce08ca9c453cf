# The 18 tests of the seed paper's experiments (Sec. 2.4): the four pulley-optimized
# designs with even and with optimized tensions, and the unoptimized naive 2N design, each
# in both grasps. Design names refer to designs.yaml, grasp names to grasps.yaml (of the
# package's study.yaml); an unknown or repeated name is refused on load.
campaign:
  grasps: [grasp_1, grasp_2]  # one or more grasps of grasps.yaml, each once
  designs:                    # one or more designs of designs.yaml, each once
    - best_n1_pulleys
    - best_n1_optimized
    - best_n2_pulleys
    - best_n2_optimized
    - best_2n_pulleys
    - best_2n_optimized
    - naive_2n_pulleys
    - naive_2n_optimized
    - naive_2n

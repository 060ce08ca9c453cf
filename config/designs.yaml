# Finger designs. routing: sign matrix, rows = joints from the base (abduction, MCP, PIP),
# columns = tendons; +1/-1 the sign of the joint torque when the tendon pulls, 0 where the
# tendon does not cross the joint. pulleys: L (8 mm) or S (4.4 mm) per entry, or one letter
# for all. Tensions: max_tensions_n per tendon, or tension_sum_n split evenly.
#
# Every value is checked on load against the range in its comment (SI units; a key without
# "default" is required); the ranges of naive_2n hold for every design.
designs:                # one or more designs, by name
  naive_2n:
    description: Naive 2N design of Sec. 2.3.1, large pulleys, even tensions (60 N per finger).
    routing:            # 3 rows of 4 to 6 tendons (N+1 to 2N); each tendon crosses a joint
      - [1, -1, 1, -1, 1, -1]   # each of {-1, 0, 1}
      - [0, 0, 1, -1, 1, -1]
      - [0, 0, 0, 0, 1, -1]
    pulleys: L          # L, S or a radius in (0, 0.05] m each; '-' where no tendon crosses
    tension_sum_n: 60.0  # (0, 1000] N; or max_tensions_n, (0, 1000] N each (one of the two)

  # The designs of the paper's experiments (Sec. 2.4): the best routing of each family and the
  # naive 2N design, each with its optimized pulley sizes, with even and with optimized
  # maximal tensions. Produced by `tendon-grasp reproduce --seed 0` with the assumed finger
  # and grasps of this directory while equal fitness values were still told apart by their
  # last bits; the study now takes the first of equals, starts the MCMC of the best N+1
  # pulleys and of the best N+2 and 2N routings from other designs of the same fitness and
  # ends elsewhere (docs/theory.md, "The design study"). Rerun it after changing them.
  best_n1_pulleys:
    description: best N+1 routing, optimized pulleys, even tensions
    routing:
      - [-1, 1, 1, -1]
      - [0, -1, 1, 1]
      - [0, 0, 1, -1]
    pulleys:
      - [L, L, S, S]
      - [-, S, L, L]
      - [-, -, L, S]
    tension_sum_n: 60.0
  best_n1_optimized:
    description: best N+1 routing, optimized pulleys and tensions
    routing:
      - [-1, 1, 1, -1]
      - [0, -1, 1, 1]
      - [0, 0, 1, -1]
    pulleys:
      - [L, L, S, S]
      - [-, S, L, L]
      - [-, -, L, S]
    max_tensions_n: [17.0756, 2.6182, 26.464, 13.8422]  # (0, 1000] N each, one per tendon
  best_n2_pulleys:
    description: best N+2 routing, optimized pulleys, even tensions
    routing:
      - [-1, 1, -1, 1, 1]
      - [0, -1, 1, 1, 1]
      - [0, 0, 0, 1, -1]
    pulleys:
      - [L, L, L, L, L]
      - [-, S, L, L, S]
      - [-, -, -, L, L]
    tension_sum_n: 60.0
  best_n2_optimized:
    description: best N+2 routing, optimized pulleys and tensions
    routing:
      - [-1, 1, -1, 1, 1]
      - [0, -1, 1, 1, 1]
      - [0, 0, 0, 1, -1]
    pulleys:
      - [L, L, L, L, L]
      - [-, S, L, L, S]
      - [-, -, -, L, L]
    max_tensions_n: [17.003, 0.0768, 16.7941, 22.3755, 3.7506]
  best_2n_pulleys:
    description: best 2N routing, optimized pulleys, even tensions
    routing:
      - [1, -1, -1, -1, 1, -1]
      - [0, 0, 1, -1, 1, 1]
      - [0, 0, 0, 0, 1, -1]
    pulleys:
      - [S, L, S, S, S, L]
      - [-, -, L, S, L, S]
      - [-, -, -, -, L, L]
    tension_sum_n: 60.0
  best_2n_optimized:
    description: best 2N routing, optimized pulleys and tensions
    routing:
      - [1, -1, -1, -1, 1, -1]
      - [0, 0, 1, -1, 1, 1]
      - [0, 0, 0, 0, 1, -1]
    pulleys:
      - [S, L, S, S, S, L]
      - [-, -, L, S, L, S]
      - [-, -, -, -, L, L]
    max_tensions_n: [10.7083, 11.1102, 11.8058, 0.2098, 21.0793, 5.0866]
  naive_2n_pulleys:
    description: naive 2N routing, optimized pulleys, even tensions
    routing:
      - [1, -1, 1, -1, 1, -1]
      - [0, 0, 1, -1, 1, -1]
      - [0, 0, 0, 0, 1, -1]
    pulleys:
      - [L, L, S, L, S, L]
      - [-, -, L, S, L, S]
      - [-, -, -, -, L, L]
    tension_sum_n: 60.0
  naive_2n_optimized:
    description: naive 2N routing, optimized pulleys and tensions
    routing:
      - [1, -1, 1, -1, 1, -1]
      - [0, 0, 1, -1, 1, -1]
      - [0, 0, 0, 0, 1, -1]
    pulleys:
      - [L, L, S, L, S, L]
      - [-, -, L, S, L, S]
      - [-, -, -, -, L, L]
    max_tensions_n: [0.2649, 21.1083, 16.9375, 0.0388, 17.9765, 3.674]

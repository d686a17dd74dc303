# The paper's case 1 (4-room ring, problems/paper_case1.yaml: same model, X, grid and
# decompositions) with a reach-and-stay specification: bring every room into [20.5, 21.5]
# and keep it there, never leaving X.  `symctl compare` prints the three decompositions.
#
# Compositionally (README, "Specifications"), each subsystem sigma first keeps its own room
# in [20.5, 21.5] with its observed neighbours anywhere in X, then steers its room there.
# That first step is impossible here: T_i(t+1) = T_i + 0.45 (T_(i-1) + T_(i+1) - 2 T_i) - ...,
# and every room has a neighbour whose X_j is at least 3 wide (X_1 = [17, 22], X_2 and
# X_3 3 wide), which alone spreads the next T_i over 0.45 * 3 = 1.35 > 1 = the target's
# width.  So every D_sigma is empty and overlapping and local are empty: an honest limit of
# the compositional construction, not of the problem; the centralized controller knows
# every room and reaches the target from every cell of the safety domain.
# (A target the rooms can hold with their neighbours anywhere in X, e.g. T1 in [20, 21.5]
# alone, gives overlapping 8710 cells: tests/pipeline/test_attract.py.)
#
# Expected (`expect:`):
#   centralized: 8900 cells, within 2 steps.  At most 8900: a reach-and-stay controller keeps
#     x in X forever, so its domain lies in the maximal safety domain, Table 1's 8900.  At
#     least 8900, within 2 steps: symctl's controller, checked as a certificate on the naive
#     abstraction of tests/naive.py (from every cell, an allowed input whose successors all
#     have a smaller value; at value 0, successors of value 0 inside the target); and no
#     cell of value 2 reaches the target in one step (tests/pipeline/test_attract.py).
#   overlapping, local: 0 (the argument above; brute force at a coarse grid).
name: paper-case1-reach
description: Case 1 ring, reach and stay in [20.5, 21.5] per room (centralized vs overlapping vs local)
constants: {alpha: 0.45, beta: 0.045, gamma: 0.09, Te: -1.0, Th: 50.0}
states:
  T1: {range: [17, 22], cells: 10}
  T2: {range: [19, 22], cells: 10}
  T3: {range: [20, 23], cells: 10}
  T4: {range: [20, 22], cells: 10}
inputs:
  u1: {range: [0, 0.6], values: 4}
  u2: {range: [0, 0.6], values: 4}
  u3: {range: [0, 0.6], values: 4}
  u4: {range: [0, 0.6], values: 4}
dynamics:
  T1: "T1 + alpha*(T2 + T4 - 2*T1) + beta*(Te - T1) + gamma*(Th - T1)*u1"
  T2: "T2 + alpha*(T3 + T1 - 2*T2) + beta*(Te - T2) + gamma*(Th - T2)*u2"
  T3: "T3 + alpha*(T4 + T2 - 2*T3) + beta*(Te - T3) + gamma*(Th - T3)*u3"
  T4: "T4 + alpha*(T1 + T3 - 2*T4) + beta*(Te - T4) + gamma*(Th - T4)*u4"
# rounding: nearest, as in problems/paper_case1.yaml (the same rows), so that Table 1's 8900
# bounds the centralized domain below; with the sound default, `outward`, the centralized
# domain is 8,880 cells (2 steps), inside the certified safety domain of the same size
# (README, "Certified rounding"), and the compositional ones stay empty.
reach: {method: monotone, rounding: nearest}
decompositions:
  centralized:            # S_c^1: one subsystem, I = I^c = J = all
    - {controlled: [T1, T2, T3, T4], inputs: [u1, u2, u3, u4]}
  overlapping:            # S_c^2: one per room, observing both neighbours
    - {controlled: [T1], observed: [T4, T2], inputs: [u1]}
    - {controlled: [T2], observed: [T1, T3], inputs: [u2]}
    - {controlled: [T3], observed: [T2, T4], inputs: [u3]}
    - {controlled: [T4], observed: [T3, T1], inputs: [u4]}
  local:                  # S_c^3: one per room, no overlap
    - {controlled: [T1], inputs: [u1]}
    - {controlled: [T2], inputs: [u2]}
    - {controlled: [T3], inputs: [u3]}
    - {controlled: [T4], inputs: [u4]}
specification:
  kind: reach_and_stay
  target: {T1: [20.5, 21.5], T2: [20.5, 21.5], T3: [20.5, 21.5], T4: [20.5, 21.5]}
expect:
  centralized: {domain: 8900, max_steps: 2}
  overlapping: {domain: 0, subsystem_domains: [0, 0, 0, 0]}
  local: {domain: 0, subsystem_domains: [0, 0, 0, 0]}

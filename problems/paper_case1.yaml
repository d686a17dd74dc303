# Meyer, Girard, Witrant: "Compositional abstraction and safety synthesis using
# overlapping symbolic models", Section 6, case 1 (circular building, 4 rooms).
# Rows in the paper's textbook form.  Evaluated in the order written, lambda_T = 20
# gives |dom C_c^1| = 145200, the exact-arithmetic answer; the paper's 145180 comes
# from the matrix-product order, see paper_case1_matrix_order.yaml and the README.
# Table 1's rows: symctl compare problems/paper_case1.yaml --cells 5|10|20 --values 3|4
name: paper-case1
description: Circular building, 4 rooms (paper, section 6, case 1)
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
# rounding: nearest, on purpose: the paper's Table 1 was computed in plain float
# round-to-nearest arithmetic, and this file reproduces it.  Nearest is not certified (a bound
# may be off by an ulp at a near-tie); omit `rounding` to get the sound default, `outward`
# (README, "Certified rounding").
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
expect:                   # at the file's grid (cells 10, values 4): Table 1's middle row
  centralized: {domain: 8900, subsystem_domains: [8900], max_seconds: 60}
  overlapping: {domain: 8710, subsystem_domains: [1000, 1000, 1000, 871], max_seconds: 60}
  local: {domain: 0, subsystem_domains: [10, 0, 10, 0], max_seconds: 60}

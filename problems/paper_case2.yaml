# Meyer, Girard, Witrant, Section 6, case 2: a circular building of 20 rooms,
# X = [19, 21]^20, lambda_T = 10, lambda_u = 5, written as an index family.
# T[i+1] and T[i-1] wrap around the ring (the index is cyclic by default).
name: paper-case2
description: Circular building, 20 rooms (paper, section 6, case 2)
constants: {alpha: 0.45, beta: 0.045, gamma: 0.09, Te: -1.0, Th: 50.0}
index: {i: 20}
states:
  T[i]: {range: [19, 21], cells: 10}
inputs:
  u[i]: {range: [0, 0.6], values: 5}
dynamics:
  T[i]: "T[i] + alpha*(T[i+1] + T[i-1] - 2*T[i]) + beta*(Te - T[i]) + gamma*(Th - T[i])*u[i]"
# The default rounding, outward (certified), reproduces the paper's numbers here; `expect:`
# below holds with `rounding: nearest` too (tests/pipeline/test_paper.py).
reach: {method: monotone}
decompositions:
  overlapping:            # S_c^2: room i controlled, both neighbours observed
    - {for: i, controlled: ["T[i]"], observed: ["T[i-1]", "T[i+1]"], inputs: ["u[i]"]}
  local:                  # S_c^3: room i alone
    - {for: i, controlled: ["T[i]"], inputs: ["u[i]"]}
expect:                   # the paper: every one of the 10**20 cells for S_c^2, none for S_c^3
  overlapping: {domain: 100000000000000000000, max_seconds: 120}
  local: {domain: 0, max_seconds: 120}

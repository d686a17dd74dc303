# A three-stage chain whose best decomposition is not the nearest neighbours.
# x1 drifts slowly under u1; x2 follows x1 with an overshoot and has almost no input of
# its own; x3 is an unstable oscillator driven by x2.  Observing x2 (depth 1) is not
# enough to keep x3 safe from every cell: the subsystem of x3 must also observe x1, which
# drives x2 (depth 2), to know where x2 goes next.  Found with
#   symctl decompose problems/chain3.yaml --run --pick depth1 --pick depth2 -o FILE
name: chain3
description: Three-stage chain (x1 -> x2 -> x3), depth-2 observation beats depth 1
constants: {a1: 0.92, b1: 0.18, a2: -0.48, c2: 0.36, b2: 0.01, a3: -1.09, c3: 0.23, b3: 0.31}
states:
  x1: {range: [-1, 1], cells: 6}
  x2: {range: [-1, 1], cells: 6}
  x3: {range: [-1, 1], cells: 6}
inputs:
  u1: {range: [-1, 1], values: 3}
  u2: {range: [-1, 1], values: 3}
  u3: {range: [-1, 1], values: 3}
dynamics:
  x1: "a1*x1 + b1*u1"
  x2: "a2*x2 + c2*x1 + b2*u2"
  x3: "a3*x3 + c3*x2 + b3*u3"
decompositions:
  centralized:            # one subsystem: every state and input
    - {controlled: [x1, x2, x3], inputs: [u1, u2, u3]}
  # found by symctl decompose: observed = in-neighbourhood of the controlled states to depth 1; 234 (cell, input) pairs; |dom C_c| = 156
  depth1:
    - {controlled: [x1], inputs: [u1]}
    - {controlled: [x2], observed: [x1], inputs: [u2]}
    - {controlled: [x3], observed: [x2], inputs: [u3]}
  # found by symctl decompose: observed = in-neighbourhood of the controlled states to depth 2; 774 (cell, input) pairs; |dom C_c| = 202
  depth2:
    - {controlled: [x1], inputs: [u1]}
    - {controlled: [x2], observed: [x1], inputs: [u2]}
    - {controlled: [x3], observed: [x1, x2], inputs: [u3]}
expect:                   # pinned by brute force (tests/naive.py), see tests/app/test_decompose.py
  centralized: {domain: 202, subsystem_domains: [202]}
  depth1: {domain: 156, subsystem_domains: [6, 36, 26]}
  depth2: {domain: 202, subsystem_domains: [6, 36, 202]}

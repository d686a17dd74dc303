# AMYTISS's 3-cell traffic model (pFaces-AMYTISS, examples/arch20_artifact/traffic3/
# traffic3.cfg), deterministic part: the additive noise is dropped.  A ring of three
# road cells (density x in vehicles per cell); T = 0.0018 h, v = 100 km/h, L = 0.5 km,
# q = 0.5 (exit ratio of cell 2); entries 6*u0 into cell 1 and 8*u1 into cell 3, each
# entry open (1) or closed (0).  Published grid: eta_x = 0.4 (20 cells per state).
# Affine and monotone: `auto` picks monotone.  Expected outcome
# (tests/test_reach_problems.py): every decomposition keeps all of X safe (8000 cells).
name: traffic3
description: AMYTISS traffic3, 3-cell road ring with two controlled entries (deterministic)
constants: {T: 0.0018, v: 100.0, L: 0.5, q: 0.5}
states:
  x1: {range: [0, 8], cells: 20}
  x2: {range: [0, 8], cells: 20}
  x3: {range: [0, 8], cells: 20}
inputs:
  u1: {points: [0, 1]}
  u2: {points: [0, 1]}
dynamics:
  x1: "(1 - (T*v/L))*x1 + (T*v/L)*x3 + 6*u1"
  x2: "(1 - (T*v/L) - q)*x2 + (T*v/L)*x1"
  x3: "(1 - (T*v/L))*x3 + (T*v/L)*x2 + 8*u2"
# rounding: nearest, on purpose: the `expect:` numbers below were computed in plain float
# round-to-nearest arithmetic.  Nearest is not certified (a bound may be off by an ulp at a
# near-tie); with the default, `outward`, bounds landing exactly on X's boundary count as
# leaving it and the domains are smaller (README, "Certified rounding").
reach: {rounding: nearest}
decompositions:
  centralized:
    - {controlled: [x1, x2, x3], inputs: [u1, u2]}
  overlapping:
    - {controlled: [x1, x2], observed: [x3], inputs: [u1]}
    - {controlled: [x3], observed: [x1, x2], inputs: [u2]}
  local:
    - {controlled: [x1, x2], inputs: [u1]}
    - {controlled: [x3], inputs: [u2]}
expect:
  centralized: {domain: 8000}
  overlapping: {domain: 8000}
  local: {domain: 8000}

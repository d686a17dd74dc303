# AMYTISS's roomtemp3 (Lavaei, Khaled, Soudjani, Zamani; pFaces-AMYTISS,
# examples/arch21_artifact/roomtemp3/roomtemp3.cfg), deterministic part: the additive
# noise is dropped.  A ring of 3 rooms; rooms 1 and 3 have a heater (u1, u2 in [0, 1]),
# room 2 has none.  a = 1 - 2*eta - beta.  Grid as published: eta_x = 0.1 (20 cells per
# room), eta_u = 0.2 (6 values per heater).  Every partial derivative is sign-definite on
# X x U, so `auto` picks monotone.  Expected outcome (tests/test_reach_problems.py):
# centralized 7165 of 8000 cells; overlapping and local 0 (room 2 needs both neighbours
# warm, and a subsystem without heater 2 must assume room 3 anywhere it can take it).
name: roomtemp3
description: AMYTISS roomtemp3, 3-room ring, heaters in rooms 1 and 3 (deterministic)
constants: {eta: 0.2, beta: 0.022, gamma: 0.05, Th: 50.0, Te: -1.0}
states:
  T1: {range: [19, 21], cells: 20}
  T2: {range: [19, 21], cells: 20}
  T3: {range: [19, 21], cells: 20}
inputs:
  u1: {range: [0, 1], values: 6}
  u2: {range: [0, 1], values: 6}
dynamics:
  T1: "(1 - 2*eta - beta - gamma*u1)*T1 + eta*(T2 + T3) + gamma*Th*u1 + beta*Te"
  T2: "(1 - 2*eta - beta)*T2 + eta*(T1 + T3) + beta*Te"
  T3: "(1 - 2*eta - beta - gamma*u2)*T3 + eta*(T1 + T2) + gamma*Th*u2 + beta*Te"
# rounding: nearest, on purpose: the `expect:` numbers below were computed in plain float
# round-to-nearest arithmetic.  Nearest is not certified (a bound may be off by an ulp at a
# near-tie); with the default, `outward`, bounds landing exactly on X's boundary count as
# leaving it and the domains are smaller (README, "Certified rounding").
reach: {rounding: nearest}
decompositions:
  centralized:
    - {controlled: [T1, T2, T3], inputs: [u1, u2]}
  overlapping:            # room 2 goes with heater 1, each subsystem observes the rest
    - {controlled: [T1, T2], observed: [T3], inputs: [u1]}
    - {controlled: [T3], observed: [T1, T2], inputs: [u2]}
  local:
    - {controlled: [T1, T2], inputs: [u1]}
    - {controlled: [T3], inputs: [u2]}
expect:
  centralized: {domain: 7165}
  overlapping: {domain: 0}
  local: {domain: 0}

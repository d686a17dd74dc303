# Two pendulums coupled by a spring, explicit Euler step h (a discrete-time map).
# theta is measured from the hanging position; the safe set |theta| <= 2 rad reaches past
# pi/2, where d(sin theta)/d theta = cos(theta) changes sign, so the dynamics are NOT
# monotone and `auto` picks mixed_monotone (`interval` works too; `monotone` is refused).
# Torques u1, u2 in [-10, 10].  Expected outcome (tests/test_reach_problems.py): 8100 of
# 10000 cells for every decomposition (interval: 7284 centralized).
name: pendulum-pair
description: Two spring-coupled pendulums, Euler map, |theta| <= 2 (non-monotone)
constants: {h: 0.1, g: 9.81, l: 1.0, b: 2.0, k: 1.0}
states:
  th1: {range: [-2, 2], cells: 10}
  om1: {range: [-2, 2], cells: 10}
  th2: {range: [-2, 2], cells: 10}
  om2: {range: [-2, 2], cells: 10}
inputs:
  u1: {range: [-10, 10], values: 5}
  u2: {range: [-10, 10], values: 5}
dynamics:
  th1: "th1 + h*om1"
  om1: "om1 + h*(-(g/l)*sin(th1) - b*om1 + k*(th2 - th1) + u1)"
  th2: "th2 + h*om2"
  om2: "om2 + h*(-(g/l)*sin(th2) - b*om2 + k*(th1 - th2) + u2)"
# rounding: nearest, on purpose: the `expect:` numbers below were computed in plain float
# round-to-nearest arithmetic.  Nearest is not certified (a bound may be off by an ulp at a
# near-tie); with the default, `outward`, bounds landing exactly on X's boundary count as
# leaving it and the domains are smaller (README, "Certified rounding").
reach: {rounding: nearest}
decompositions:
  centralized:
    - {controlled: [th1, om1, th2, om2], inputs: [u1, u2]}
  overlapping:          # each pendulum observes the other's angle (what the spring reads)
    - {controlled: [th1, om1], observed: [th2], inputs: [u1]}
    - {controlled: [th2, om2], observed: [th1], inputs: [u2]}
  local:
    - {controlled: [th1, om1], inputs: [u1]}
    - {controlled: [th2, om2], inputs: [u2]}
expect:
  centralized: {domain: 8100}
  overlapping: {domain: 8100}
  local: {domain: 8100}

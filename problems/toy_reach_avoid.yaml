# A 2-D reach-avoid toy small enough for brute force (tests/pipeline/test_attract.py): two
# decoupled contracting integrators x(t+1) = 0.75 x + u on [0, 4]^2 (8 x 8 cells of 0.5,
# inputs 0, 0.25, ..., 1.5 per axis), to be driven into the corner [3, 4]^2 around the
# obstacle [1.6, 2.4] x [0.8, 2.4] (the cells meeting it: x in [1.5, 2.5], y in [0.5, 2.5]).
#
# Expected (`expect:`), each computed independently of the kernels by the naive twins of
# tests/naive.py (a Python abstraction from the corners of every box, the textbook safety
# fixed point, the attractor from its definition; they evaluate in plain floats, so they
# are compared at `rounding: nearest`) and, on a tiny grid, by enumerating every memoryless
# strategy.  The file itself uses the sound default, outward rounding, whose boxes contain
# the nearest ones: its domains lie inside the nearest domains, and here they are equal:
#   centralized: 56 of 64 cells reach the target, in at most 5 steps (the 4 obstacle cells
#     and 4 cells of the row y in [0, 0.5] behind it cannot);
#   overlapping: 34 cells, at most 4 steps.  A decomposition with several subsystems solves
#     reach_avoid as reach-and-stay (README, "Specifications"); sigma_x avoids the obstacle
#     (it models x and y), with y observed over all of [0, 4], so it keeps away from the
#     obstacle's x range whatever y does.
name: toy-reach-avoid
description: 2-D contracting integrators, reach the corner around an obstacle (brute-force size)
states:
  x: {range: [0, 4], cells: 8}
  y: {range: [0, 4], cells: 8}
inputs:
  u: {range: [0, 1.5], values: 7}
  v: {range: [0, 1.5], values: 7}
dynamics:
  x: "0.75*x + u"
  y: "0.75*y + v"
decompositions:
  centralized:
    - {controlled: [x, y], inputs: [u, v]}
  overlapping:
    - {controlled: [x], observed: [y], inputs: [u]}
    - {controlled: [y], inputs: [v]}
specification:
  kind: reach_avoid
  target: {x: [3, 4], y: [3, 4]}
  avoid:
    - {x: [1.6, 2.4], y: [0.8, 2.4]}
expect:
  centralized: {domain: 56, subsystem_domains: [56], max_steps: 5}
  overlapping: {domain: 34, subsystem_domains: [34, 8], max_steps: 4}

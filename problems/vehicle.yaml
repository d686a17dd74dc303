# SCOTS's path-planning vehicle (Rungger & Zamani, SCOTS v0.2, examples/vehicle; upstream
# commit c2e5cce), reach-avoid, at SCOTS's own grid.  The kinematic bicycle model
# (Astrom & Murray), alpha = atan(tan(phi)/2):
#   x' = v cos(alpha + th)/cos(alpha),  y' = v sin(alpha + th)/cos(alpha),  th' = v tan(phi),
# sampled with tau = 0.3 and integrated by RK4 in 10 steps, as SCOTS does.  The angle is not
# wrapped (leaving [-3.5, 3.5] is leaving X, as in SCOTS).
#
# Grid.  SCOTS centres its cells on multiples of eta = 0.2: x, y centres 0, 0.2, ..., 10 and
# th centres -3.4, ..., 3.4, i.e. the cells tile [-0.1, 10.1]^2 x [-3.5, 3.5] (51 x 51 x 35 =
# 91,035 cells), which is the grid written here.  Inputs: SCOTS's 7 x 7 values of
# [-1, 1]^2 at eta 0.3, i.e. -0.9, -0.6, ..., 0.9 (velocity 0 included).
#
# Target and obstacles: SCOTS's, for all angles.  A target cell is a cell contained in the
# target (SCOTS: centre +- eta/2 inside it, the same test): 2 x 2 cells per angle, 140 in all,
# as SCOTS's target.scs.  A cell is unsafe iff it meets an obstacle (closed: touching counts).
# SCOTS tests the centre against the obstacle enlarged by eta/2 + 1e-10, which is the same
# closed test in exact arithmetic, but not on ties: six obstacle edges (x = 9.3 three times,
# y = 8.3, 5.9, 3.5) coincide with a cell edge in decimal, and the float cell edge
# -0.1 + k*(10.2/51) is one ulp below it (e.g. 8.299999999999999), so in symctl's exact-float
# semantics those 24 cells per angle do not touch the obstacle, where SCOTS's 1e-10 counts
# them: 710 obstacle cells per angle here (24,850), SCOTS 734 (25,690, its obstacles.scs).
#
# Growth bound.  SCOTS's radius_post is per input value: r_xy += |v| sqrt(tan(phi)^2/4 + 1)
# r_th tau.  symctl's growth_bound integrates r' = L r with L a Metzler bound of the
# Jacobian, proved on D with the input held at each value (as SCOTS takes it), which here
# is exactly that factor |v|/cos(alpha).  It matters: bounded over all inputs at once
# (|v| = |phi| = 0.9) every box is 0.264 wide instead of 0.2 + 0.06 |v|/cos(alpha), and the
# corridors close (4,204 cells, 66 steps, measured so while writing this file).
#
# Results (`symctl compare problems/vehicle.yaml`; times: `make bench`, README "Performance"):
#   symctl:  |dom C_c| = 48,968 cells (target cells included), worst case 451 steps;
#   SCOTS:   48,018 winning cells + 140 target cells = 48,158 (SCOTS's get_size() does not
#            count the target), largest value 473 steps (SCOTS's own value function, printed
#            by a copy of vehicle.cc that passes `value` to solve_reachability_game);
#            2.06 s whole process (1.91 s abstraction, 0.13 s synthesis, unloaded machine).
# The difference is all in the abstraction, not in the game: SCOTS's abstraction,
# re-implemented operation by operation from its source (tests/scots_vehicle.py) and solved by
# symctl's attractor, gives exactly SCOTS's 48,158 cells and 473 steps.  With SCOTS's obstacle
# cells (each edge moved out by 1e-9, so that the ties count as touching: 25,690 obstacle
# cells), symctl's own abstraction gives 48,228 cells and exactly SCOTS's 473 steps; the
# remaining 70 cells are the two abstractions' different conventions where a post meets a cell
# edge or the grid's boundary: SCOTS inflates every post by eta/1e10 on each side (a post
# touching a cell edge reaches one cell more), counts a post touching the grid's boundary as
# out of domain, and takes its radius in closed form where symctl integrates it by RK4 in
# floating point.  The other 740 cells
# of the file as written are those the 840 tie cells above leave free.  `expect:` pins
# symctl's own result (a regression value; the independent checks are the ones above,
# tests/app/test_vehicle.py (slow), and the closed loop: 10^4 runs from the domain reach the
# target within their value, never touching an obstacle).
# Sampled system: RK4's truncation error is not bounded (as in SCOTS), so the abstraction is
# not validated.
name: vehicle
description: SCOTS vehicle (kinematic bicycle), reach-avoid through 15 obstacles, 51 x 51 x 35 cells
states:
  x: {range: [-0.1, 10.1], cells: 51}
  y: {range: [-0.1, 10.1], cells: 51}
  th: {range: [-3.5, 3.5], cells: 35}
inputs:
  v: {range: [-0.9, 0.9], values: 7}
  phi: {range: [-0.9, 0.9], values: 7}
dynamics:   # dx/dt
  x: "v*cos(atan(tan(phi)/2) + th)/cos(atan(tan(phi)/2))"
  y: "v*sin(atan(tan(phi)/2) + th)/cos(atan(tan(phi)/2))"
  th: "v*tan(phi)"
time: {sampling: 0.3}
reach: {method: growth_bound, substeps: 10}
decompositions:
  centralized:
    - {controlled: [x, y, th], inputs: [v, phi]}
specification:
  kind: reach_avoid
  target: {x: [9, 9.5], y: [0, 0.5]}
  avoid:
    - {x: [1, 1.2], y: [0, 9]}
    - {x: [2.2, 2.4], y: [0, 5]}
    - {x: [2.2, 2.4], y: [6, 10]}
    - {x: [3.4, 3.6], y: [0, 9]}
    - {x: [4.6, 4.8], y: [1, 10]}
    - {x: [5.8, 6], y: [0, 6]}
    - {x: [5.8, 6], y: [7, 10]}
    - {x: [7, 7.2], y: [1, 10]}
    - {x: [8.2, 8.4], y: [0, 8.5]}
    - {x: [8.4, 9.3], y: [8.3, 8.5]}
    - {x: [9.3, 10], y: [7.1, 7.3]}
    - {x: [8.4, 9.3], y: [5.9, 6.1]}
    - {x: [9.3, 10], y: [4.7, 4.9]}
    - {x: [8.4, 9.3], y: [3.5, 3.7]}
    - {x: [9.3, 10], y: [2.3, 2.5]}
expect:
  centralized: {domain: 48968, max_steps: 451}

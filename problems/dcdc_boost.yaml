# SCOTS's DC-DC boost converter (Rungger & Zamani, SCOTS; examples/dcdc), safety form.
# Two-mode switched system, sampled with tau = 0.5: x = (i_l, v_c) with SCOTS's scaling
# of v_c by 5, modes 1 (switch open) and 2 (closed) as the input points [1, 2].  The rows
# are (2 - mode) * f_1 + (mode - 1) * f_2, exactly f_1 at mode 1 and f_2 at mode 2.
# Published parameters: xc = 70, xl = 3, rc = 0.005, rl = 0.05, ro = 1, vs = 1; SCOTS
# integrates with RK4 in 5 steps.  Expected (tests/test_reach_problems.py): on this
# 80 x 80 grid |dom C_c| = 5385 of 6400 cells, with mixed_monotone and with growth_bound
# (at 40 x 40 the abstraction is too coarse: 0).  Not validated against the RK4 error.
name: dcdc-boost
description: SCOTS DC-DC boost converter, 2 modes, tau = 0.5 (sampled, safety of X)
constants: {xc: 70.0, xl: 3.0, rc: 0.005, rl: 0.05, ro: 1.0, vs: 1.0}
states:
  il: {range: [1.15, 1.55], cells: 80}
  vc: {range: [5.45, 5.85], cells: 80}
inputs:
  mode: {points: [1, 2]}
dynamics:   # dx/dt
  il: "(2 - mode)*(-rl/xl*il + vs/xl) + (mode - 1)*(-(1/xl)*(rl + ro*rc/(ro + rc))*il - (1/xl)*ro/(5*(ro + rc))*vc + vs/xl)"
  vc: "(2 - mode)*(-1/(xc*(ro + rc))*vc) + (mode - 1)*((1/xc)*5*ro/(ro + rc)*il - (1/xc)*(1/(ro + rc))*vc)"
time: {sampling: 0.5}
reach: {method: mixed_monotone, substeps: 5}
decompositions:
  centralized:
    - {controlled: [il, vc], inputs: [mode]}
expect:
  centralized: {domain: 5385}

# SCOTS's DC-DC boost converter at SCOTS's own published grid (examples/dcdc, eta = 0.0005).
# SCOTS centres its cells on multiples of eta and counts a cell safe when its box lies in
# [1.15, 1.55] x [5.45, 5.85]: that is 799 x 799 cells covering the safe box shrunk by eta/2
# on every side, which is the grid written here.  The model is problems/dcdc_boost.yaml's
# (modes as the input points [1, 2], RK4 in 5 substeps over tau = 0.5).
# Expected: |dom C_c| = 593,089 cells, SCOTS v0.2's published winning domain at this grid
# (measured with SCOTS v0.2, upstream commit c2e5cce, built from its examples/dcdc/dcdc.cc),
# with mixed_monotone.  `make bench` runs it beside SCOTS when SCOTS_DIR is set.
# Sampled system: RK4's truncation error is not bounded (as in SCOTS), so this file uses
# the sampled methods' plain floating-point rounding.
name: dcdc-scots-grid
description: SCOTS DC-DC boost converter at SCOTS's published grid (799 x 799, eta = 0.0005)
constants: {xc: 70.0, xl: 3.0, rc: 0.005, rl: 0.05, ro: 1.0, vs: 1.0}
states:
  il: {range: [1.15025, 1.54975], cells: 799}
  vc: {range: [5.45025, 5.84975], cells: 799}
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
  centralized: {domain: 593089}

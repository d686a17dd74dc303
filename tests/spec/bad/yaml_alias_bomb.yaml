# aliases expanding to 10^9 values (a 'billion laughs')
name: tiny2
constants: {a: 0.5, b: 0.2}
description:
  - &l0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]
  - &l1 [*l0, *l0, *l0, *l0, *l0, *l0, *l0, *l0, *l0, *l0]
  - &l2 [*l1, *l1, *l1, *l1, *l1, *l1, *l1, *l1, *l1, *l1]
  - &l3 [*l2, *l2, *l2, *l2, *l2, *l2, *l2, *l2, *l2, *l2]
  - &l4 [*l3, *l3, *l3, *l3, *l3, *l3, *l3, *l3, *l3, *l3]
  - &l5 [*l4, *l4, *l4, *l4, *l4, *l4, *l4, *l4, *l4, *l4]
  - &l6 [*l5, *l5, *l5, *l5, *l5, *l5, *l5, *l5, *l5, *l5]
  - &l7 [*l6, *l6, *l6, *l6, *l6, *l6, *l6, *l6, *l6, *l6]
  - &l8 [*l7, *l7, *l7, *l7, *l7, *l7, *l7, *l7, *l7, *l7]
states:
  x1: {range: [0, 1], cells: 4}
  x2: {range: [0, 1], cells: 3}
inputs:
  u1: {range: [0, 0.2], values: 2}
  u2: {range: [0, 0.2], values: 2}
dynamics:
  x1: "a*x1 + b*x2 + u1"
  x2: "a*x2 + b*x1 + u2"
decompositions:
  split:
    - {controlled: [x1], observed: [x2], inputs: [u1]}
    - {controlled: [x2], observed: [x1], inputs: [u2]}

# an index family of 10^8 members (refused before it is expanded)
name: ring3
constants: {a: 0.5, b: 0.2}
index: {i: 100000000}
states:
  T[i]: {range: [0, 1], cells: 3}
inputs:
  u[i]: {range: [0, 0.2], values: 2}
dynamics:
  T[i]: "a*T[i] + b*T[i+1] + u[i]"
decompositions:
  ring:
    - {for: i, controlled: ["T[i]"], observed: ["T[i-1]", "T[i+1]"], inputs: ["u[i]"]}

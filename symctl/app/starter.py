"""`symctl init NAME`: a commented starter problem file that passes `symctl check`.

Two rooms heated by one radiator each (the paper's model, Section 6, with two rooms),
three decompositions, every field of the format explained where it is used.  The grid is
SCOTS-style (cell centres on multiples of the cell width), so the controller can be
exported with ``symctl export --format scs`` as well as C and JSON.
"""

from __future__ import annotations

import re
from pathlib import Path

from symctl.errors import BadInput
from symctl.files import check_output, write_text

NAME_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")

TEMPLATE = '''\
# {name}: a symctl problem file (docs/problem-format.md describes every field).
# To let an editor with a YAML language server complete and check this file:
#   symctl schema > symctl.schema.json      and uncomment the next line
# # yaml-language-server: $schema=symctl.schema.json
name: {name}                      # required: names the problem in every output
description: two rooms, one radiator each (edit me)

# Numbers the dynamics may use by name.
constants: {{alpha: 0.45, beta: 0.045, gamma: 0.09, Te: -1.0, Th: 50.0}}

# The state components x_i, in order: the safe interval X_i = range, cut into `cells`
# equal closed cells.  Centres 19, 19.5, ..., 21: SCOTS-style, for `export --format scs`.
states:
  T1: {{range: [18.75, 21.25], cells: 5}}
  T2: {{range: [18.75, 21.25], cells: 5}}

# The input components u_j: V_j = `values` evenly spaced values of `range`
# (or `points: [...]` for an explicit list).
inputs:
  u1: {{range: [0, 0.6], values: 4}}
  u2: {{range: [0, 0.6], values: 4}}

# x_i(t+1), one expression per state: numbers, names, + - * / ** and
# sin cos tan exp log sqrt abs min max tanh atan.  Never executed, only parsed.
dynamics:
  T1: "T1 + alpha*(T2 - T1) + beta*(Te - T1) + gamma*(Th - T1)*u1"
  T2: "T2 + alpha*(T1 - T2) + beta*(Te - T2) + gamma*(Th - T2)*u2"

# How the reach sets are over-approximated (auto: monotone when provable).
reach: {{method: auto}}

# Decompositions into subsystems: `controlled` (I^c) partitions the states, `inputs` (J)
# partitions the inputs, `observed` (I^o) states are modelled without being controlled.
# A subsystem may have no inputs (omit `inputs`): an unactuated part of the system.
decompositions:
  centralized:
    - {{controlled: [T1, T2], inputs: [u1, u2]}}
  overlapping:
    - {{controlled: [T1], observed: [T2], inputs: [u1]}}
    - {{controlled: [T2], observed: [T1], inputs: [u2]}}
  local:
    - {{controlled: [T1], inputs: [u1]}}
    - {{controlled: [T2], inputs: [u2]}}
'''


def starter_text(name: str) -> str:
    """The starter problem named `name` (BadInput if it is not a plain name)."""
    if not NAME_RE.match(name):
        raise BadInput(f"symctl init {name!r}: the name must be letters, digits, '_', '-' or "
                       "'.' (it becomes the file name and the problem's `name`)")
    return TEMPLATE.format(name=name)


def write_starter(name: str, output: str | Path | None = None, force: bool = False) -> Path:
    """Write the starter to `output` (default ``<name>.yaml``); an existing file is kept
    unless `force`."""
    if name.endswith((".yaml", ".yml")) and output is None:
        output, name = name, Path(name).stem
    text = starter_text(name)
    target = check_output(output if output is not None else f"{name}.yaml")
    if target.exists() and not force:
        raise BadInput(f"{target}: exists; choose another name, or pass --force to replace it")
    write_text(target, text)
    return target

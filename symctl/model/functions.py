"""The functions of a dynamics expression: one record per function, for every layer.

This table is the only list of them.  Each layer looks its counterpart up by the name
in the record (a ``getattr`` on the module named below):

* `symctl.model.expr`: the whitelist, the arity check, and the Python/Numba spelling of
  a call in generated plain-float code (``source``, e.g. ``math.sin``);
  `symctl.model.problem` refuses a state, input, disturbance, constant or index named
  like one of them;
* `symctl.proofs.monotone`: the exact sympy function used to differentiate (``sympy``,
  an attribute of the `sympy` module);
* `symctl.proofs.enclose`: the outward-rounded interval function (``interval``, in
  `symctl.proofs.interval`), and for a domain-restricted function what its argument must
  avoid (``domain``; the generated code also clamps that argument);
* `symctl.codegen.interval`: the Numba interval helper called by generated reach code
  (``runtime``, in `symctl.kernels.runtime`), which takes the rounding flag unless it is
  exact on floats.

``sign`` and ``heaviside`` cannot be written in a problem file: sympy produces them as
derivatives (d|x|/dx = sign(x), d max(x, y)/dx = Heaviside(x - y)), and the mixed-monotone
code encloses those derivatives.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Function:
    """One function and its counterparts (see the module docstring)."""

    name: str                  # as written in a dynamics expression
    arity: int | None          # number of arguments; None: variadic, at least 2
    source: str | None         # plain-float Python/Numba spelling; None: never in f's source
    sympy: str                 # attribute of the sympy module
    interval: str              # function of symctl.proofs.interval
    runtime: str               # helper of symctl.kernels.runtime (variadic: pairwise)
    rounding_flag: bool = True  # the helper takes the `out` flag (false: exact on floats)
    domain: str | None = None  # restricted domain: what an argument enclosure must not do
    user: bool = True          # may be called in a problem file

    @property
    def restricted(self) -> bool:
        """Is the function undefined somewhere on the reals (log, sqrt, tan)?"""
        return self.domain is not None

    def accepts(self, count: int) -> bool:
        """May the function be called with `count` arguments?"""
        return count >= 2 if self.arity is None else count == self.arity


TABLE: tuple[Function, ...] = (
    Function("sin", 1, "math.sin", "sin", "sin", "_sin"),
    Function("cos", 1, "math.cos", "cos", "cos", "_cos"),
    Function("tan", 1, "math.tan", "tan", "tan", "_tan",
             domain="may contain a pole pi/2 + k*pi"),
    Function("exp", 1, "math.exp", "exp", "exp", "_exp"),
    Function("log", 1, "math.log", "log", "log", "_log", domain="reaches 0 or below"),
    Function("sqrt", 1, "math.sqrt", "sqrt", "sqrt", "_sqrt", domain="reaches below 0"),
    Function("abs", 1, "abs", "Abs", "abs_", "_abs", rounding_flag=False),
    Function("min", None, "min", "Min", "min_", "_minv", rounding_flag=False),
    Function("max", None, "max", "Max", "max_", "_maxv", rounding_flag=False),
    Function("tanh", 1, "math.tanh", "tanh", "tanh", "_tanh"),
    Function("atan", 1, "math.atan", "atan", "atan", "_atan"),
    Function("sign", 1, None, "sign", "sign", "_sign", user=False),
    Function("heaviside", 1, None, "Heaviside", "heaviside", "_heaviside", user=False),
)

FUNCTIONS: dict[str, Function] = {f.name: f for f in TABLE}
"""Every function of the table, by name."""

CALLABLE: frozenset[str] = frozenset(f.name for f in TABLE if f.user)
"""The names a problem file may call (and may not use for anything else)."""

"""symctl: compositional symbolic control with overlapping subsystems.

Implements Meyer, Girard and Witrant, "Compositional abstraction and safety
synthesis using overlapping symbolic models": a problem file is decomposed
into overlapping subsystems, each abstracted into a finite transition system,
each given its maximal safety controller, and the controllers composed (eq. 9).

Public API (imported lazily, so ``import symctl`` stays light; `symctl.app.api`)::

    prob = symctl.load_problem("problems/paper_case1.yaml", cells=10)  # or from a dict
    res = symctl.compare(prob)                    # domains, seconds, checks
    ctl = symctl.synthesize(prob, "overlapping")  # the composed controller
    ctl.save("case1.ctl.h5"); ctl.inputs([20.1, 20.5, 21.2, 21.0])

* `load_problem`, `check`, `abstract`, `synthesize`, `compare`, `simulate`, `export`,
  `plot`, `batch`: what the commands of the same names do (`symctl.app.api`).
* `load_controller(path, decomposition=None)` -> `Controller`: the composed controller
  of a controller file, with ``cell_of``, ``inputs``, ``contains``, ``domain_size``,
  ``save`` (see `symctl.use.controller`).
* `InputSet`: what ``Controller.inputs`` returns, C_c(H(x)) as a lazy product
  (see `symctl.use.inputs`).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

from symctl.version import __version__

__all__ = ["Controller", "InputSet", "__version__", "abstract", "batch", "check", "compare",
           "export", "load_controller", "load_problem", "plot", "simulate", "synthesize"]

_API = ("abstract", "batch", "check", "compare", "export", "load_problem", "plot", "simulate",
        "synthesize")

_LAZY = {"Controller": "symctl.use.controller", "InputSet": "symctl.use.inputs",
         "load_controller": "symctl.use.controller", **dict.fromkeys(_API, "symctl.app.api")}

if TYPE_CHECKING:
    from symctl.app.api import (
        abstract,
        batch,
        check,
        compare,
        export,
        load_problem,
        plot,
        simulate,
        synthesize,
    )
    from symctl.use.controller import Controller, load_controller
    from symctl.use.inputs import InputSet


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'symctl' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)

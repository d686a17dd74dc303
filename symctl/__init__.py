"""symctl: compositional symbolic control with overlapping subsystems.

Implements Meyer, Girard and Witrant, "Compositional abstraction and safety
synthesis using overlapping symbolic models": a problem file is decomposed
into overlapping subsystems, each abstracted into a finite transition system,
each given its maximal safety controller, and the controllers composed (eq. 9).

Public API (imported lazily, so ``import symctl`` stays light):

* `load_controller(path, decomposition=None)` -> `Controller`: the composed
  controller of a controller file, with ``cell_of``, ``inputs``, ``contains``,
  ``domain_size`` (see `symctl.use.controller`).
* `InputSet`: what ``Controller.inputs`` returns, C_c(H(x)) as a lazy product
  (see `symctl.use.inputs`).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

from symctl.version import __version__

__all__ = ["Controller", "InputSet", "__version__", "load_controller"]

_LAZY = {"Controller": "symctl.use.controller", "InputSet": "symctl.use.inputs",
         "load_controller": "symctl.use.controller"}

if TYPE_CHECKING:
    from symctl.use.controller import Controller, load_controller
    from symctl.use.inputs import InputSet


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'symctl' has no attribute {name!r}")

"""A user's own plant in the closed loop: ``symctl simulate --plant module:function``.

The composed controller is proved safe for the problem's dynamics (Theorem 4, with the
feedback refinement of Theorem 3).  Run against another model of the same system (with
noise, an unmodelled delay, a finer model), a run may leave X: that says how far the
guarantee carries over to that model, a *model mismatch*, not a fault of the controller.

The plant is a Python callable, called once per run and step with numpy arrays of floats:
``plant(x, u)`` returns x(t+1) (n numbers, in the problem's state order), or, for a problem
with disturbances, ``plant(x, u, w)`` with w drawn by ``--disturbance``.  It is code the
user names explicitly on the command line (unlike a problem file, which is never run).
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from symctl.errors import BadInput

Plant = Callable[..., Any]
"""``plant(x, u[, w]) -> x(t+1)``, see the module docstring."""


def load_plant(spec: str) -> Plant:
    """The callable named by ``module:function`` or ``path/to/file.py:function``.

    A module name is imported with the working directory first on the import path; a
    path ending in ``.py`` is loaded from that file.  BadInput (naming the option) if it
    cannot be found, does not import or is not callable."""
    where, sep, name = spec.rpartition(":")
    if not sep or not where or not name.isidentifier():
        raise BadInput(f"--plant {spec!r}: write MODULE:FUNCTION or FILE.py:FUNCTION, e.g. "
                       "--plant my_plant.py:step")
    try:
        module = _module(where)
    except BadInput:
        raise
    except Exception as exc:
        raise BadInput(f"--plant {spec}: importing {where} failed: {type(exc).__name__}: "
                       f"{exc}") from None
    fn: Plant | None = getattr(module, name, None)
    if not callable(fn):
        raise BadInput(f"--plant {spec}: {where} has no function {name!r}")
    return fn


def _module(where: str) -> Any:
    if where.endswith(".py"):
        path = Path(where)
        if not path.is_file():
            raise BadInput(f"--plant {where}: no such file")
        module_spec = importlib.util.spec_from_file_location(f"symctl_plant_{path.stem}", path)
        if module_spec is None or module_spec.loader is None:  # pragma: no cover - .py files load
            raise BadInput(f"--plant {where}: cannot be loaded as a Python module")
        module = importlib.util.module_from_spec(module_spec)
        module_spec.loader.exec_module(module)
        return module
    sys.path.insert(0, str(Path.cwd()))
    try:
        return importlib.import_module(where)
    except ModuleNotFoundError as exc:
        raise BadInput(f"--plant {where}: no module named {exc.name!r} (give a module on the "
                       "import path, or a FILE.py)") from None
    finally:
        sys.path.remove(str(Path.cwd()))


class PlantDynamics:
    """A plant in the place of the problem's dynamics (`symctl.use.simulate.simulate`'s
    ``dynamics``): ``dyn(xs, us, ws=None)`` calls the plant on every run's row."""

    def __init__(self, plant: Plant, n_states: int, n_disturbances: int,
                 name: str = "plant") -> None:
        self.plant, self.n, self.n_w, self.name = plant, n_states, n_disturbances, name

    def __call__(self, xs: np.ndarray, us: np.ndarray, ws: np.ndarray | None = None) -> np.ndarray:
        out = np.empty((len(xs), self.n), dtype=np.float64)
        for r in range(len(xs)):
            args = [np.array(xs[r], dtype=np.float64), np.array(us[r], dtype=np.float64)]
            if self.n_w:
                args.append(np.array(ws[r] if ws is not None else np.zeros(self.n_w),
                                     dtype=np.float64))
            try:
                y = np.asarray(self.plant(*args), dtype=np.float64).reshape(-1)
            except Exception as exc:
                raise BadInput(f"--plant {self.name}: the plant raised {type(exc).__name__}: "
                               f"{exc}") from None
            if y.size != self.n:
                raise BadInput(f"--plant {self.name}: the plant returned {y.size} numbers, "
                               f"expected {self.n} (x(t+1), one per state)")
            out[r] = y
        return out

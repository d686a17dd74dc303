"""The table of one subsystem controller C*_sigma as read from a controller file: the part
of the composed controller (`symctl.use.controller.Controller`, eq. 9) owned by one sigma."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class SubsystemTable:
    """The table of one C*_sigma, read from a controller file.

    ``allowed[c, v]`` says whether local input v (C order over `input_shape`) is in
    C*_sigma(s_c), for local cell c (C order over `shape`, the modeled states I_sigma in
    order); ``domain[c]`` is ``allowed[c].any()``.  ``values[v]`` is the concrete
    u_{J_sigma} of local input v and ``digits[v]`` its value index per component.
    """

    index: int
    label: str
    modeled: tuple[int, ...]
    controlled: tuple[bool, ...]
    inputs: tuple[int, ...]
    shape: tuple[int, ...]
    input_shape: tuple[int, ...]
    allowed: np.ndarray
    domain: np.ndarray
    values: np.ndarray = field(repr=False)
    digits: np.ndarray = field(repr=False)
    strides: np.ndarray = field(repr=False)
    value: np.ndarray | None = field(default=None, repr=False)
    """Reach specifications: steps to go per local cell (-1 outside the domain)."""
    after: np.ndarray | None = field(default=None, repr=False)
    """Reach specifications: steps to go after each allowed pair (-1 for the others)."""

    @property
    def domain_size(self) -> int:
        """|dom C*_sigma|."""
        return int(self.domain.sum())

    @property
    def n_inputs(self) -> int:
        """|U_sigma|."""
        return int(self.allowed.shape[1])

    def flat_cells(self, cells: np.ndarray) -> np.ndarray:
        """Local flat cell indices of global cell multi-indices ``cells`` (N, n)."""
        return np.asarray(cells[:, list(self.modeled)] @ self.strides, dtype=np.int64)

"""A subsystem sigma of a decomposition: its index sets (paper, Section 3.1).

I_sigma (modeled states, sorted in the problem's state order), the mask of
I^c_sigma inside I_sigma, and J_sigma (modeled inputs, sorted).  Everything
the kernels need about sigma is derived from these index sets and the grids.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Subsystem(NamedTuple):
    """Index sets of one subsystem; `label` says where it came from in the file.

    A named tuple (immutable, compared by value): a million-room ring has a million, and a
    tuple is made in a third of a frozen dataclass's time."""

    modeled: tuple[int, ...]      # I_sigma, increasing global state indices
    controlled: tuple[bool, ...]  # for each modeled state: in I^c_sigma?
    inputs: tuple[int, ...]       # J_sigma, increasing global input indices
    label: str

    @property
    def controlled_states(self) -> tuple[int, ...]:
        """I^c_sigma."""
        return tuple(i for i, c in zip(self.modeled, self.controlled, strict=True) if c)

    @property
    def observed_states(self) -> tuple[int, ...]:
        """I^o_sigma = I_sigma minus I^c_sigma."""
        return tuple(i for i, c in zip(self.modeled, self.controlled, strict=True) if not c)

    def shape(self, cells: np.ndarray) -> tuple[int, ...]:
        """Shape of X^0_sigma: cells of each modeled state."""
        return tuple(int(cells[i]) for i in self.modeled)

    def input_shape(self, values: np.ndarray) -> tuple[int, ...]:
        """Shape of U_sigma: values of each modeled input."""
        return tuple(int(values[j]) for j in self.inputs)


def make_subsystem(controlled: list[int], observed: list[int], inputs: list[int],
                   label: str) -> Subsystem:
    """Build the index sets from global indices of I^c, I^o and J."""
    cset = set(controlled)
    modeled = tuple(sorted(cset.union(observed)))
    return Subsystem(modeled, tuple(map(cset.__contains__, modeled)), tuple(sorted(inputs)),
                     label)

"""Cell boundaries are `lo + k*((hi-lo)/cells)` exactly as Python floats compute them (the
semantics of the partition), built without a Python list the size of the grid."""

from __future__ import annotations

import random

import numpy as np

from symctl.model.grid import cell_boundaries


def test_boundaries_are_the_scalar_formula_bit_for_bit():
    rng = random.Random(3)
    cases = [(17.0, 22.0, 20), (19.0, 22.0, 10), (0.0, 0.6, 3), (-1e300, 1e300, 7),
             (1.0, 1.0 + 2**-40, 1000)]
    cases += [(lo, lo + rng.uniform(1e-6, 300), rng.randint(1, 400))
              for lo in (rng.uniform(-100, 100) for _ in range(500))]
    for lo, hi, n in cases:
        width = (hi - lo) / n
        want = [lo + k * width for k in range(n)] + [hi]
        got = cell_boundaries(lo, hi, n)
        assert got.dtype == np.float64 and got.tolist() == want, (lo, hi, n)
        assert (np.diff(got) > 0).all()

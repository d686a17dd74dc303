"""Numba kernels. Importing any of them first installs `loading.read_cached_first`, so that
a warm run reads its cached kernels without Numba's full start-up."""

from symctl.kernels.loading import read_cached_first

read_cached_first()

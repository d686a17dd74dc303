"""Numba kernels. Importing any of them first installs `loading.read_cached_first` and
`loading.parse_bitcode_when_linked`, so that a warm run reads its cached kernels without
Numba's full start-up."""

from symctl.kernels.loading import parse_bitcode_when_linked, read_cached_first

read_cached_first()
parse_bitcode_when_linked()

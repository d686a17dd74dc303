"""Numba kernels. Importing them imports no Numba: a kernel runs from its record where one
fits the call (`symctl.kernels.native`, `symctl.kernels.jit`), and Numba is imported, with
`symctl.kernels.loading`'s shortcuts installed, only when a kernel must be compiled or
loaded through it."""

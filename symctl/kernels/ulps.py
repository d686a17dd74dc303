"""How far outward a transcendental function's bound is pushed (shared by the interval
library of the proofs and the run-time helpers of the generated code)."""

TRANSCENDENTAL_ULPS = 4
"""ulps of outward widening for libm results (sin, exp, ...), whose error is not specified."""

"""How regenerated sweep rows are compared with committed ones (shared by the reproduction tests).

The lock-in fit (gain, phase: np.sin, np.cos and LAPACK's least squares on the recorded rho(t)) runs
numpy's and OpenBLAS's CPU-specific kernels: on a CPU with AVX-512 numpy takes its SVML sin/cos, on one
without it libm's, and the two round differently in the last 1-3 bits (measured: at most 5.6e-16
relative between the machine that wrote the CSVs and an AVX2-only one). Everything the simulation
writes (rho_Tf, distances, counts) comes from our own kernels and must match to the last digit.
"""

import math

LOCKIN_COLUMNS = ("gain", "phase")
LOCKIN_RTOL = 1e-10


def same_cell(column: str, got: str, want: str) -> bool:
    """The same text (repr of the same double, "nan", "" for no value), or, in a lock-in column,
    numbers within LOCKIN_RTOL."""
    if got == want:
        return True
    if column not in LOCKIN_COLUMNS:
        return False
    try:
        return math.isclose(float(got), float(want), rel_tol=LOCKIN_RTOL, abs_tol=0.0)
    except ValueError:  # an empty cell against a number
        return False

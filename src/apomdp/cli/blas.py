"""One BLAS thread per process for the command-line entry points (set before numpy loads).

Parallel runs use processes, and the small products of the αPOMDP loop and of SARSOP do not gain
from threads: on 2 cores, 1,000 reduced trials take 0.59 s with one BLAS thread and 0.67 s with
two, and 150 SARSOP trials on tiger-grid take 11.2 s wall either way but 21.1 s CPU with two
threads (11.1 s with one). A value already in the environment is kept.
"""

from __future__ import annotations

import os

#: The variables set, and their value.
BLAS_THREADS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def limit_blas_threads() -> None:
    """Set :data:`BLAS_THREADS` in the environment where unset (only effective before numpy
    is imported, and for the processes started afterwards)."""
    for name, value in BLAS_THREADS.items():
        os.environ.setdefault(name, value)

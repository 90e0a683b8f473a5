"""BLAS for the command-line entry points: one thread per process (set before numpy loads),
and scipy's BLAS for numba's kernels without the rest of ``scipy.linalg``.

Parallel runs use processes, and the small products of the αPOMDP loop and of SARSOP do not gain
from threads: on 2 cores, 1,000 reduced trials take 0.59 s with one BLAS thread and 0.67 s with
two, and 150 SARSOP trials on tiger-grid take 11.2 s wall either way but 21.1 s CPU with two
threads (11.1 s with one). A value already in the environment is kept.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys
from pathlib import Path

#: The variables set, and their value.
BLAS_THREADS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def limit_blas_threads() -> None:
    """Set :data:`BLAS_THREADS` in the environment where unset (only effective before numpy
    is imported, and for the processes started afterwards)."""
    for name, value in BLAS_THREADS.items():
        os.environ.setdefault(name, value)


#: The extension modules loaded by themselves: the one numba's compiled matrix products call
#: BLAS through, and the LAPACK wrappers SARSOP's exact MDP bound solves with.
ALONE = ("scipy.linalg.cython_blas", "scipy.linalg._flapack")


def preload_linalg() -> list[str]:
    """Load the extensions of :data:`ALONE` by themselves, before the solvers need them.

    A compiled SARSOP backup multiplies matrices through BLAS, which numba reaches through
    ``scipy.linalg.cython_blas``, and the exact MDP bound solves with LAPACK's ``dgesv`` from
    ``scipy.linalg._flapack``. Importing either the usual way first imports all of
    ``scipy.linalg`` (78 ms of a 0.5 s ``apomdp solve``, measured). Neither extension needs
    its package, so a command that has not imported ``scipy.linalg`` loads them alone (6 ms)
    under their full names, where the imports find them. A later ``import scipy.linalg`` works
    as before and uses them (``from scipy.linalg import cython_blas`` finds it in
    ``sys.modules``; only the package's attributes of those names stay unset). Only the
    command-line entry points do this (a library user's process keeps the usual imports). An
    extension that is not where expected is left to the usual import.

    Returns
    -------
    list[str]
        The modules loaded here.
    """
    if "scipy.linalg" in sys.modules:
        return []
    try:
        spec = importlib.util.find_spec("scipy")
    except (ImportError, ValueError):
        return []
    if spec is None or not spec.submodule_search_locations:
        return []
    folder = Path(next(iter(spec.submodule_search_locations))) / "linalg"
    loaded = []
    for name in ALONE:
        if name not in sys.modules and _load_alone(name, folder):
            loaded.append(name)
    return loaded


def _load_alone(name: str, folder: Path) -> bool:
    """Load extension ``name`` from ``folder`` without its package; whether it was."""
    stem = name.rsplit(".", 1)[1]
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = folder / f"{stem}{suffix}"
        if path.is_file():
            break
    else:
        return False
    try:
        loader = importlib.machinery.ExtensionFileLoader(name, str(path))
        spec = importlib.util.spec_from_file_location(name, path, loader=loader)
        if spec is None:
            return False
        module = importlib.util.module_from_spec(spec)
        loader.exec_module(module)
    except (ImportError, OSError):
        return False
    sys.modules[name] = module
    return True

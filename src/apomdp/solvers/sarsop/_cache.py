"""numba's on-disk cache of the SARSOP kernels, invalidated by a change to any of their modules.

numba stamps a cached function with the content of its own source file only. A compiled
kernel also contains the kernels it calls (``run_trials`` in ``sample.py`` holds ``backup``
and ``refresh`` from ``backup.py``), so after an edit of ``backup.py`` alone it would keep
running the old code. Importing this module registers cache locators that stamp the
functions of this package with a hash of all the package's modules instead; functions
elsewhere are left to numba's own locators.

Each stamp also gets its own directory (``apomdp-<stamp>`` inside numba's cache directory).
numba unpickles a cache index, types included, before it compares the stamp. An index
written by another version of the package, left behind by an upgrade (pip removes the files
it installed, not ``__pycache__``'s cache files) or by an edit, can name a class that no
longer exists, and loading it then raises instead of recompiling. In its own directory,
another version's index is never read. An old version's directory is small (1.5 MB for
SARSOP's kernels) and is left in place, like ``.pyc`` files of other Python versions: a
process of that version may still be running and write to it.

This uses numba's cache-locator extension point (``CacheImpl._locator_classes``); if a numba
version lacks it, the kernels are cached with numba's per-file stamps.
"""

from __future__ import annotations

import hashlib
import os
from functools import cache
from pathlib import Path
from typing import Any

from numba.core import caching

_PACKAGE = Path(__file__).resolve().parent


@cache
def _hash(files: tuple[tuple[str, int, int], ...]) -> str:
    h = hashlib.sha256()
    for name, _, _ in files:
        h.update(name.encode())
        h.update((_PACKAGE / name).read_bytes())
    return h.hexdigest()


def package_stamp() -> str:
    """SHA-256 of the package's Python modules (re-read when one changes on disk)."""
    files = []
    with os.scandir(_PACKAGE) as entries:  # one stat per module: called for every kernel
        for entry in entries:
            if entry.name.endswith(".py"):
                st = entry.stat()
                files.append((entry.name, st.st_mtime_ns, st.st_size))
    return _hash(tuple(sorted(files)))


def stamp_directory() -> str:
    """The directory name, inside numba's cache directory, of this package's current cache."""
    return f"apomdp-{package_stamp()[:16]}"


def _package_locator(base: Any) -> Any:
    """``base`` (a numba locator class) for this package's functions, stamped by the package."""

    class PackageLocator(base):  # type: ignore[misc]
        def get_source_stamp(self) -> str:
            return package_stamp()

        def get_cache_path(self) -> str:
            return str(Path(super().get_cache_path()) / stamp_directory())

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            if Path(py_file).resolve().parent != _PACKAGE:
                return None
            return super().from_function(py_func, py_file)

    PackageLocator.__name__ = PackageLocator.__qualname__ = f"SARSOP{base.__name__}"
    return PackageLocator


def _install() -> None:
    try:
        classes = caching.CacheImpl._locator_classes
        mixin = caching._SourceFileBackedLocatorMixin
    except AttributeError:  # pragma: no cover - numba without the extension point
        return
    if any(getattr(c, "__name__", "").startswith("SARSOP") for c in classes):
        return
    ours = [_package_locator(c) for c in classes if issubclass(c, mixin)]
    classes[:0] = ours


_install()

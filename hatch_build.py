"""Wheel build hook: compile the SARSOP kernels at install time, into the wheel.

numba compiles SARSOP's kernels the first time they run, which takes 15-30 s on a 2-core
machine (LLVM on about 50 code libraries; see the README's startup section). This hook does
that once, when ``pip install`` builds the wheel, and ships numba's cache files inside it
(``apomdp/solvers/sarsop/__pycache__/apomdp-<stamp>/``), so the first ``apomdp solve`` after
an install loads the kernels in milliseconds instead of compiling them.

Why the cache stays valid after installation: the package's cache locator
(``apomdp/solvers/sarsop/_cache.py``) stamps the kernels with a hash of the package's source,
not with file times, and numba keys each entry by its numba version, Python version and CPU.
Where any of those differ from the build (a wheel copied to another machine, a read-only
site-packages, another numba), numba ignores the shipped entries and compiles on first use as
before, with its progress line. The wheel is tagged for this Python and platform, since it
holds machine code.

Only standard wheels are compiled: an editable install (``pip install -e``) runs from the
source tree, which caches its own kernels on first use. ``APOMDP_PRECOMPILE=0`` skips the
compile (for instance to build a wheel for other machines).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from hatchling.builders.hooks.plugin.interface import BuildHookInterface

#: Where the kernels' cache goes inside the wheel (numba's in-tree cache of the package).
WHEEL_CACHE = "apomdp/solvers/sarsop/__pycache__"

_COMPILE = "from apomdp.solvers.sarsop import compile_kernels; compile_kernels()"


def compile_kernel_cache(src: Path, out: Path) -> dict[str, str]:
    """Compile the SARSOP kernels of the package in ``src`` into numba's cache under ``out``.

    Returns
    -------
    dict
        Each cache file, mapped to its path inside the wheel (``WHEEL_CACHE/apomdp-<stamp>/...``).

    Raises
    ------
    RuntimeError
        If compiling fails (the message is the compiler's last line).
    """
    # (pip's isolated build environment is on PYTHONPATH too: keep it)
    path = os.pathsep.join(p for p in (str(src), os.environ.get("PYTHONPATH")) if p)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(out), "PYTHONPATH": path}
    done = subprocess.run(
        [sys.executable, "-c", _COMPILE], env=env, capture_output=True, text=True, check=False
    )
    if done.returncode != 0:
        lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
        raise RuntimeError(lines[-1] if lines else f"exit code {done.returncode}")
    stamps = sorted(out.glob("*/apomdp-*"))
    if len(stamps) != 1:
        raise RuntimeError(f"expected one apomdp-<stamp> cache directory, found {len(stamps)}")
    return {
        str(f): f"{WHEEL_CACHE}/{stamps[0].name}/{f.name}"
        for f in sorted(stamps[0].iterdir())
        if f.suffix in (".nbi", ".nbc")
    }


class KernelCacheHook(BuildHookInterface):  # type: ignore[type-arg]
    """Puts the compiled SARSOP kernels into a standard wheel (see the module docstring)."""

    PLUGIN_NAME = "custom"

    def initialize(self, version: str, build_data: dict[str, Any]) -> None:
        if self.target_name != "wheel" or version != "standard":
            return
        if os.environ.get("APOMDP_PRECOMPILE", "1") == "0":
            self.app.display_info("APOMDP_PRECOMPILE=0: the SARSOP kernels compile on first use")
            return
        self._out = Path(tempfile.mkdtemp(prefix="apomdp-kernels-"))
        self.app.display_waiting("compiling the SARSOP kernels into the wheel (once per install)")
        try:
            files = compile_kernel_cache(Path(self.root) / "src", self._out)
        except RuntimeError as e:  # the wheel still works: the kernels compile on first use
            self.app.display_warning(f"SARSOP kernels not precompiled ({e}); first use compiles")
            return
        build_data["force_include"].update(files)
        build_data["pure_python"] = False  # it holds machine code for this Python and CPU
        build_data["infer_tag"] = True

    def finalize(self, version: str, build_data: dict[str, Any], artifact_path: str) -> None:
        out = getattr(self, "_out", None)
        if out is not None:
            shutil.rmtree(out, ignore_errors=True)

"""The wheel ``pip install`` builds: it ships the SARSOP kernels compiled (``hatch_build.py``)."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from apomdp.solvers.sarsop import _cache

ROOT = Path(__file__).resolve().parents[1]

# In the installed copy, with numba's own cache directory (no NUMBA_CACHE_DIR): whether any
# kernel compiled, and where the package came from.
_FIRST_SOLVE = """
import apomdp, sys
from apomdp.solvers.sarsop import SARSOPSolver, compile_kernels
from apomdp.solvers.sarsop._warmup import tiny_pomdp
said = []
compile_kernels(notice=said.append)
res = SARSOPSolver(precision=1e-3).solve(tiny_pomdp())
print(apomdp.__file__, len(said), f"{res.lower:.6f}", f"{res.upper:.6f}")
"""


@pytest.mark.slow
def test_the_wheel_ships_compiled_kernels_that_load_without_compiling(tmp_path):
    pytest.importorskip("hatchling")
    wheels = tmp_path / "wheels"
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "APOMDP_PRECOMPILE")}
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "--no-build-isolation",
         "-q", "-w", str(wheels)],
        env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert build.returncode == 0, build.stderr
    (wheel,) = wheels.glob("apomdp-*.whl")
    assert "-none-any" not in wheel.name  # machine code: tagged for this Python and platform
    names = zipfile.ZipFile(wheel).namelist()
    stamp = f"apomdp/solvers/sarsop/__pycache__/{_cache.stamp_directory()}/"
    shipped = {n[len(stamp) :] for n in names if n.startswith(stamp)}
    for kernel in ("sample.run_trials", "backup.backup", "backup.refresh", "prune.prune"):
        assert any(f.startswith(kernel) and f.endswith(".nbi") for f in shipped), kernel
        assert any(f.startswith(kernel) and f.endswith(".nbc") for f in shipped), kernel

    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    run = subprocess.run(
        [sys.executable, "-c", _FIRST_SOLVE],
        env={**env, "PYTHONPATH": str(site)}, cwd=tmp_path, capture_output=True, text=True,
        timeout=120,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    where, notices, lower, upper = run.stdout.split()
    assert Path(where).is_relative_to(site)
    assert notices == "0"  # every kernel loaded from the wheel's cache: nothing compiled
    # the same solve in this process (the source tree's kernels) gives the same bounds
    from apomdp.solvers.sarsop import SARSOPSolver
    from apomdp.solvers.sarsop._warmup import tiny_pomdp

    here = SARSOPSolver(precision=1e-3).solve(tiny_pomdp())
    assert (float(lower), float(upper)) == (round(here.lower, 6), round(here.upper, 6))


def test_precompiling_can_be_turned_off(tmp_path, monkeypatch):
    # APOMDP_PRECOMPILE=0 builds a pure wheel without compiling (seconds, not tens of them)
    pytest.importorskip("hatchling")
    wheels = tmp_path / "wheels"
    monkeypatch.setenv("APOMDP_PRECOMPILE", "0")
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "--no-build-isolation",
         "-q", "-w", str(wheels)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert build.returncode == 0, build.stderr
    (wheel,) = wheels.glob("apomdp-*.whl")
    assert wheel.name.endswith("-py3-none-any.whl")
    assert not [n for n in zipfile.ZipFile(wheel).namelist() if n.endswith((".nbi", ".nbc"))]

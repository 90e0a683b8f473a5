"""APPL's ``pomdpsol`` (the C++ reference SARSOP), run side by side with ours when installed.

The benchmark scripts look for it in ``$APPL_POMDPSOL``, then on ``PATH``. One run of
``pomdpsol --precision P --timeout T`` prints a row of bounds about every 50 backups, each with
the CPU seconds spent so far; :func:`as_reference` reads the bounds at 1, 10 and 60 s off that
one trace, which is how ``references.json`` was made. Nothing of APPL is part of apomdp: build it
yourself, outside the repository.
"""

from __future__ import annotations

import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

BUDGETS = (1, 10, 60)  # the moments references.json records, in CPU seconds

_ROW = re.compile(r"^\s*([\d.]+)\s+(\d+)\s+(\d+)\s+(\S+)\s+(\S+)\s+(\S+)\s+(\d+)\s+(\d+)\s*$")


def pomdpsol() -> str | None:
    """The ``pomdpsol`` to run: ``$APPL_POMDPSOL`` if set, else the one on ``PATH``, else None.

    A ``$APPL_POMDPSOL`` that names no executable file ends the script with one line on stderr
    and exit code 2.
    """
    named = os.environ.get("APPL_POMDPSOL")
    if not named:
        return shutil.which("pomdpsol")
    if not (os.path.isfile(named) and os.access(named, os.X_OK)):
        print(f"benchmarks: APPL_POMDPSOL={named} is not an executable file", file=sys.stderr)
        raise SystemExit(2)
    return named


@dataclass(frozen=True)
class ApplRow:
    """One progress row of ``pomdpsol``: CPU seconds, trials, bounds and alpha vectors."""

    cpu_seconds: float
    trials: int
    lower: float
    upper: float
    alpha_vectors: int


@dataclass(frozen=True)
class ApplRun:
    """What one ``pomdpsol`` run printed: its rows (the last is the final one), whether it
    reached the target precision, and the process's own CPU time (user + system)."""

    rows: list[ApplRow]
    converged: bool
    process_cpu_seconds: float


class ApplFailed(RuntimeError):
    """``pomdpsol`` exited with an error or printed no bounds (the message is its last line)."""


def parse_output(text: str) -> tuple[list[ApplRow], bool]:
    """The progress rows and the "target precision reached" flag of ``pomdpsol``'s output.

    The final row is printed twice (as the last progress row when the run ends on time, and
    again under "SARSOP finishing"); a repeat of the previous row is dropped.
    """
    rows: list[ApplRow] = []
    for line in text.splitlines():
        m = _ROW.match(line)
        if not m:
            continue
        row = ApplRow(
            cpu_seconds=float(m[1]),
            trials=int(m[2]),
            lower=float(m[4]),
            upper=float(m[5]),
            alpha_vectors=int(m[7]),
        )
        if rows and (rows[-1].trials, rows[-1].lower, rows[-1].upper) == (
            row.trials, row.lower, row.upper
        ):  # fmt: skip
            rows[-1] = row
        else:
            rows.append(row)
    return rows, "target precision reached" in text


def run(executable: str, problem: Path, timeout: float, precision: float = 1e-3) -> ApplRun:
    """Run ``pomdpsol`` on ``problem`` (its policy goes to a temporary folder).

    Raises
    ------
    ApplFailed
        If it exits with an error or prints no progress row.
    """
    with tempfile.TemporaryDirectory() as d:
        argv = [executable, str(problem), "--precision", f"{precision:g}"]
        argv += ["--timeout", f"{timeout:g}", "-o", str(Path(d) / "out.policy")]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        done = subprocess.run(argv, capture_output=True, text=True, check=False)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    rows, converged = parse_output(done.stdout)
    if done.returncode != 0 or not rows:
        said = [ln.strip() for ln in (done.stdout + done.stderr).splitlines() if ln.strip()]
        raise ApplFailed(said[-1] if said else f"exit code {done.returncode}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return ApplRun(rows=rows, converged=converged, process_cpu_seconds=cpu)


def as_reference(result: ApplRun, timeout: float, solver: str) -> dict[str, Any]:
    """``result`` in the shape of a ``references.json`` entry: the last row at or before 1,
    10 and 60 CPU-s (the final row once the run has ended), the final row, and whether the
    target precision was reached (each row also gives its trials). A moment past ``timeout``
    that the run did not reach by converging is left out."""

    ref: dict[str, Any] = {"solver": solver}
    for at in BUDGETS:
        if at > timeout and not result.converged:
            continue
        seen = [r for r in result.rows if r.cpu_seconds <= at]
        ref[f"at_{at}s"] = asdict(seen[-1] if seen else result.rows[0])
    ref["final"] = asdict(result.rows[-1])
    ref["gap_1e-3_reached"] = result.converged
    return ref

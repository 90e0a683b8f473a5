"""Start-up and small-job wall times of the CLI, end to end (issue 12, rows 1, 2, 4, 5).

Each command runs as a fresh process (what a user types), ``--repeat`` times after one warm-up
run (so the OS file cache and numba's on-disk cache are warm); the best and the median wall
time are printed, with the targets of the issue.

Two rows are about ``apomdp solve Tiger.pomdp --json``: warm (numba's cache built by the
warm-up run) and cold (the first solve after a fresh install: ``NUMBA_CACHE_DIR`` pointed at a
new empty directory for every run, so every kernel the solve needs is compiled); the cold row
also says what the progress notes on stderr said. A third row is the real thing: a new virtual
environment, ``pip install`` of this checkout (which builds the wheel and, through
``hatch_build.py``, compiles the kernels into it), then the first ``apomdp solve`` in it; the
install's own time is printed too. The cold row is then what a first solve costs where the
wheel's kernels cannot be used (another CPU or numba, or ``APOMDP_PRECOMPILE=0``). APPL's
figure for Tiger is printed beside them: ``pomdpsol``'s wall time if it is on ``PATH`` (or
``$APPL_POMDPSOL``), otherwise its solve time from ``references.json``.

Python's bytecode cache is used as an installed package has it (``pip`` compiles it): the runs
write it under a temporary ``PYTHONPYCACHEPREFIX``, leaving the source tree alone, even when
``PYTHONDONTWRITEBYTECODE`` is set; ``--no-bytecode`` measures without it (every module is
compiled from source in every process).

``--stages`` also times a warm solve's stages inside one process (importing the CLI, numba,
numba's CPU target, loading the kernels, solving), the profile of what the warm row spends.

``simulate`` with the default workers and with ``--workers 1`` (the target: the default is
never slower) run in ``--pairs`` pairs, the two back to back in alternating order; the median
paired difference and the number of pairs in which the default was slower are printed, so that
the verdict compares the settings and not the machine's drift.

Run:  python benchmarks/bench_startup.py [--repeat 5] [--cold-repeat 2] [--install-repeat 1]
          [--pairs 20] [--only solve|simulate] [--stages]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import appl
from problems import BENCH

ROOT = Path(__file__).resolve().parents[1]  # the checkout, installed by the install row
APOMDP = [str(Path(sys.executable).with_name("apomdp"))]  # the console script a user runs
SIM = ["simulate", "--scenario", "reduced", "--iterations", "100", "--seed", "0"]
TIGER = BENCH / "Tiger.pomdp"
SOLVE = ["solve", str(TIGER), "--json"]

CASES: list[tuple[str, list[str], str]] = [
    ("apomdp --help", ["--help"], "<= 0.3 s"),
    ("solve Tiger.pomdp --json (warm cache)", SOLVE, "<= 0.5 s"),
]

#: ``simulate`` with the default workers against ``--workers 1`` (the target: the default is
#: never slower). The two run in pairs, back to back in alternating order, and the median
#: paired difference is printed: this machine's speed drifts by tens of percent within
#: minutes, so five runs of one after five of the other compare machine states, not settings.
PAIRED: list[tuple[str, list[str]]] = [
    ("simulate 1000 trials", [*SIM, "--trials", "1000"]),
    ("simulate 50 trials", [*SIM, "--trials", "50"]),
]


def wall(argv: list[str], env: dict[str, str] | None = None) -> tuple[float, str]:
    """Seconds until ``argv`` exits (it must succeed), and what it wrote on stderr."""
    t0 = time.perf_counter()
    done = subprocess.run(
        argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env
    )
    return time.perf_counter() - t0, done.stderr


def row(name: str, times: list[float], target: str) -> None:
    """One line: the best and the median of ``times``."""
    print(f"{name:42s} {min(times):7.3f}s {statistics.median(times):7.3f}s   {target}")


def paired(name: str, argv: list[str], pairs: int, env: dict[str, str]) -> None:
    """``argv`` with the default workers and with ``--workers 1``, ``pairs`` times each, the
    two back to back in alternating order; their rows, then the median paired difference."""
    cmds = ([*APOMDP, *argv], [*APOMDP, *argv, "--workers", "1"])
    for cmd in cmds:  # warm-up
        wall(cmd, env)
    times: tuple[list[float], list[float]] = ([], [])
    for i in range(pairs):
        for k in (0, 1) if i % 2 == 0 else (1, 0):
            times[k].append(wall(cmds[k], env)[0])
    row(f"{name}, default workers", times[0], "<= 1 worker")
    row(f"{name}, --workers 1", times[1], "")
    diffs = [a - b for a, b in zip(*times, strict=True)]
    slower = sum(d > 0 for d in diffs)
    print(
        f"{'':42s} default - --workers 1, paired: median {statistics.median(diffs) * 1e3:+.0f} "
        f"ms; the default slower in {slower} of {pairs} pairs"
    )


def cold_solve(repeat: int, env: dict[str, str]) -> None:
    """The Tiger solve with an empty numba cache each time: every kernel it needs compiles."""
    times, err = [], ""
    for _ in range(repeat):
        cache = tempfile.mkdtemp(prefix="apomdp-numba-cold-")
        try:
            secs, err = wall([*APOMDP, *SOLVE], {**env, "NUMBA_CACHE_DIR": cache})
        finally:
            shutil.rmtree(cache, ignore_errors=True)
        times.append(secs)
    row("solve Tiger.pomdp --json (cold cache)", times, "<= 10 s, saying what it does")
    print_notes(err)


def print_notes(err: str) -> None:
    """What the last run's progress notes on stderr said: the first and the last."""
    notes = [line.split(": note: ", 1)[1] for line in err.splitlines() if ": note: " in line]
    if notes:
        print(f"{'':42s} stderr said ({len(notes)} notes): {notes[0]}")
        print(f"{'':42s}   ... {notes[-1]}")
    else:
        print(f"{'':42s} stderr said nothing about compiling")


def fresh_install(repeat: int, env: dict[str, str]) -> None:
    """``pip install`` of this checkout into a new virtualenv, then the first solve in it."""
    installs, firsts, err = [], [], ""
    clean = {k: v for k, v in env.items() if k != "NUMBA_CACHE_DIR"}  # numba's own cache
    for _ in range(repeat):
        with tempfile.TemporaryDirectory(prefix="apomdp-install-") as d:
            venv = Path(d) / "venv"
            subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
            pip = [str(venv / "bin" / "pip"), "install", "-q", str(ROOT)]
            installs.append(wall(pip, clean)[0])
            secs, err = wall([str(venv / "bin" / "apomdp"), *SOLVE], clean)
            firsts.append(secs)
    row("pip install . (new venv; compiles kernels)", installs, "")
    row("first solve Tiger.pomdp --json after it", firsts, "<= 10 s")
    print_notes(err)


#: A warm Tiger solve in stages, timed in a fresh process (what the warm solve row spends).
STAGES_CODE = """
import json, sys, time
t = [time.perf_counter()]
import apomdp.cli.main  # the CLI and its verbs (numpy, the formats, the output helpers)
t.append(time.perf_counter())
import numba
t.append(time.perf_counter())
from apomdp.cli.blas import preload_linalg
preload_linalg()  # scipy's BLAS and LAPACK extensions without scipy.linalg (as `solve` does)
t.append(time.perf_counter())
from numba.core.registry import cpu_target
cpu_target.target_context.refresh()  # numba's typing and lowering registries
t.append(time.perf_counter())
from apomdp.solvers.sarsop import SARSOPSolver, compile_kernels
t.append(time.perf_counter())
compile_kernels()  # loads the SARSOP kernels from numba's cache
t.append(time.perf_counter())
from apomdp.formats.pomdp_file import read_pomdp
SARSOPSolver(precision=1e-3).solve(read_pomdp(sys.argv[1]).model)
t.append(time.perf_counter())
print(json.dumps([b - a for a, b in zip(t, t[1:])]))
"""
STAGES = (
    "import the CLI (apomdp.cli.main)",
    "import numba",
    "scipy's BLAS and LAPACK extensions alone",
    "numba CPU target registries",
    "import apomdp.solvers.sarsop",
    "load the SARSOP kernels (numba cache)",
    "read Tiger.pomdp and solve",
)


def stages(repeat: int, env: dict[str, str]) -> None:
    """Where a warm solve's time goes: each stage's best and median over ``repeat`` runs."""
    runs, walls = [], []
    argv = [sys.executable, "-c", STAGES_CODE, str(TIGER)]
    for _ in range(repeat + 1):
        t0 = time.perf_counter()
        out = subprocess.run(argv, check=True, capture_output=True, text=True, env=env).stdout
        walls.append(time.perf_counter() - t0)
        runs.append(json.loads(out))
    runs, walls = runs[1:], walls[1:]  # (the first run warms the caches)
    print("warm solve in stages (a fresh process each run):")
    for i, name in enumerate(STAGES):
        row(f"  {name}", [r[i] for r in runs], "")
    rest = [w - sum(r) for w, r in zip(walls, runs, strict=True)]
    row("  interpreter start and exit (the rest)", rest, "")
    row("  total", walls, "")


def appl_reference(repeat: int) -> None:
    """APPL SARSOP on Tiger: ``pomdpsol``'s wall time if installed, else references.json."""
    sol = appl.pomdpsol()
    if sol:
        with tempfile.TemporaryDirectory() as d:
            argv = [sol, str(TIGER), "--precision", "1e-3", "--timeout", "60"]
            argv += ["-o", str(Path(d) / "out.policy")]
            wall(argv)
            row("APPL pomdpsol Tiger.pomdp (wall)", [wall(argv)[0] for _ in range(repeat)], "")
        return
    ref = BENCH / "references.json"
    if not ref.exists():
        print("APPL: no pomdpsol on PATH or $APPL_POMDPSOL, no references.json")
        return
    tiger = json.loads(ref.read_text(encoding="utf-8")).get(TIGER.name, {})
    final = tiger.get("final", {})
    print(
        f"APPL (references.json; pomdpsol not installed): Tiger to gap 1e-3 in "
        f"{final.get('cpu_seconds', float('nan')):.2f} CPU-s of solving "
        f"(process start not included), gap reached: {tiger.get('gap_1e-3_reached')}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5, help="timed runs per command (default 5)")
    ap.add_argument(
        "--cold-repeat",
        type=int,
        default=2,
        help="cold-cache solves (default 2, ~15 s each; 0: no cold row)",
    )
    ap.add_argument(
        "--install-repeat",
        type=int,
        default=1,
        help="fresh installs, each followed by a first solve (default 1, ~1 min; 0: none)",
    )
    ap.add_argument(
        "--pairs",
        type=int,
        default=20,
        help="pairs of simulate runs, default workers and --workers 1 (default 20, ~1 min)",
    )
    ap.add_argument(
        "--only",
        choices=("all", "solve", "simulate"),
        default="all",
        help="'solve': the --help and solve rows only; 'simulate': the simulate pairs only",
    )
    ap.add_argument(
        "--no-bytecode", action="store_true", help="measure without Python's bytecode cache"
    )
    ap.add_argument(
        "--stages", action="store_true", help="also time the warm solve's stages in-process"
    )
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error(f"--repeat must be at least 1, got {args.repeat}")
    if args.cold_repeat < 0:
        ap.error(f"--cold-repeat must be at least 0, got {args.cold_repeat}")
    if args.install_repeat < 0:
        ap.error(f"--install-repeat must be at least 0, got {args.install_repeat}")
    if args.pairs < 1:
        ap.error(f"--pairs must be at least 1, got {args.pairs}")
    env = dict(os.environ)
    pyc = None
    if args.no_bytecode:
        env["PYTHONDONTWRITEBYTECODE"] = "1"
    else:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        pyc = tempfile.mkdtemp(prefix="apomdp-pyc-")
        env["PYTHONPYCACHEPREFIX"] = pyc
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}; best and median of {args.repeat} runs after a warm-up "
        f"({args.pairs} pairs for simulate); "
        f"bytecode cache {'off' if args.no_bytecode else 'on'}"
    )
    print(f"{'command':42s} {'best':>8s} {'median':>8s}   target")
    try:
        for name, argv, target in CASES if args.only != "simulate" else ():
            wall([*APOMDP, *argv], env)
            row(name, [wall([*APOMDP, *argv], env)[0] for _ in range(args.repeat)], target)
            if argv is SOLVE:
                if args.stages:
                    stages(args.repeat, env)
                if args.cold_repeat:
                    cold_solve(args.cold_repeat, env)
                if args.install_repeat:
                    fresh_install(args.install_repeat, env)
                appl_reference(args.repeat)
        for name, argv in PAIRED if args.only != "solve" else ():
            paired(name, argv, args.pairs, env)
    finally:
        if pyc is not None:
            shutil.rmtree(pyc, ignore_errors=True)


if __name__ == "__main__":
    main()

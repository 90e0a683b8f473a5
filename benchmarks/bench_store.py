"""How long a step's commit takes in the session database, with and without background WAL
checkpoints (``apomdp.service.checkpointer``; issue 12, the service's p99 at 16 clients).

16 sessions, ``--steps`` steps appended round-robin through :meth:`Store.append_step` (one
committed transaction each, as the service does before it replies), on a real SQLite file in
a temporary directory. With SQLite's automatic checkpoint alone, the commit that fills the
log to 1000 pages copies and syncs it: a stall every ~800 steps, which every request queued
behind that step waits for too. The rows print the commit's latency percentiles, the count
of stalls over 3 ms, the log's size at the end and the background checkpoints run.

Run:  python benchmarks/bench_store.py [--steps 16000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import sqlite3
import tempfile
import time
from pathlib import Path

import numpy as np

from apomdp.service.store import Store

SESSIONS = 16


def append_latencies(path: Path, steps: int, background: bool) -> tuple[np.ndarray, int, int]:
    """Each append's seconds, the WAL's size in bytes at the end, and background checkpoints."""
    store = Store(path, background_checkpoints=background)
    ids = [f"s{k:02d}" for k in range(SESSIONS)]
    for sid in ids:  # bare sessions: only the steps table is measured
        store.create_session(sid, {}, {}, 0.0)
    out = np.empty(steps)
    for i in range(steps):
        t0 = time.perf_counter()
        store.append_step(ids[i % SESSIONS], i // SESSIONS, 1, 2, time.time())
        out[i] = time.perf_counter() - t0
    wal = os.path.getsize(f"{path}-wal")
    done = store._checkpointer.checkpoints if store._checkpointer is not None else 0
    store.close()
    return out, wal, done


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=16000, help="steps appended (default 16000)")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each kind, alternated (3)")
    args = ap.parse_args()
    if args.steps < 1000:
        ap.error(f"--steps must be at least 1000 (a checkpoint is due every ~800): {args.steps}")
    if args.repeat < 1:
        ap.error(f"--repeat must be at least 1, got {args.repeat}")
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, SQLite {sqlite3.sqlite_version}; "
        f"{SESSIONS} sessions, {args.steps} steps per run, synchronous=NORMAL"
    )
    print(
        f"{'checkpoints':26s} {'p50 ms':>7s} {'p99 ms':>7s} {'p99.9 ms':>8s} {'max ms':>7s} "
        f"{'> 3 ms':>6s} {'WAL MB':>7s} {'in bg':>6s}"
    )
    with tempfile.TemporaryDirectory(prefix="apomdp-bench-store-") as d:
        for r in range(args.repeat):
            for background in (False, True):
                path = Path(d) / f"run{r}-{background}.db"
                lat, wal, done = append_latencies(path, args.steps, background)
                ms = lat * 1e3
                name = "background thread" if background else "SQLite's automatic only"
                print(
                    f"{name:26s} {np.median(ms):7.3f} {np.percentile(ms, 99):7.3f} "
                    f"{np.percentile(ms, 99.9):8.3f} {ms.max():7.2f} {int((ms > 3).sum()):6d} "
                    f"{wal / 2**20:7.1f} {done:6d}"
                )


if __name__ == "__main__":
    main()

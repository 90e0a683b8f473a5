"""Background WAL checkpoints, so that a step's commit never waits for one.

In WAL mode SQLite appends each commit to the write-ahead log; a *checkpoint* copies the log's
pages into the database file and syncs it. By default the committing connection runs one
itself once the log reaches 1000 pages, inside that commit: on this project's 2-core machine
it takes 11-15 ms, every ~800 steps, and every request waiting behind that step waits too
(the service's p99 at 16 clients, ``benchmarks/bench_store.py``).

:class:`WalCheckpointer` runs ``PRAGMA wal_checkpoint(PASSIVE)`` on its own connection, in a
thread, after every :data:`EVERY` commits (and at least once a second). A passive checkpoint
takes no lock a writer needs, so commits go on meanwhile (the sqlite3 module releases the
GIL while SQLite works). The committing connection keeps its automatic checkpoint, which
still rewinds the log once it is 1000 pages long (a checkpoint that runs while commits keep
arriving can never rewind it by itself); by then the background has copied nearly every
page, so that checkpoint has little left to write and sync (2-5 ms measured, instead of
11-15). The thread starts with the store's first commit: a store that is only read has none.

Durability is unchanged: a checkpoint copies only committed transactions, and the thread's
connection syncs as the store's does (``synchronous`` NORMAL or FULL).
"""

from __future__ import annotations

import sqlite3
import threading
from contextlib import suppress

#: Commits between two background checkpoints.
EVERY = 64

#: Seconds between two background checkpoints when commits are few.
IDLE_SECONDS = 1.0


class WalCheckpointer:
    """A thread that checkpoints the WAL of the database ``path`` (see the module docstring).

    Parameters
    ----------
    path
        The database file (in WAL mode).
    synchronous
        The store's ``synchronous`` setting (``"NORMAL"`` or ``"FULL"``), used for the
        checkpoints' syncs.
    """

    def __init__(self, path: str, synchronous: str) -> None:
        self._path = path
        self._synchronous = synchronous
        self._db: sqlite3.Connection | None = None
        self._thread: threading.Thread | None = None
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._writes = 0
        #: Checkpoints run so far (for tests and benchmarks).
        self.checkpoints = 0

    def wrote(self) -> None:
        """Count one commit; every :data:`EVERY` wakes the thread, which the first commit
        starts (a store that is only read has none). Call it under the store's lock.

        If the thread's connection cannot be opened, there is no thread: SQLite's automatic
        checkpoints go on as without one, and the commit already made stands.
        """
        if self._thread is None and not self._stop.is_set():
            try:
                db = sqlite3.connect(self._path, isolation_level=None, check_same_thread=False)
                db.execute(f"PRAGMA synchronous={self._synchronous}")
            except sqlite3.Error:
                self._stop.set()
                return
            self._db = db
            self._thread = threading.Thread(
                target=self._run, args=(db,), name="apomdp-checkpoint", daemon=True
            )
            self._thread.start()
        self._writes += 1
        if self._writes >= EVERY:
            self._writes = 0
            self._wake.set()

    @property
    def running(self) -> bool:
        """Whether the thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    def _run(self, db: sqlite3.Connection) -> None:
        while True:
            self._wake.wait(IDLE_SECONDS)
            self._wake.clear()
            if self._stop.is_set():
                break
            with suppress(sqlite3.Error):  # best effort: the writer's own checkpoint remains
                db.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchall()
                self.checkpoints += 1

    def stop(self) -> None:
        """End the thread and close its connection (idempotent)."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join()
        if self._db is not None:
            self._db.close()

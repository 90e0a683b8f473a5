"""Per-session leases: the one writer of each session among the replicas of a PostgreSQL store.

Several services (replicas) may share one PostgreSQL database; any of them serves any session,
but a session has one writer at a time: the replica holding its **lease**, a row of
``session_leases`` (session, owner, generation, expires on the database server's clock,
wanted). The rules:

- A replica *acquires* a session's lease when it has none or the holder's has expired (or is
  its own); each acquisition raises the generation by one. It then rebuilds the session from
  the store (its steps replayed, its installed plans re-solved at their logged snapshots).
- Every write of a session (a step, a plan, an operator's event, an undo, a delete) is
  **fenced**: it commits only while the row still names this replica and the generation it
  acquired (a step is one ``INSERT ... SELECT ... FOR SHARE`` on the lease row, so a takeover
  waits for a step being written, and a write after a takeover writes nothing). A fenced write
  that finds the lease gone raises :class:`~apomdp.service.errors.LeaseLost`, and the replica
  drops the session: the client's retry reaches the new holder.
- The holder *renews* its leases every third of :data:`LEASE_SECONDS`, on the server's clock;
  a replica that dies (or loses the database for longer) loses them once they expire, and the
  next request for one of its sessions, at any replica, takes it over.
- A replica that wants a session a live replica holds marks the row ``wanted`` and notifies
  channel :data:`CHANNEL`; the holder finishes the step it may be writing, drops the session
  and expires the lease at once (also on renewal, should the notification be missed), so a
  session follows its robot's requests between replicas within milliseconds. Routing each
  robot to one replica (the client keeps to one URL until it fails; nginx ``hash``) keeps
  such moves to failovers.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
import uuid
from collections.abc import Callable
from contextlib import suppress
from typing import Any

from apomdp.errors import ValidationError
from apomdp.service.errors import LeaseLost, NotFound

logger = logging.getLogger(__name__)

#: Seconds a lease lasts unless renewed (renewed every third of it).
LEASE_SECONDS = 3.0
#: The shortest and longest lease a store may be given.
MIN_LEASE_SECONDS, MAX_LEASE_SECONDS = 0.3, 3600.0
#: The channel a replica that wants a session notifies its holder on.
CHANNEL = "apomdp_leases"
#: Seconds between two attempts to take a lease held by another replica.
POLL_SECONDS = 0.02

#: The lease table (PostgreSQL only: one SQLite database has one writer).
LEASE_TABLE = """CREATE TABLE IF NOT EXISTS session_leases (
    session    TEXT PRIMARY KEY REFERENCES sessions(id) ON DELETE CASCADE,
    owner      TEXT NOT NULL,
    generation BIGINT NOT NULL,
    expires    DOUBLE PRECISION NOT NULL,
    wanted     TEXT
)"""

_NOW = "EXTRACT(EPOCH FROM clock_timestamp())"
_ACQUIRE = (
    "INSERT INTO session_leases (session, owner, generation, expires, wanted) "
    f"VALUES (%s, %s, 1, {_NOW} + %s, NULL) ON CONFLICT (session) DO UPDATE SET "
    "owner = EXCLUDED.owner, generation = session_leases.generation + 1, "
    "expires = EXCLUDED.expires, wanted = NULL "
    f"WHERE session_leases.expires < {_NOW} OR session_leases.owner = EXCLUDED.owner "
    "RETURNING generation"
)
_WANT = "UPDATE session_leases SET wanted = %s WHERE session = %s AND owner <> %s RETURNING owner"
_RENEW = (
    f"UPDATE session_leases SET expires = {_NOW} + %s WHERE owner = %s "
    "RETURNING session, generation, wanted"
)
_RELEASE = (
    "UPDATE session_leases SET expires = 0, wanted = NULL "
    "WHERE session = %s AND owner = %s AND generation = %s"
)
#: The fence of a session's writes, in the store's ``?`` style (run inside their transaction).
FENCE = "SELECT 1 FROM session_leases WHERE session = ? AND owner = ? AND generation = ? FOR SHARE"


def check_lease_seconds(seconds: object) -> None:
    """Refuse a lease length outside ``[MIN_LEASE_SECONDS, MAX_LEASE_SECONDS]``.

    Raises
    ------
    ValidationError
        Naming ``lease_seconds``.
    """
    ok = isinstance(seconds, int | float) and not isinstance(seconds, bool)
    if not ok or not MIN_LEASE_SECONDS <= seconds <= MAX_LEASE_SECONDS:  # type: ignore[operator]
        raise ValidationError(
            "lease_seconds",
            f"must be in [{MIN_LEASE_SECONDS:g}, {MAX_LEASE_SECONDS:g}] seconds, got {seconds!r}",
        )


def replica_name() -> str:
    """A name for this replica, unique among the replicas ever started: host, pid and a nonce."""
    return f"{socket.gethostname()[:32]} pid {os.getpid()} {uuid.uuid4().hex[:6]}"


def fenced_insert(sql: str) -> str:
    """``INSERT INTO t (...) VALUES (?, ...)`` rewritten to insert only while the lease row
    names the writer (three more parameters: session, owner, generation)."""
    head, values = sql.split(" VALUES (", 1)
    return (
        f"{head} SELECT {values.rstrip(')')} FROM session_leases "
        "WHERE session = ? AND owner = ? AND generation = ? FOR SHARE"
    )


class Leases:
    """The leases one replica holds, and the thread that renews them and hands sessions over.

    Parameters
    ----------
    connect
        Opens a new autocommit psycopg connection to the database (for the listener).
    pooled
        ``pooled(what)``: a context manager lending a pooled psycopg connection, its errors
        raised as :class:`~apomdp.service.errors.StoreError` naming ``what``.
    seconds
        How long a lease lasts unless renewed (:data:`LEASE_SECONDS`).

    Notes
    -----
    :attr:`on_release` (set by the service) is called, from the lease thread, with a session
    id whose lease is lost or wanted by another replica; it must stop serving the session and
    then call :meth:`release` (for a wanted one).
    """

    def __init__(
        self,
        connect: Callable[[], Any],
        pooled: Callable[[str], Any],
        seconds: float = LEASE_SECONDS,
    ) -> None:
        check_lease_seconds(seconds)
        self.owner = replica_name()
        self.seconds = float(seconds)
        self._connect = connect
        self._pooled = pooled
        self._lock = threading.Lock()
        self._held: dict[str, int] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.on_release: Callable[[str, bool], None] = lambda sid, wanted: None
        #: Leases acquired (new, or taken over), handed over on request, and lost (counters).
        self.counts = {"acquired": 0, "handed_over": 0, "lost": 0}

    # ------------------------------------------------------------------ lookup
    def generation(self, session_id: str) -> int | None:
        """The generation this replica holds ``session_id``'s lease at (``None``: not held)."""
        with self._lock:
            return self._held.get(session_id)

    def fence(self, session_id: str) -> tuple[str, str, int]:
        """The parameters of :data:`FENCE` for a write of ``session_id``.

        Raises
        ------
        LeaseLost
            If this replica does not hold the session's lease.
        """
        g = self.generation(session_id)
        if g is None:
            raise LeaseLost(session_id)
        return session_id, self.owner, g

    def held(self) -> list[str]:
        """The sessions whose leases this replica holds."""
        with self._lock:
            return list(self._held)

    # --------------------------------------------------------------- changes
    def adopt(self, db: Any, session_ids: list[str]) -> None:
        """Lease new sessions (generation 1) in the transaction ``db`` that records them."""
        for sid in session_ids:
            db.execute(
                "INSERT INTO session_leases (session, owner, generation, expires) "
                f"VALUES (?, ?, 1, {_NOW} + ?)",
                (sid, self.owner, self.seconds),
            )
        with self._lock:
            for sid in session_ids:
                self._held[sid] = 1

    def try_acquire(self, session_id: str) -> int | None:
        """Take ``session_id``'s lease if it is free or expired; its generation, or ``None``
        (a live replica holds it).

        Raises
        ------
        NotFound
            If no such session is stored.
        """
        import psycopg

        with self._pooled("take the session's lease") as conn:
            try:
                row = conn.execute(_ACQUIRE, (session_id, self.owner, self.seconds)).fetchone()
            except psycopg.errors.ForeignKeyViolation:
                raise NotFound("session", f"no session {session_id!r}") from None
        if row is None:
            return None
        with self._lock:
            self._held[session_id] = int(row[0])
            self.counts["acquired"] += 1
        return int(row[0])

    def acquire(self, session_id: str, wait: float | None = None) -> int:
        """Take ``session_id``'s lease, asking a live holder to hand it over and waiting for
        it (or for its lease to expire) at most ``wait`` seconds (default: a lease's length
        and a half).

        Raises
        ------
        NotFound
            If no such session is stored.
        LeaseLost
            If it is still held elsewhere after ``wait``.
        """
        limit = self.seconds * 1.5 if wait is None else wait
        deadline = time.monotonic() + limit
        asked = 0.0
        while True:
            g = self.try_acquire(session_id)
            if g is not None:
                return g
            now = time.monotonic()
            if now >= deadline:
                raise LeaseLost(session_id, waited=limit)
            if now - asked >= self.seconds / 3:  # (again, should the holder have missed it)
                self._want(session_id)
                asked = now
            time.sleep(POLL_SECONDS)

    def _want(self, session_id: str) -> None:
        with self._pooled("ask for the session") as conn:
            holder = conn.execute(_WANT, (self.owner, session_id, self.owner)).fetchone()
            if holder is not None:
                conn.execute("SELECT pg_notify(%s, %s)", (CHANNEL, session_id))

    def release(self, session_id: str) -> None:
        """Give ``session_id``'s lease up (expired at once); a no-op if it is not held."""
        with self._lock:
            g = self._held.pop(session_id, None)
        if g is None:
            return
        with self._pooled("give the session's lease up") as conn:
            conn.execute(_RELEASE, (session_id, self.owner, g))

    def forget(self, session_id: str) -> None:
        """Stop holding ``session_id`` without writing (a deleted session, a lost lease)."""
        with self._lock:
            self._held.pop(session_id, None)

    # ---------------------------------------------------------------- thread
    def start(self) -> None:
        """Start renewing (every third of a lease) and listening for sessions wanted elsewhere."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="apomdp-leases", daemon=True)
            self._thread.start()

    def renew(self) -> None:
        """Renew every lease held; give up those found lost, hand over those wanted."""
        with self._lock:
            mine = dict(self._held)
        if not mine:
            return
        with self._pooled("renew the leases") as conn:
            rows = conn.execute(_RENEW, (self.seconds, self.owner)).fetchall()
        found = {str(r[0]): (int(r[1]), r[2]) for r in rows}
        for sid, g in mine.items():
            got = found.get(sid)
            if got is None or got[0] != g:
                with self._lock:
                    lost = self._held.get(sid) == g  # (not released or taken again meanwhile)
                    if lost:
                        self._held.pop(sid)
                        self.counts["lost"] += 1
                if lost:
                    logger.warning("session %s: its lease was taken over; not served here", sid)
                    self.on_release(sid, False)
            elif got[1] is not None:
                self._hand_over(sid)

    def _hand_over(self, sid: str) -> None:
        if self.generation(sid) is None:
            return
        self.on_release(sid, True)
        with self._lock:
            self.counts["handed_over"] += 1

    def _run(self) -> None:
        period = self.seconds / 3
        conn: Any = None
        next_renewal = 0.0
        while not self._stop.is_set():
            try:
                if conn is None:
                    conn = self._connect()
                    conn.execute(f"LISTEN {CHANNEL}")
                wait = max(0.0, next_renewal - time.monotonic())
                for n in conn.notifies(timeout=wait, stop_after=1):
                    self._hand_over(str(n.payload))
                if time.monotonic() >= next_renewal:
                    self.renew()
                    next_renewal = time.monotonic() + period
            except Exception as e:  # the database went away: try again shortly
                logger.warning("leases: %s; retrying", " ".join(str(e).split()) or e)
                if conn is not None:
                    with suppress(Exception):
                        conn.close()
                conn = None
                self._stop.wait(min(period, 0.5))
        if conn is not None:
            with suppress(Exception):
                conn.close()

    def close(self, release: bool = True) -> None:
        """Stop the thread and (``release``) expire every lease held, so other replicas take
        the sessions over at once."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        with self._lock:
            held, self._held = dict(self._held), {}
        if release and held:
            with suppress(Exception), self._pooled("give the leases up") as conn:
                conn.execute(
                    "UPDATE session_leases SET expires = 0, wanted = NULL WHERE owner = %s",
                    (self.owner,),
                )


__all__ = [
    "CHANNEL",
    "FENCE",
    "LEASE_SECONDS",
    "LEASE_TABLE",
    "MAX_LEASE_SECONDS",
    "MIN_LEASE_SECONDS",
    "Leases",
    "check_lease_seconds",
    "fenced_insert",
]

"""PostgreSQL store of robot sessions: the same tables, rows and promise as the SQLite one.

:class:`PostgresStore` is a :class:`~apomdp.service.store.Store` whose database is a
PostgreSQL server (``postgresql://user@host:port/database``), reached through a pool of
psycopg 3 connections in autocommit mode: every step is one ``INSERT`` committed before the
service replies, as with SQLite; the server's ``synchronous_commit`` (on by default) decides
whether that commit waits for its disk, so an acknowledged step survives a crash of the service
and a restart of the database server alike. The schema is the SQLite one in PostgreSQL's types
(:func:`postgres_schema`), versioned in a table ``apomdp_schema`` and upgraded in place; a
newer version is refused.

The store's SQL is written once, with ``?`` placeholders; :class:`_Connection` hands it to
psycopg with ``%s`` ones. Writes run at PostgreSQL's default isolation (read committed); the
population's consistent read is a repeatable-read transaction.
"""

from __future__ import annotations

import functools
import os
import re
import socket
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager, suppress
from typing import Any
from urllib.parse import urlsplit, urlunsplit

from apomdp.service.errors import LeaseLost, StoreError
from apomdp.service.leases import (
    FENCE,
    LEASE_SECONDS,
    LEASE_TABLE,
    Leases,
    check_lease_seconds,
    fenced_insert,
)
from apomdp.service.store import Store
from apomdp.service.store_schema import (
    SCHEMA,
    SCHEMA_VERSION,
    STEP_COLUMNS,
    STEP_KEY_INDEX,
    TABLES,
)

#: Seconds to wait for a connection (at start and from the pool).
CONNECT_TIMEOUT = 5.0
#: Most connections a store opens to its server.
POOL_SIZE = 8
#: The advisory lock on a database: held shared by each replica serving it, exclusive by a
#: tool that must be its one writer (``apomdp store copy``, ``migrate``).
WRITER_LOCK = 0x61706F6D  # "apom"


#: The advisory lock an upgrade of the schema holds for its transaction.
SCHEMA_LOCK = WRITER_LOCK + 1


def is_postgres_url(text: str) -> bool:
    """Whether ``text`` names a PostgreSQL database (``postgresql://`` or ``postgres://``)."""
    return text.startswith(("postgresql://", "postgres://"))


def redacted(url: str) -> str:
    """``url`` without its password (for messages and logs)."""
    parts = urlsplit(url)
    if parts.password is None:
        return url
    host = parts.hostname or ""
    netloc = f"{parts.username}:***@{host}" + (f":{parts.port}" if parts.port else "")
    return urlunsplit(parts._replace(netloc=netloc))


def postgres_schema() -> list[str]:
    """:data:`~apomdp.service.store_schema.SCHEMA` in PostgreSQL's types and syntax, one
    statement each."""
    text = SCHEMA.replace(" WITHOUT ROWID", "")
    text = re.sub(r"\bREAL\b", "DOUBLE PRECISION", text)
    text = re.sub(r"\bINTEGER\b", "BIGINT", text)
    text = re.sub(r"\bBLOB\b", "BYTEA", text)
    return [s.strip() for s in text.split(";") if s.strip()]


def _pg_type(sql_type: str) -> str:
    return {"REAL": "DOUBLE PRECISION", "INTEGER": "BIGINT"}.get(sql_type, sql_type)


@functools.lru_cache(maxsize=256)
def _psycopg_sql(sql: str, with_parameters: bool) -> str:
    """The store's SQL for psycopg: ``%s`` placeholders (a literal ``%`` doubled, as psycopg
    reads it only in a query with parameters), and its transaction statements."""
    if sql == "BEGIN IMMEDIATE":  # (SQLite's write transaction)
        return "BEGIN"
    if sql == "BEGIN":  # (a consistent read: SQLite's read transaction is a snapshot)
        return "BEGIN ISOLATION LEVEL REPEATABLE READ"
    if not with_parameters:
        return sql
    return sql.replace("%", "%%").replace("?", "%s")


class _Connection:
    """A psycopg connection that takes the store's ``?``-style SQL (the subset the
    :class:`~apomdp.service.store.Store` uses of ``sqlite3.Connection``)."""

    def __init__(self, conn: Any) -> None:
        self._conn = conn

    def execute(self, sql: str, parameters: Sequence[Any] = (), /) -> Any:
        values = tuple(parameters)
        return self._conn.execute(_psycopg_sql(sql, bool(values)), values or None)

    def executemany(self, sql: str, parameters: Any, /) -> Any:
        with self._conn.cursor() as cur:
            cur.executemany(_psycopg_sql(sql, True), [tuple(p) for p in parameters])
            return cur

    @property
    def in_transaction(self) -> bool:
        from psycopg.pq import TransactionStatus

        return bool(self._conn.info.transaction_status != TransactionStatus.IDLE)

    def rollback(self) -> None:
        self._conn.execute("ROLLBACK")


def _one_line(e: BaseException) -> str:
    """A database error as one line (psycopg's messages span lines, with hints)."""
    text = " ".join(str(e).split())
    return text or type(e).__name__


class PostgresStore(Store):
    """The session database on a PostgreSQL server (thread-safe: a pool of connections).

    Parameters
    ----------
    url
        ``postgresql://user[:password]@host[:port]/database`` (libpq's URL; ``?sslmode=...``
        and the other libpq parameters work).
    pool_size
        Most connections open at once.
    timeout
        Seconds to wait for the server at start, and for a free connection.
    lease_seconds
        How long a replica's lease on a session lasts unless renewed (see
        :mod:`apomdp.service.leases`): a replica that dies loses its sessions this long.

    Raises
    ------
    StoreError
        If the server cannot be reached, the database does not exist, or it holds a newer
        schema or a damaged one (nothing is written then).
    """

    def __init__(
        self,
        url: str,
        pool_size: int = POOL_SIZE,
        timeout: float = CONNECT_TIMEOUT,
        lease_seconds: float = LEASE_SECONDS,
    ) -> None:
        try:
            import psycopg
            from psycopg_pool import ConnectionPool, PoolTimeout
        except ImportError:
            raise StoreError(
                "db: PostgreSQL needs psycopg: pip install 'apomdp[postgresql]'"
            ) from None
        self.url = url
        self.path = redacted(url)
        #: Every commit waits for the server (its ``synchronous_commit`` decides the disk).
        self.durable = True
        self._lock = threading.Lock()
        self._idle = threading.Condition(self._lock)
        self._writing = 0
        self._closed = False
        self._stopped = False
        self._writer = None
        self._checkpointer = None
        self._holder: Any = None
        self._timeout = float(timeout)
        check_lease_seconds(lease_seconds)
        self._lease_seconds = float(lease_seconds)
        #: The sessions this replica writes (``None`` until :meth:`serve`).
        self.leases: Leases | None = None
        self._errors: tuple[type[BaseException], ...] = (psycopg.Error,)
        app = f"apomdp pid {os.getpid()} on {socket.gethostname()}"[:63]
        try:  # the server must answer before a pool is made (a clear error, at once)
            probe = psycopg.connect(url, connect_timeout=max(1, int(timeout)),
                                    application_name=app, autocommit=True)  # fmt: skip
        except psycopg.Error as e:
            raise StoreError(f"db: cannot connect to {self.path}: {_one_line(e)}") from None
        except Exception as e:  # a malformed URL (psycopg.ProgrammingError is a psycopg.Error)
            raise StoreError(f"db: {self.path} is not a PostgreSQL URL: {_one_line(e)}") from None
        try:
            with probe:
                check_postgres_schema(probe, self.path)
                upgrade_postgres_schema(probe)
        except psycopg.Error as e:
            raise StoreError(f"db: {self.path} is not a usable session database: "
                             f"{_one_line(e)}") from None  # fmt: skip
        self._pool = ConnectionPool(
            url, min_size=1, max_size=max(1, int(pool_size)), timeout=timeout, open=False,
            kwargs={"autocommit": True, "application_name": app}, name="apomdp",
        )  # fmt: skip
        try:
            self._pool.open(wait=True, timeout=timeout)
        except PoolTimeout:
            self._pool.close()
            raise StoreError(f"db: no connection to {self.path} within {timeout:g} s") from None
        self._app = app

    # ------------------------------------------------------------------ helpers
    @contextmanager
    def _raw(self, what: str) -> Iterator[Any]:
        """A pooled psycopg connection itself (``%s`` placeholders), its errors raised as
        :class:`~apomdp.service.errors.StoreError` naming ``what``."""
        with self._guard(what, raw=True) as conn:
            yield conn

    @contextmanager
    def _guard(self, what: str, write: bool = False, raw: bool = False) -> Iterator[Any]:
        from psycopg_pool import PoolTimeout

        with self._lock:
            if self._closed:
                raise StoreError(f"db: cannot {what}: the store is closed")
            if write and self._stopped:
                raise StoreError(f"db: cannot {what}: the service is shutting down")
            if write:
                self._writing += 1
        try:
            with self._pool.connection() as conn:
                db = _Connection(conn)
                try:
                    yield conn if raw else db
                except self._errors as e:
                    if db.in_transaction:
                        with suppress(*self._errors):
                            db.rollback()
                    raise StoreError(f"db: cannot {what}: {_one_line(e)}") from None
        except PoolTimeout:
            raise StoreError(
                f"db: cannot {what}: no connection to {self.path} within {self._timeout:g} s"
            ) from None
        except self._errors as e:  # the connection itself failed
            raise StoreError(f"db: cannot {what}: {_one_line(e)}") from None
        finally:
            if write:
                with self._lock:
                    self._writing -= 1
                    self._idle.notify_all()

    @property
    def journal_mode(self) -> str:
        """``"postgresql"`` (the server's write-ahead log)."""
        return "postgresql"

    # ------------------------------------------------------------ ownership
    def _connect(self) -> Any:
        """A new autocommit connection of this store's own (not from the pool)."""
        import psycopg

        return psycopg.connect(self.url, autocommit=True, application_name=self._app,
                               connect_timeout=max(1, int(self._timeout)))  # fmt: skip

    def claim(self) -> None:
        """Become the database's one writer until :meth:`close` (for a tool such as ``apomdp
        store copy``): the advisory lock :data:`WRITER_LOCK`, exclusive, held on a connection
        of its own (released by the server if this process dies).

        Raises
        ------
        StoreError
            If a service or another tool holds it (naming one), or the server cannot be
            reached.
        """
        self._lock_database(shared=False)

    def serve(self) -> None:
        """Become one of the database's replicas until :meth:`close`: the advisory lock
        shared (so a tool that must be the one writer is refused meanwhile), and the sessions'
        leases (:mod:`apomdp.service.leases`) renewed by a thread of their own.

        Raises
        ------
        StoreError
            If a tool holds the database, or the server cannot be reached.
        """
        self._lock_database(shared=True)
        if self.leases is None:
            self.leases = Leases(self._connect, self._raw, self._lease_seconds)
            self.leases.start()

    def _lock_database(self, shared: bool) -> None:
        if self._holder is not None:
            return
        import psycopg

        how = "pg_try_advisory_lock_shared" if shared else "pg_try_advisory_lock"
        try:
            conn = self._connect()
            got = conn.execute(f"SELECT {how}(%s)", (WRITER_LOCK,)).fetchone()
        except psycopg.Error as e:
            raise StoreError(f"db: cannot lock {self.path}: {_one_line(e)}") from None
        if got is None or not got[0]:
            holder = ""
            with suppress(psycopg.Error):
                row = conn.execute(
                    "SELECT a.application_name FROM pg_locks l JOIN pg_stat_activity a "
                    "ON a.pid = l.pid WHERE l.locktype = 'advisory' AND l.objid = %s "
                    "AND l.granted LIMIT 1",
                    (WRITER_LOCK,),
                ).fetchone()
                holder = f" ({row[0]})" if row and row[0] else ""
            conn.close()
            what = "a tool that must be its one writer" if shared else "another apomdp service"
            raise StoreError(
                f"db: {self.path} is in use by {what}{holder}; stop it first, or give this "
                "one another database"
            )
        self._holder = conn

    # ------------------------------------------------------------ fencing
    def own(self, db: Any, session_ids: list[str]) -> None:
        """Lease sessions just inserted in transaction ``db`` to this replica."""
        if self.leases is not None:
            self.leases.adopt(db, session_ids)

    def _fence(self, db: Any, session_id: str) -> None:
        """(in a transaction) Lock the lease row of ``session_id`` shared, or raise
        :class:`~apomdp.service.errors.LeaseLost` if it no longer names this replica."""
        if self.leases is None:
            return
        if db.execute(FENCE, self.leases.fence(session_id)).fetchone() is None:
            self.leases.forget(session_id)
            raise LeaseLost(session_id)

    def _insert(self, what: str, sql: str, params: tuple[Any, ...], session_id: str) -> None:
        """One ``INSERT`` of a row of session ``session_id``, committed when this returns;
        for a replica, only while it holds the session's lease (one statement that locks
        the lease row; :class:`~apomdp.service.errors.LeaseLost` if it wrote nothing)."""
        if self.leases is None:
            with self._guard(what, write=True) as db:
                db.execute(sql, params)
            return
        fence = self.leases.fence(session_id)
        with self._guard(what, write=True) as db:
            written = db.execute(_fenced(sql), (*params, *fence)).rowcount
        if written != 1:
            self.leases.forget(session_id)
            raise LeaseLost(session_id)

    # ------------------------------------------------------------------ life
    def stop_writes(self, timeout: float = 5.0) -> None:
        """Refuse every write from now on, once the writes in progress have committed (at
        most ``timeout`` seconds)."""
        deadline = time.monotonic() + timeout
        with self._lock:
            self._stopped = True
            while self._writing and time.monotonic() < deadline:
                self._idle.wait(max(0.0, deadline - time.monotonic()))

    def close(self) -> None:
        """Give the leases up (other replicas take the sessions over at once), close the
        pool and release the database's lock (idempotent)."""
        with self._lock:
            if self._closed:
                return
        if self.leases is not None:
            self.leases.close()
        with self._lock:
            self._closed = True
        with suppress(Exception):
            self._pool.close(timeout=self._timeout)
        if self._holder is not None:
            with suppress(Exception):
                self._holder.close()
            self._holder = None


@functools.lru_cache(maxsize=16)
def _fenced(sql: str) -> str:
    return fenced_insert(sql)


def check_postgres_schema(conn: Any, where: str) -> None:
    """Refuse a database of a newer schema, or one with some of the session tables only.

    Raises
    ------
    StoreError
        Naming ``where`` and what is wrong.
    """
    tables = {
        str(r[0])
        for r in conn.execute(
            "SELECT table_name FROM information_schema.tables WHERE table_schema = current_schema()"
        )
    }
    version = 0
    if "apomdp_schema" in tables:
        row = conn.execute("SELECT version FROM apomdp_schema").fetchone()
        version = 0 if row is None else int(row[0])
    if version > SCHEMA_VERSION:
        raise StoreError(
            f"db: {where} has schema version {version}; this apomdp reads up to {SCHEMA_VERSION}"
        )
    ours = tables & set(TABLES)
    if ours and version == 0:
        raise StoreError(
            f"db: {where} holds tables named like apomdp's ({', '.join(sorted(ours))}) but no "
            "apomdp_schema; refusing to start on it: give this service a database of its own"
        )
    if version:
        missing = [t for t in TABLES if t not in tables]
        if missing:
            raise StoreError(
                f"db: {where} has no table {missing[0]!r} (damaged?); refusing to start on it: "
                "restore it from a backup, or use a new database"
            )


def upgrade_postgres_schema(conn: Any) -> None:
    """Create what is missing (tables, step columns, the key index) and stamp the version, in
    one transaction."""
    with conn.transaction():
        # one upgrade at a time (replicas starting together would race in CREATE TABLE)
        conn.execute("SELECT pg_advisory_xact_lock(%s)", (SCHEMA_LOCK,))
        for statement in postgres_schema():
            conn.execute(statement)
        for column, sql_type in STEP_COLUMNS:
            kind = _pg_type(sql_type)
            conn.execute(f"ALTER TABLE steps ADD COLUMN IF NOT EXISTS {column} {kind}")
        conn.execute(STEP_KEY_INDEX)
        conn.execute(LEASE_TABLE)
        conn.execute("CREATE TABLE IF NOT EXISTS apomdp_schema (version BIGINT NOT NULL)")
        conn.execute("DELETE FROM apomdp_schema")
        conn.execute("INSERT INTO apomdp_schema (version) VALUES (%s)", (SCHEMA_VERSION,))


__all__ = ["PostgresStore", "is_postgres_url", "postgres_schema", "redacted"]

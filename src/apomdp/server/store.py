"""SQLite store of robot sessions: a write-ahead log that a restarted service replays.

What is stored per session is the minimum that reproduces it exactly:

- ``sessions``: the id, the configuration (JSON, as validated) and the effective value
  functions (JSON), so a restart never re-draws random values;
- ``steps``: one row per accepted step, ``(step, state, action, at)`` — the observed flat state
  and the action the robot was told to take. Consecutive rows are the transitions
  ``(s_{k-1}, a_{k-1}, s_k)`` the model learned from, so they are the source of truth;
- ``plans``: for background re-planning, one row per *installed* plan: the step after which
  its snapshot was taken and the step after which it replaced the acting policy. A replay
  re-plans at the same snapshots and installs at the same points, so it reproduces the same
  policies and actions bit for bit;
- ``memberships`` (schema 2): a session that joined a population, with the population prior
  it starts from, fitted at its creation and stored as fitted (the arrays of
  :func:`~apomdp.server.populations.prior_to_json`), so a restart rebuilds the same learner
  without re-fitting and whatever happened to the members since;
- ``prior_members`` (schema 2): the sessions that prior was fit from and how many of their
  steps (their first ``steps``), in fit order: what the fit used, for the record.

Schema versions: 1 had the first three tables; 2 adds the last two. A version-1 database is
upgraded in place when opened (the new tables are created empty: no stored session is in a
population), and stays readable; a newer version is refused.

Durability: the database runs in WAL mode. Each step is one ``INSERT`` in autocommit mode, i.e.
one committed transaction, before the service replies. With ``synchronous=NORMAL`` (the
default here) a committed transaction survives a crash or ``kill -9`` of the *process*; only an
operating-system crash or power loss can lose the last transactions. ``durable=True`` selects
``synchronous=FULL`` (an fsync per commit) for that case too, at a cost in latency. The WAL is
checkpointed into the database file by a thread of its own (:mod:`apomdp.server.checkpointer`),
so no step's commit waits for a checkpoint's copy and sync.
"""

from __future__ import annotations

import json
import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from apomdp.errors import ApomdpError
from apomdp.server.checkpointer import WalCheckpointer

#: Version of the schema below (``PRAGMA user_version``).
SCHEMA_VERSION = 2

#: The tables of a session database.
TABLES = ("sessions", "steps", "plans", "memberships", "prior_members")

#: The tables every schema version has (a database without one of them is damaged).
TABLES_BY_VERSION = {1: TABLES[:3], 2: TABLES}

#: File name of the default database inside the user data directory.
DEFAULT_DB_NAME = "sessions.sqlite3"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS sessions (
    id      TEXT PRIMARY KEY,
    config  TEXT NOT NULL,
    vals    TEXT NOT NULL,
    created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS steps (
    session TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    step    INTEGER NOT NULL,
    state   INTEGER NOT NULL,
    action  INTEGER NOT NULL,
    at      REAL NOT NULL,
    PRIMARY KEY (session, step)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS plans (
    session   TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    seq       INTEGER NOT NULL,
    snapshot  INTEGER NOT NULL,
    installed INTEGER NOT NULL,
    PRIMARY KEY (session, seq)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS memberships (
    session    TEXT PRIMARY KEY REFERENCES sessions(id) ON DELETE CASCADE,
    population TEXT NOT NULL,
    kind       TEXT NOT NULL,
    n_states   INTEGER NOT NULL,
    n_actions  INTEGER NOT NULL,
    seed       INTEGER,
    prior      TEXT
) WITHOUT ROWID;
CREATE INDEX IF NOT EXISTS memberships_population ON memberships (population);
CREATE TABLE IF NOT EXISTS prior_members (
    session TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    seq     INTEGER NOT NULL,
    member  TEXT NOT NULL,
    steps   INTEGER NOT NULL,
    PRIMARY KEY (session, seq)
) WITHOUT ROWID;
"""


class StoreError(ApomdpError):
    """The database could not be opened, read or written (the operation did not happen)."""


def default_db_path() -> Path:
    """``<user data dir>/apomdp/sessions.sqlite3`` (via :func:`platformdirs.user_data_dir`)."""
    import platformdirs

    return Path(platformdirs.user_data_dir("apomdp")) / DEFAULT_DB_NAME


@dataclass(frozen=True)
class StepRow:
    """One accepted step: observed flat ``state``, the ``action`` taken, wall time ``at``."""

    step: int
    state: int
    action: int
    at: float


@dataclass(frozen=True)
class PlanRow:
    """An installed background plan: snapshot taken after step ``snapshot``, installed after
    step ``installed`` (``snapshot <= installed``); ``seq`` orders the plans of a session."""

    seq: int
    snapshot: int
    installed: int


@dataclass(frozen=True)
class Membership:
    """A session's population and the prior it starts from.

    Attributes
    ----------
    population
        The population's name.
    kind
        The prior the session uses: ``none`` (it only joined), ``pooled`` or ``mixture``.
    n_states, n_actions
        The shape of the session's model (every session of a population has the same).
    seed
        Root seed of the prior fit's stream (``None``: nothing was fitted).
    prior
        The fitted prior as plain data (``None``: the flat prior, e.g. the population's first
        session, or kind ``none``).
    members
        ``(session id, steps)`` of the sessions the prior was fit from, in fit order: each
        one's first ``steps`` steps (the members may have gone on, or been deleted, since).
    """

    population: str
    kind: str
    n_states: int
    n_actions: int
    seed: int | None = None
    prior: dict[str, Any] | None = None
    members: tuple[tuple[str, int], ...] = ()


@dataclass(frozen=True)
class MemberSteps:
    """A population's session as the store holds it: its id and its steps' states and
    actions, in step order."""

    id: str
    states: tuple[int, ...]
    actions: tuple[int, ...]


@dataclass(frozen=True)
class StoredSession:
    """Everything stored about one session, steps and plans in order (and its population)."""

    id: str
    config: dict[str, Any]
    values: dict[str, Any]
    created: float
    steps: tuple[StepRow, ...]
    plans: tuple[PlanRow, ...]
    membership: Membership | None = None


class Store:
    """The session database (thread-safe; one connection guarded by a lock).

    Parameters
    ----------
    path
        Database file (created with its parent directory if missing), or ``":memory:"``.
    durable
        ``synchronous=FULL`` instead of ``NORMAL`` (survive OS crashes, not only process
        crashes).
    timeout
        Seconds to wait for a lock held by another process.
    background_checkpoints
        Checkpoint the WAL in a thread of its own (:mod:`apomdp.server.checkpointer`), so a
        step's commit does not wait 11-15 ms for one every ~800 steps. ``False``: SQLite's
        automatic checkpoints only (for comparison).

    Raises
    ------
    StoreError
        If the file cannot be opened or has a newer schema.
    """

    def __init__(
        self,
        path: str | Path,
        durable: bool = False,
        timeout: float = 5.0,
        background_checkpoints: bool = True,
    ) -> None:
        self.path = str(path)
        #: Whether a commit waits for the disk (``synchronous=FULL``).
        self.durable = bool(durable)
        self._lock = threading.Lock()
        self._closed = False
        try:
            if self.path != ":memory:":
                Path(self.path).parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(
                self.path, timeout=timeout, isolation_level=None, check_same_thread=False
            )
        except (OSError, sqlite3.Error) as e:
            raise StoreError(f"db: cannot open {self.path}: {e}") from None
        try:
            version = int(self._db.execute("PRAGMA user_version").fetchone()[0])
            if version > SCHEMA_VERSION:
                raise StoreError(
                    f"db: {self.path} has schema version {version}; this apomdp reads "
                    f"up to {SCHEMA_VERSION}"
                )
            tables = {
                str(r[0])
                for r in self._db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
            }
            if version >= 1 or tables & set(TABLES):  # an existing session database
                need = TABLES_BY_VERSION.get(version, TABLES_BY_VERSION[1])
                missing = [t for t in need if t not in tables]
                if missing:
                    raise StoreError(
                        f"db: {self.path} has no table {missing[0]!r} (damaged?); refusing to "
                        "start on it: restore it from a backup, or use a new --db"
                    )
            mode = str(self._db.execute("PRAGMA journal_mode=WAL").fetchone()[0])
            synchronous = "FULL" if durable else "NORMAL"
            self._db.execute(f"PRAGMA synchronous={synchronous}")
            self._db.execute("PRAGMA foreign_keys=ON")
            self._db.executescript(_SCHEMA)
            self._db.execute(f"PRAGMA user_version={SCHEMA_VERSION}")
        except sqlite3.Error as e:
            self._db.close()
            raise StoreError(f"db: {self.path} is not a usable session database: {e}") from None
        except StoreError:
            self._db.close()
            raise
        self._checkpointer: WalCheckpointer | None = None
        if background_checkpoints and mode == "wal":
            self._checkpointer = WalCheckpointer(self.path, synchronous)

    # ------------------------------------------------------------------ helpers
    @contextmanager
    def _guard(self, what: str) -> Iterator[sqlite3.Connection]:
        with self._lock:
            if self._closed:
                raise StoreError(f"db: cannot {what}: the store is closed")
            try:
                yield self._db
            except sqlite3.Error as e:
                if self._db.in_transaction:
                    self._db.rollback()
                raise StoreError(f"db: cannot {what}: {e}") from None

    def _insert(self, what: str, sql: str, params: tuple[Any, ...]) -> None:
        """One ``INSERT`` in autocommit, committed when this returns; counted for the
        background checkpoints (the frequent writes: steps and plans)."""
        with self._guard(what) as db:
            db.execute(sql, params)
            if self._checkpointer is not None:
                self._checkpointer.wrote()

    @property
    def journal_mode(self) -> str:
        """The active journal mode (``"wal"`` unless the file system does not support it)."""
        with self._guard("read the journal mode") as db:
            return str(db.execute("PRAGMA journal_mode").fetchone()[0])

    # ------------------------------------------------------------------ writes
    def create_session(
        self,
        session_id: str,
        config: dict[str, Any],
        values: dict[str, Any],
        created: float,
        membership: Membership | None = None,
    ) -> None:
        """Record a new session, with its population membership and the prior's members if
        any (one committed transaction: all of it or nothing)."""
        with self._guard("create the session") as db:
            db.execute("BEGIN IMMEDIATE")
            db.execute(
                "INSERT INTO sessions (id, config, vals, created) VALUES (?, ?, ?, ?)",
                (session_id, json.dumps(config), json.dumps(values), created),
            )
            if membership is not None:
                m = membership
                db.execute(
                    "INSERT INTO memberships (session, population, kind, n_states, n_actions, "
                    "seed, prior) VALUES (?, ?, ?, ?, ?, ?, ?)",
                    (
                        session_id, m.population, m.kind, m.n_states, m.n_actions, m.seed,
                        None if m.prior is None else json.dumps(m.prior, allow_nan=False),
                    ),
                )  # fmt: skip
                db.executemany(
                    "INSERT INTO prior_members (session, seq, member, steps) VALUES (?, ?, ?, ?)",
                    [(session_id, k, mid, n) for k, (mid, n) in enumerate(m.members)],
                )
            db.execute("COMMIT")

    def append_step(self, session_id: str, step: int, state: int, action: int, at: float) -> None:
        """Append one accepted step; committed when this returns."""
        self._insert(
            "record the step",
            "INSERT INTO steps (session, step, state, action, at) VALUES (?, ?, ?, ?, ?)",
            (session_id, step, state, action, at),
        )

    def log_plan(self, session_id: str, seq: int, snapshot: int, installed: int) -> None:
        """Record an installed background plan; committed when this returns."""
        self._insert(
            "record the plan",
            "INSERT INTO plans (session, seq, snapshot, installed) VALUES (?, ?, ?, ?)",
            (session_id, seq, snapshot, installed),
        )

    def delete_session(self, session_id: str) -> bool:
        """Delete a session with its steps and plans; whether it existed."""
        with self._guard("delete the session") as db:
            db.execute("BEGIN IMMEDIATE")
            db.execute("DELETE FROM steps WHERE session = ?", (session_id,))
            db.execute("DELETE FROM plans WHERE session = ?", (session_id,))
            db.execute("DELETE FROM prior_members WHERE session = ?", (session_id,))
            db.execute("DELETE FROM memberships WHERE session = ?", (session_id,))
            gone = db.execute("DELETE FROM sessions WHERE id = ?", (session_id,)).rowcount
            db.execute("COMMIT")
            return bool(gone)

    # ------------------------------------------------------------------- reads
    def session_ids(self) -> list[str]:
        """Ids of all stored sessions, oldest first."""
        with self._guard("list the sessions") as db:
            return [r[0] for r in db.execute("SELECT id FROM sessions ORDER BY created, id")]

    def load(self, session_id: str) -> StoredSession | None:
        """One session with its steps and plans, or ``None`` if it is not stored."""
        with self._guard("load the session") as db:
            row = db.execute(
                "SELECT id, config, vals, created FROM sessions WHERE id = ?", (session_id,)
            ).fetchone()
            if row is None:
                return None
            steps = tuple(
                StepRow(int(k), int(s), int(a), float(t))
                for k, s, a, t in db.execute(
                    "SELECT step, state, action, at FROM steps WHERE session = ? ORDER BY step",
                    (session_id,),
                )
            )
            plans = tuple(
                PlanRow(int(q), int(s), int(i))
                for q, s, i in db.execute(
                    "SELECT seq, snapshot, installed FROM plans WHERE session = ? ORDER BY seq",
                    (session_id,),
                )
            )
            member_row = db.execute(
                "SELECT population, kind, n_states, n_actions, seed, prior FROM memberships "
                "WHERE session = ?",
                (session_id,),
            ).fetchone()
            members = tuple(
                (str(mid), int(n))
                for mid, n in db.execute(
                    "SELECT member, steps FROM prior_members WHERE session = ? ORDER BY seq",
                    (session_id,),
                )
            )
        try:
            config, values = json.loads(row[1]), json.loads(row[2])
            membership = None
            if member_row is not None:
                pop, kind, n_s, n_a, seed, prior = member_row
                membership = Membership(
                    str(pop), str(kind), int(n_s), int(n_a),
                    None if seed is None else int(seed),
                    None if prior is None else json.loads(prior), members,
                )  # fmt: skip
        except json.JSONDecodeError as e:
            raise StoreError(f"db: session {session_id} has a corrupt record: {e}") from None
        return StoredSession(row[0], config, values, float(row[3]), steps, plans, membership)

    def population(self, name: str) -> list[tuple[str, int]]:
        """``(session id, steps)`` of every stored session in population ``name``, oldest
        first (empty for an unknown population)."""
        with self._guard("read the population") as db:
            return [
                (str(sid), int(n))
                for sid, n in db.execute(
                    "SELECT m.session, COALESCE((SELECT MAX(step) FROM steps "
                    "WHERE session = m.session), 0) FROM memberships m JOIN sessions s "
                    "ON s.id = m.session WHERE m.population = ? ORDER BY s.created, s.id",
                    (name,),
                )
            ]

    def population_shape(self, name: str) -> tuple[int, int] | None:
        """``(n_states, n_actions)`` of population ``name``'s sessions (``None``: it has
        none)."""
        with self._guard("read the population") as db:
            row = db.execute(
                "SELECT n_states, n_actions FROM memberships WHERE population = ? LIMIT 1",
                (name,),
            ).fetchone()
        return None if row is None else (int(row[0]), int(row[1]))

    def population_steps(self, name: str) -> list[MemberSteps]:
        """Every stored session of population ``name`` with its steps, oldest first, as one
        consistent read (no step is committed in between)."""
        with self._guard("read the population") as db:
            db.execute("BEGIN")
            try:
                ids = [
                    str(r[0])
                    for r in db.execute(
                        "SELECT m.session FROM memberships m JOIN sessions s ON s.id = m.session "
                        "WHERE m.population = ? ORDER BY s.created, s.id",
                        (name,),
                    )
                ]
                out = []
                for sid in ids:
                    rows = db.execute(
                        "SELECT state, action FROM steps WHERE session = ? ORDER BY step", (sid,)
                    ).fetchall()
                    out.append(
                        MemberSteps(
                            sid, tuple(int(r[0]) for r in rows), tuple(int(r[1]) for r in rows)
                        )
                    )
            finally:
                db.execute("COMMIT")
            return out

    def load_all(self) -> list[StoredSession]:
        """Every stored session, oldest first."""
        out = []
        for sid in self.session_ids():
            s = self.load(sid)
            if s is not None:
                out.append(s)
        return out

    def close(self) -> None:
        """Checkpoint the WAL and close the connection (idempotent; later calls fail with a
        :class:`StoreError`)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            if self._checkpointer is not None:
                self._checkpointer.stop()
            with suppress(sqlite3.Error):
                self._db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            self._db.close()

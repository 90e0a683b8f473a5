"""The store of robot sessions (SQLite here): a write-ahead log a restarted service replays.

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
  :func:`~apomdp.service.populations.prior_to_json`), so a restart rebuilds the same learner
  without re-fitting and whatever happened to the members since;
- ``prior_members`` (schema 2): the sessions that prior was fit from and how many of their
  steps (their first ``steps``), in fit order: what the fit used, for the record.

- schema 3: each step's figures as it answered them (:class:`StepDetail`: the reward and its
  parts, the entropy, the policy version, the decision's latency, the policy's own action when
  an operator overrode it, and the decision's explanation), so an export reads them without a
  replay; ``session_events``: what an operator did to a session (annotations, pauses, overrides,
  undone steps, exclusions, an early end); and the user studies (:mod:`apomdp.service.study_store`:
  ``studies``, ``study_participants``, ``study_sessions``, ``study_answers``).
- schema 4: each step's request key (the client's ``Idempotency-Key``) and whether its reply
  said the session was complete, so that a retried step is answered from its row
  (:mod:`apomdp.service.step_keys`).

Schema versions: 1 had the first three tables; 2 adds ``memberships`` and ``prior_members``; 3
adds the step figures and the events and study tables; 4 the step keys. An older database is
upgraded in place when opened (the new tables are created empty, the steps it holds have no
figures and no keys: a restore recomputes the figures), and stays readable; a newer version is
refused. The same schema serves PostgreSQL (:mod:`apomdp.service.store_postgres`).

Durability: the database runs in WAL mode. Each step is one ``INSERT`` in autocommit mode, i.e.
one committed transaction, before the service replies. With ``synchronous=NORMAL`` (the
default here) a committed transaction survives a crash or ``kill -9`` of the *process*; only an
operating-system crash or power loss can lose the last transactions. ``durable=True`` selects
``synchronous=FULL`` (an fsync per commit) for that case too, at a cost in latency. The WAL is
checkpointed into the database file by a thread of its own (:mod:`apomdp.service.checkpointer`),
so no step's commit waits for a checkpoint's copy and sync.
"""

from __future__ import annotations

import json
import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any, Protocol

from filelock import FileLock

from apomdp.formats.locks import LockHeld, hold
from apomdp.service.checkpointer import WalCheckpointer
from apomdp.service.errors import StoreError
from apomdp.service.store_rows import (
    EventRow,
    Membership,
    MemberSteps,
    NewSession,
    PlanRow,
    StepDetail,
    StepRow,
    StoredSession,
    StudyLink,
    step_row,
)
from apomdp.service.store_schema import (
    SCHEMA_VERSION,
    STEP_DETAIL_COLUMNS,
    STEP_INSERT,
    STEP_SELECT,
    STEP_SELECT_ONE,
    TABLES,
    check_schema,
    upgrade_schema,
)

__all__ = [
    "DEFAULT_DB_NAME",
    "SCHEMA_VERSION",
    "STEP_DETAIL_COLUMNS",
    "TABLES",
    "EventRow",
    "MemberSteps",
    "Membership",
    "NewSession",
    "PlanRow",
    "StepDetail",
    "StepRow",
    "Store",
    "StoreError",
    "StoredSession",
    "StudyLink",
    "default_db_path",
    "insert_session",
]

#: File name of the default database inside the user data directory.
DEFAULT_DB_NAME = "sessions.sqlite3"


def default_db_path() -> Path:
    """``<user data dir>/apomdp/sessions.sqlite3`` (via :func:`platformdirs.user_data_dir`)."""
    import platformdirs

    return Path(platformdirs.user_data_dir("apomdp")) / DEFAULT_DB_NAME


class Connection(Protocol):
    """What the store's SQL runs on: a ``sqlite3.Connection``, or a PostgreSQL connection
    that takes the same ``?``-style SQL (:mod:`apomdp.service.store_postgres`)."""

    def execute(self, sql: str, parameters: Any = ..., /) -> Any:
        """Run one statement; returns a cursor (iterable, ``fetchone``, ``rowcount``)."""
        ...

    def executemany(self, sql: str, parameters: Any, /) -> Any:
        """Run one statement for each parameter tuple."""
        ...

    @property
    def in_transaction(self) -> bool:
        """Whether a transaction is open."""
        ...

    def rollback(self) -> None:
        """Roll the open transaction back."""
        ...


#: A session's operator events, in order.
_EVENT_SELECT = (
    "SELECT seq, at, step, kind, detail FROM session_events WHERE session = ? ORDER BY seq"
)


def _event_rows(rows: Any) -> tuple[EventRow, ...]:
    """Events as :data:`_EVENT_SELECT` reads them (``json.JSONDecodeError`` for a bad one)."""
    return tuple(
        EventRow(int(q), float(t), int(k), str(kind), json.loads(d)) for q, t, k, kind, d in rows
    )


def _insert_event(db: Connection, session_id: str, event: EventRow) -> None:
    db.execute(
        "INSERT INTO session_events (session, seq, at, step, kind, detail) "
        "VALUES (?, ?, ?, ?, ?, ?)",
        (session_id, event.seq, event.at, event.step, event.kind,
         json.dumps(event.detail, allow_nan=False)),
    )  # fmt: skip


def insert_session(db: Connection, new: NewSession) -> None:
    """(inside a transaction) Insert a new session with its membership and study link."""
    db.execute(
        "INSERT INTO sessions (id, config, vals, created) VALUES (?, ?, ?, ?)",
        (new.id, json.dumps(new.config), json.dumps(new.values), new.created),
    )
    m = new.membership
    if m is not None:
        db.execute(
            "INSERT INTO memberships (session, population, kind, n_states, n_actions, seed, "
            "prior) VALUES (?, ?, ?, ?, ?, ?, ?)",
            (
                new.id, m.population, m.kind, m.n_states, m.n_actions, m.seed,
                None if m.prior is None else json.dumps(m.prior, allow_nan=False),
            ),
        )  # fmt: skip
        db.executemany(
            "INSERT INTO prior_members (session, seq, member, steps) VALUES (?, ?, ?, ?)",
            [(new.id, k, mid, n) for k, (mid, n) in enumerate(m.members)],
        )
    link = new.study
    if link is not None:
        db.execute(
            "INSERT INTO study_sessions (session, study, participant, condition, position) "
            "VALUES (?, ?, ?, ?, ?)",
            (new.id, link.study, link.participant, link.condition, link.position),
        )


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
        Checkpoint the WAL in a thread of its own (:mod:`apomdp.service.checkpointer`), so a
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
        self._stopped = False  # (see stop_writes)
        self._writer: FileLock | None = None  # (see claim)
        try:
            if self.path != ":memory:":
                Path(self.path).parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(
                self.path, timeout=timeout, isolation_level=None, check_same_thread=False
            )
        except (OSError, sqlite3.Error) as e:
            raise StoreError(f"db: cannot open {self.path}: {e}") from None
        try:
            check_schema(self._db, self.path)
            mode = str(self._db.execute("PRAGMA journal_mode=WAL").fetchone()[0])
            synchronous = "FULL" if durable else "NORMAL"
            self._db.execute(f"PRAGMA synchronous={synchronous}")
            self._db.execute("PRAGMA foreign_keys=ON")
            upgrade_schema(self._db)
        except sqlite3.Error as e:
            self._db.close()
            raise StoreError(f"db: {self.path} is not a usable session database: {e}") from None
        except StoreError:
            self._db.close()
            raise
        self._checkpointer: WalCheckpointer | None = None
        if background_checkpoints and mode == "wal":
            self._checkpointer = WalCheckpointer(self.path, synchronous)

    def claim(self) -> None:
        """Become the database's one writer until :meth:`close`: a lock on ``<db>.lock``.

        A second service on the same database (``apomdp serve``, ``interact`` or ``ros1``, in
        this process or another) would interleave its steps with this one's and replay
        neither's; it is refused. The lock is the operating system's (``flock``), so it dies
        with the process that held it: a crashed service leaves nothing to clean up. An
        in-memory database needs none. Idempotent.

        Raises
        ------
        StoreError
            If another store holds the lock, or the lock file cannot be opened.
        """
        if self.path == ":memory:" or self._writer is not None:
            return
        try:
            self._writer = hold(f"{self.path}.lock")
        except LockHeld as e:
            raise StoreError(
                f"db: {self.path} is in use by another apomdp service{e.suffix()}; stop it "
                "first, or give this one another --db"
            ) from None
        except OSError as e:
            raise StoreError(f"db: cannot lock {self.path}.lock: {e.strerror or e}") from None

    def serve(self) -> None:
        """Become a writer of the database as a session service: for an SQLite file, its one
        writer (:meth:`claim`); a PostgreSQL store makes this service one of its replicas."""
        self.claim()

    def own(self, db: Connection, session_ids: list[str]) -> None:
        """Make this service the writer of sessions just inserted in transaction ``db`` (one
        SQLite database has one writer: nothing to record)."""

    def _fence(self, db: Connection, session_id: str) -> None:
        """Refuse, inside transaction ``db``, a write of a session another writer owns (one
        SQLite database has one writer: never)."""

    @classmethod
    def existing(cls, path: str | Path) -> Store:
        """The session database at ``path``, which must exist (never created empty).

        Raises
        ------
        StoreError
            If ``path`` is missing, not a file, empty, or not a session database.
        """
        p = Path(path)
        if not p.exists():
            raise StoreError(f"db: no session database at {p}")
        if not p.is_file():
            raise StoreError(f"db: {p} is not a file")
        if p.stat().st_size == 0:  # it would become a new, empty database
            raise StoreError(f"db: {p} is empty, not a session database")
        return cls(p)

    # ------------------------------------------------------------------ helpers
    @contextmanager
    def _guard(self, what: str, write: bool = False) -> Iterator[Connection]:
        with self._lock:
            if self._closed:
                raise StoreError(f"db: cannot {what}: the store is closed")
            if write and self._stopped:
                raise StoreError(f"db: cannot {what}: the service is shutting down")
            try:
                yield self._db
            except sqlite3.Error as e:
                if self._db.in_transaction:
                    self._db.rollback()
                raise StoreError(f"db: cannot {what}: {e}") from None

    def _insert(self, what: str, sql: str, params: tuple[Any, ...], session_id: str) -> None:
        """One ``INSERT`` of a row of session ``session_id`` in autocommit, committed when
        this returns; counted for the background checkpoints (the frequent writes: steps and
        plans)."""
        with self._guard(what, write=True) as db:
            db.execute(sql, params)
            if self._checkpointer is not None:
                self._checkpointer.wrote()

    @contextmanager
    def transaction(self, what: str) -> Iterator[Connection]:
        """The connection inside one transaction, committed when the block ends (all of it or
        nothing: rolled back if it raises); ``what`` names the operation in errors."""
        with self._guard(what, write=True) as db:
            db.execute("BEGIN IMMEDIATE")
            try:
                yield db
            except BaseException:
                if db.in_transaction:
                    db.rollback()
                raise
            db.execute("COMMIT")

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
        with self.transaction("create the session") as db:
            insert_session(db, NewSession(session_id, config, values, created, membership))

    def append_step(
        self,
        session_id: str,
        step: int,
        state: int,
        action: int,
        at: float,
        detail: StepDetail | None = None,
        key: str | None = None,
        complete: bool = False,
    ) -> None:
        """Append one accepted step (with its figures, the client's request ``key`` and the
        reply's ``complete`` flag); committed when this returns.

        Raises
        ------
        StoreError
            If it cannot be committed, or ``key`` was used for another step of the session.
        """
        if detail is None:
            detail_columns: tuple[Any, ...] = (None,) * len(STEP_DETAIL_COLUMNS)
        else:
            detail_columns = detail.columns()
        self._insert("record the step", STEP_INSERT,
                     (session_id, step, state, action, at, *detail_columns, key,
                      int(complete)), session_id)  # fmt: skip

    def step_row(self, session_id: str, step: int) -> StepRow | None:
        """One stored step of a session (``None``: there is none)."""
        with self._guard("read the step") as db:
            row = db.execute(STEP_SELECT_ONE, (session_id, step)).fetchone()
        return None if row is None else step_row(row)

    def append_event(self, session_id: str, event: EventRow) -> None:
        """Record an operator's event on a session; committed when this returns."""
        with self.transaction("record the event") as db:
            self._fence(db, session_id)
            _insert_event(db, session_id, event)

    def undo_step(self, session_id: str, step: int, event: EventRow) -> None:
        """Delete a session's last step ``step`` with the plans installed after it, and record
        ``event`` (the undo), in one committed transaction."""
        with self.transaction("undo the step") as db:
            self._fence(db, session_id)
            last = db.execute(
                "SELECT MAX(step) FROM steps WHERE session = ?", (session_id,)
            ).fetchone()[0]
            if last != step:
                raise StoreError(f"db: session {session_id}'s last step is {last}, not {step}")
            db.execute("DELETE FROM steps WHERE session = ? AND step = ?", (session_id, step))
            db.execute("DELETE FROM plans WHERE session = ? AND installed >= ?", (session_id, step))
            db.execute("DELETE FROM last_plans WHERE session = ?", (session_id,))
            _insert_event(db, session_id, event)

    def log_plan(self, session_id: str, seq: int, snapshot: int, installed: int) -> None:
        """Record an installed background plan; committed when this returns."""
        self._insert(
            "record the plan",
            "INSERT INTO plans (session, seq, snapshot, installed) VALUES (?, ?, ?, ?)",
            (session_id, seq, snapshot, installed),
            session_id,
        )

    def save_last_plan(self, session_id: str, seq: int, plan: bytes) -> None:
        """Keep ``plan`` (:func:`~apomdp.agent.plan_codec.encode_plan`), the session's plan
        number ``seq`` (installed and logged), as its last; committed when this returns."""
        with self.transaction("record the last plan") as db:
            self._fence(db, session_id)
            db.execute("DELETE FROM last_plans WHERE session = ?", (session_id,))
            db.execute(
                "INSERT INTO last_plans (session, seq, plan) VALUES (?, ?, ?)",
                (session_id, seq, plan),
            )

    def delete_session(self, session_id: str) -> bool:
        """Delete a session with its steps and plans; whether it existed."""
        with self.transaction("delete the session") as db:
            self._fence(db, session_id)
            db.execute("DELETE FROM steps WHERE session = ?", (session_id,))
            db.execute("DELETE FROM plans WHERE session = ?", (session_id,))
            db.execute("DELETE FROM last_plans WHERE session = ?", (session_id,))
            db.execute("DELETE FROM prior_members WHERE session = ?", (session_id,))
            db.execute("DELETE FROM memberships WHERE session = ?", (session_id,))
            db.execute("DELETE FROM session_events WHERE session = ?", (session_id,))
            gone = db.execute("DELETE FROM sessions WHERE id = ?", (session_id,)).rowcount
        return bool(gone)

    # ------------------------------------------------------------------- reads
    def session_ids(self) -> list[str]:
        """Ids of all stored sessions, oldest first."""
        with self._guard("list the sessions") as db:
            return [r[0] for r in db.execute("SELECT id FROM sessions ORDER BY created, id")]

    def progress(
        self, session_id: str
    ) -> tuple[int, float | None, float | None, tuple[EventRow, ...]] | None:
        """How far a session is, without loading its steps: ``(steps, first step's wall time,
        last step's, operator events)``; ``None`` if it is not stored."""
        with self._guard("read the session's progress") as db:
            if db.execute("SELECT 1 FROM sessions WHERE id = ?", (session_id,)).fetchone() is None:
                return None
            n, first, last = db.execute(
                "SELECT COUNT(*), MIN(at), MAX(at) FROM steps WHERE session = ?", (session_id,)
            ).fetchone()
            event_rows = db.execute(_EVENT_SELECT, (session_id,)).fetchall()
        try:
            events = _event_rows(event_rows)
        except json.JSONDecodeError as e:
            raise StoreError(f"db: session {session_id} has a corrupt event: {e}") from None
        at = (None if first is None else float(first), None if last is None else float(last))
        return int(n), at[0], at[1], events

    def load(self, session_id: str) -> StoredSession | None:
        """One session with its steps and plans, or ``None`` if it is not stored."""
        with self._guard("load the session") as db:
            row = db.execute(
                "SELECT id, config, vals, created FROM sessions WHERE id = ?", (session_id,)
            ).fetchone()
            if row is None:
                return None
            steps = tuple(step_row(r) for r in db.execute(STEP_SELECT, (session_id,)))
            event_rows = db.execute(_EVENT_SELECT, (session_id,)).fetchall()
            link_row = db.execute(
                "SELECT study, participant, condition, position FROM study_sessions "
                "WHERE session = ?",
                (session_id,),
            ).fetchone()
            plans = tuple(
                PlanRow(int(q), int(s), int(i))
                for q, s, i in db.execute(
                    "SELECT seq, snapshot, installed FROM plans WHERE session = ? ORDER BY seq",
                    (session_id,),
                )
            )
            plan_row = db.execute(
                "SELECT seq, plan FROM last_plans WHERE session = ?", (session_id,)
            ).fetchone()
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
            events = _event_rows(event_rows)
        except json.JSONDecodeError as e:
            raise StoreError(f"db: session {session_id} has a corrupt record: {e}") from None
        link = None
        if link_row is not None:
            link = StudyLink(str(link_row[0]), str(link_row[1]), str(link_row[2]), int(link_row[3]))
        last = None if plan_row is None else (int(plan_row[0]), bytes(plan_row[1]))
        return StoredSession(
            row[0], config, values, float(row[3]), steps, plans, membership, events, link, last
        )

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

    def stop_writes(self) -> None:
        """Refuse every write from now on (reads still work), once a write in progress has
        committed: a server that is stopping answers the requests it cuts short with "shutting
        down", and none of them may be recorded after that answer."""
        with self._lock:
            self._stopped = True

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
            if self._writer is not None:
                self._writer.release()
                self._writer = None

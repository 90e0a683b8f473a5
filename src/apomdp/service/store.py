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

Schema versions: 1 had the first three tables; 2 adds ``memberships`` and ``prior_members``; 3
adds the step figures and the events and study tables. An older database is upgraded in place
when opened (the new tables are created empty, the steps it holds have no figures: a restore
recomputes them), and stays readable; a newer version is refused.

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
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from apomdp.errors import ApomdpError
from apomdp.service.checkpointer import WalCheckpointer

#: Version of the schema below (``PRAGMA user_version``).
SCHEMA_VERSION = 3

#: The tables of a session database.
TABLES = (
    "sessions", "steps", "plans", "memberships", "prior_members", "session_events", "studies",
    "study_participants", "study_sessions", "study_answers",
)  # fmt: skip

#: The tables every schema version has (a database without one of them is damaged).
TABLES_BY_VERSION = {1: TABLES[:3], 2: TABLES[:5], 3: TABLES}

#: The columns schema 3 adds to ``steps`` (with their SQL types), in order.
STEP_DETAIL_COLUMNS = (
    ("reward", "REAL"), ("impact", "REAL"), ("bonus", "REAL"), ("entropy", "REAL"),
    ("version", "INTEGER"), ("latency", "REAL"), ("suggested", "INTEGER"), ("override", "INTEGER"),
    ("explanation", "TEXT"),
)  # fmt: skip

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
CREATE TABLE IF NOT EXISTS session_events (
    session TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    seq     INTEGER NOT NULL,
    at      REAL NOT NULL,
    step    INTEGER NOT NULL,
    kind    TEXT NOT NULL,
    detail  TEXT NOT NULL,
    PRIMARY KEY (session, seq)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS studies (
    name    TEXT PRIMARY KEY,
    spec    TEXT NOT NULL,
    created REAL NOT NULL,
    closed  REAL
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS study_participants (
    study       TEXT NOT NULL REFERENCES studies(name),
    participant TEXT NOT NULL,
    seq         INTEGER NOT NULL,
    slot        INTEGER NOT NULL,
    enrolled    REAL NOT NULL,
    replaces    TEXT,
    PRIMARY KEY (study, participant)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS study_sessions (
    session     TEXT PRIMARY KEY REFERENCES sessions(id),
    study       TEXT NOT NULL,
    participant TEXT NOT NULL,
    condition   TEXT NOT NULL,
    position    INTEGER NOT NULL
) WITHOUT ROWID;
CREATE INDEX IF NOT EXISTS study_sessions_study ON study_sessions (study, participant, position);
CREATE TABLE IF NOT EXISTS study_answers (
    study         TEXT NOT NULL REFERENCES studies(name),
    questionnaire TEXT NOT NULL,
    participant   TEXT NOT NULL,
    position      INTEGER NOT NULL,
    answers       TEXT NOT NULL,
    at            REAL NOT NULL,
    PRIMARY KEY (study, questionnaire, participant, position)
) WITHOUT ROWID;
"""


_STEP_INSERT = (
    "INSERT INTO steps (session, step, state, action, at, "
    + ", ".join(c for c, _ in STEP_DETAIL_COLUMNS)
    + ") VALUES (?, ?, ?, ?, ?, "
    + ", ".join("?" for _ in STEP_DETAIL_COLUMNS)
    + ")"
)
_STEP_SELECT = (
    "SELECT step, state, action, at, "
    + ", ".join(c for c, _ in STEP_DETAIL_COLUMNS)
    + " FROM steps WHERE session = ? ORDER BY step"
)


class StoreError(ApomdpError):
    """The database could not be opened, read or written (the operation did not happen)."""


def default_db_path() -> Path:
    """``<user data dir>/apomdp/sessions.sqlite3`` (via :func:`platformdirs.user_data_dir`)."""
    import platformdirs

    return Path(platformdirs.user_data_dir("apomdp")) / DEFAULT_DB_NAME


class StepDetail(NamedTuple):
    """A step's figures as it answered them (schema 3; a named tuple: one is made every step).

    Attributes
    ----------
    reward
        The model reward ``R(s, a)`` of the action taken, at acting time.
    impact, bonus
        Its parts: the expected value impact ``sum_s' P(s'|s,a) V(s') - V(s)`` under the learned
        model, and what the reward adds to it (ISVR's entropy term, a count bonus, ...).
    entropy
        The mean transition entropy ``H(T)`` at acting time.
    version
        The version of the policy that chose the action.
    latency
        Seconds the decision took (learning, re-planning when due and choosing; not the
        commit).
    suggested
        The policy's own action (the action taken unless ``override``).
    override
        Whether an operator chose the action taken instead.
    top
        The best actions at the belief, ``(action, value)`` best first (the explanation).
    """

    reward: float
    impact: float
    bonus: float
    entropy: float
    version: int
    latency: float
    suggested: int
    override: bool = False
    top: tuple[tuple[int, float], ...] = ()

    def columns(self) -> tuple[Any, ...]:
        """The values of :data:`STEP_DETAIL_COLUMNS`, in order."""
        top = str([list(t) for t in self.top])  # ints and finite floats: valid JSON
        return (self.reward, self.impact, self.bonus, self.entropy, self.version, self.latency,
                self.suggested, int(self.override), top)  # fmt: skip


def _detail(row: tuple[Any, ...]) -> StepDetail | None:
    """A :class:`StepDetail` from its columns (``None``: a step stored before schema 3)."""
    if row[0] is None:
        return None
    top = tuple((int(a), float(v)) for a, v in json.loads(row[8] or "[]"))
    return StepDetail(
        float(row[0]), float(row[1]), float(row[2]), float(row[3]), int(row[4]), float(row[5]),
        int(row[6]), bool(row[7]), top,
    )  # fmt: skip


@dataclass(frozen=True)
class StepRow:
    """One accepted step: observed flat ``state``, the ``action`` taken, wall time ``at``, and
    (schema 3) the figures it answered with."""

    step: int
    state: int
    action: int
    at: float
    detail: StepDetail | None = None


@dataclass(frozen=True)
class EventRow:
    """Something an operator did to a session, in order (``seq``), at wall time ``at``, after
    step ``step``: its ``kind`` (see :mod:`apomdp.service.events`) and its details."""

    seq: int
    at: float
    step: int
    kind: str
    detail: dict[str, Any]


@dataclass(frozen=True)
class StudyLink:
    """A session's place in a user study: the participant's ``position``-th session (1-based),
    run under ``condition``."""

    study: str
    participant: str
    condition: str
    position: int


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
    events: tuple[EventRow, ...] = ()
    study: StudyLink | None = None


@dataclass(frozen=True)
class NewSession:
    """A session to record: its id, configuration, value functions, creation time, population
    membership and place in a study (see :meth:`Store.create_sessions`)."""

    id: str
    config: dict[str, Any]
    values: dict[str, Any]
    created: float
    membership: Membership | None = None
    study: StudyLink | None = None


def _insert_event(db: sqlite3.Connection, session_id: str, event: EventRow) -> None:
    db.execute(
        "INSERT INTO session_events (session, seq, at, step, kind, detail) "
        "VALUES (?, ?, ?, ?, ?, ?)",
        (session_id, event.seq, event.at, event.step, event.kind,
         json.dumps(event.detail, allow_nan=False)),
    )  # fmt: skip


def insert_session(db: sqlite3.Connection, new: NewSession) -> None:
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
            have = {str(r[1]) for r in self._db.execute("PRAGMA table_info(steps)")}
            for column, sql_type in STEP_DETAIL_COLUMNS:
                if column not in have:
                    self._db.execute(f"ALTER TABLE steps ADD COLUMN {column} {sql_type}")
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

    @contextmanager
    def transaction(self, what: str) -> Iterator[sqlite3.Connection]:
        """The connection inside one transaction, committed when the block ends (all of it or
        nothing: rolled back if it raises); ``what`` names the operation in errors."""
        with self._guard(what) as db:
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
    ) -> None:
        """Append one accepted step (with its figures); committed when this returns."""
        if detail is None:
            self._insert(
                "record the step",
                "INSERT INTO steps (session, step, state, action, at) VALUES (?, ?, ?, ?, ?)",
                (session_id, step, state, action, at),
            )
            return
        self._insert("record the step", _STEP_INSERT, (session_id, step, state, action, at,
                                                        *detail.columns()))  # fmt: skip

    def append_event(self, session_id: str, event: EventRow) -> None:
        """Record an operator's event on a session; committed when this returns."""
        with self._guard("record the event") as db:
            _insert_event(db, session_id, event)

    def undo_step(self, session_id: str, step: int, event: EventRow) -> None:
        """Delete a session's last step ``step`` with the plans installed after it, and record
        ``event`` (the undo), in one committed transaction."""
        with self.transaction("undo the step") as db:
            last = db.execute(
                "SELECT MAX(step) FROM steps WHERE session = ?", (session_id,)
            ).fetchone()[0]
            if last != step:
                raise StoreError(f"db: session {session_id}'s last step is {last}, not {step}")
            db.execute("DELETE FROM steps WHERE session = ? AND step = ?", (session_id, step))
            db.execute("DELETE FROM plans WHERE session = ? AND installed >= ?", (session_id, step))
            _insert_event(db, session_id, event)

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
            db.execute("DELETE FROM session_events WHERE session = ?", (session_id,))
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
                StepRow(int(r[0]), int(r[1]), int(r[2]), float(r[3]), _detail(r[4:]))
                for r in db.execute(_STEP_SELECT, (session_id,))
            )
            event_rows = db.execute(
                "SELECT seq, at, step, kind, detail FROM session_events WHERE session = ? "
                "ORDER BY seq",
                (session_id,),
            ).fetchall()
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
            events = tuple(
                EventRow(int(q), float(t), int(k), str(kind), json.loads(d))
                for q, t, k, kind, d in event_rows
            )
        except json.JSONDecodeError as e:
            raise StoreError(f"db: session {session_id} has a corrupt record: {e}") from None
        link = None
        if link_row is not None:
            link = StudyLink(str(link_row[0]), str(link_row[1]), str(link_row[2]), int(link_row[3]))
        return StoredSession(
            row[0], config, values, float(row[3]), steps, plans, membership, events, link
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

"""The schema of a session database: its tables, its version and the upgrade of older ones.

Schema versions: 1 had ``sessions``, ``steps`` and ``plans``; 2 adds ``memberships`` and
``prior_members``; 3 adds the step figures (:data:`STEP_DETAIL_COLUMNS`), ``session_events`` and
the study tables; 4 adds a step's request key and its reply's ``complete`` flag
(:data:`STEP_KEY_COLUMNS`: a retried step is answered from them, not learned again); 5 adds
``last_plans``, each session's last installed plan (a restore or a takeover installs it instead
of solving every plan again; a cache, not data: never copied, dropped by an undo) and, on
PostgreSQL, the sessions' leases of several replicas (:mod:`apomdp.service.leases`).
:func:`check_schema` refuses a newer version or a damaged database before anything is written;
:func:`upgrade_schema` then creates what is missing (the new tables empty, the new step columns
``NULL`` for the steps already held) and stamps the version.
"""

from __future__ import annotations

import sqlite3

from apomdp.service.errors import StoreError

#: Version of the schema below (``PRAGMA user_version``).
SCHEMA_VERSION = 5

#: The tables of a session database.
TABLES = (
    "sessions", "steps", "plans", "memberships", "prior_members", "session_events", "studies",
    "study_participants", "study_sessions", "study_answers",
)  # fmt: skip

#: The tables every schema version has (a database without one of them is damaged).
TABLES_BY_VERSION = {1: TABLES[:3], 2: TABLES[:5], 3: TABLES, 4: TABLES, 5: TABLES}

#: The columns schema 3 adds to ``steps`` (with their SQL types), in order.
STEP_DETAIL_COLUMNS = (
    ("reward", "REAL"), ("impact", "REAL"), ("bonus", "REAL"), ("entropy", "REAL"),
    ("version", "INTEGER"), ("latency", "REAL"), ("suggested", "INTEGER"), ("override", "INTEGER"),
    ("explanation", "TEXT"),
)  # fmt: skip
#: The columns schema 4 adds to ``steps``: the client's ``Idempotency-Key`` of the step
#: (``NULL``: none given) and whether its reply said the session was complete.
STEP_KEY_COLUMNS = (("request_key", "TEXT"), ("complete", "INTEGER"))
#: Every column a step has beyond ``session, step, state, action, at``, in order.
STEP_COLUMNS = STEP_DETAIL_COLUMNS + STEP_KEY_COLUMNS
#: One request key per session (created once its column exists).
STEP_KEY_INDEX = (
    "CREATE UNIQUE INDEX IF NOT EXISTS steps_request_key ON steps (session, request_key) "
    "WHERE request_key IS NOT NULL"
)

SCHEMA = """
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
CREATE TABLE IF NOT EXISTS last_plans (
    session TEXT PRIMARY KEY REFERENCES sessions(id) ON DELETE CASCADE,
    seq     INTEGER NOT NULL,
    plan    BLOB NOT NULL
) WITHOUT ROWID;
"""


#: Insert one step with its figures.
STEP_INSERT = (
    "INSERT INTO steps (session, step, state, action, at, "
    + ", ".join(c for c, _ in STEP_COLUMNS)
    + ") VALUES (?, ?, ?, ?, ?, "
    + ", ".join("?" for _ in STEP_COLUMNS)
    + ")"
)
_STEP_FIELDS = "SELECT step, state, action, at, " + ", ".join(c for c, _ in STEP_COLUMNS)
#: A session's steps with their figures and keys, in order.
STEP_SELECT = _STEP_FIELDS + " FROM steps WHERE session = ? ORDER BY step"
#: One step of a session, as :data:`STEP_SELECT` reads it.
STEP_SELECT_ONE = _STEP_FIELDS + " FROM steps WHERE session = ? AND step = ?"


def check_schema(db: sqlite3.Connection, path: str) -> None:
    """Refuse a database of a newer schema, or an existing one that lacks a table of its version.

    Raises
    ------
    StoreError
        Naming ``path`` and what is wrong.
    """
    version = int(db.execute("PRAGMA user_version").fetchone()[0])
    if version > SCHEMA_VERSION:
        raise StoreError(
            f"db: {path} has schema version {version}; this apomdp reads up to {SCHEMA_VERSION}"
        )
    tables = {str(r[0]) for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    if version >= 1 or tables & set(TABLES):  # an existing session database
        need = TABLES_BY_VERSION.get(version, TABLES_BY_VERSION[1])
        missing = [t for t in need if t not in tables]
        if missing:
            raise StoreError(
                f"db: {path} has no table {missing[0]!r} (damaged?); refusing to "
                "start on it: restore it from a backup, or use a new --db"
            )


def upgrade_schema(db: sqlite3.Connection) -> None:
    """Create the missing tables and step columns, and stamp :data:`SCHEMA_VERSION`."""
    db.executescript(SCHEMA)
    have = {str(r[1]) for r in db.execute("PRAGMA table_info(steps)")}
    for column, sql_type in STEP_COLUMNS:
        if column not in have:
            db.execute(f"ALTER TABLE steps ADD COLUMN {column} {sql_type}")
    db.execute(STEP_KEY_INDEX)
    db.execute(f"PRAGMA user_version={SCHEMA_VERSION}")

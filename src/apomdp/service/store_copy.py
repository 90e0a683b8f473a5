"""Copying a session store into another (SQLite to PostgreSQL and back), verified.

:func:`copy_store` copies every table's rows, in one transaction of the destination, which
must hold no session and no study. Before that transaction commits, each table's row count and
a digest of its rows (SHA-256 over the rows in key order, the values in a canonical form) are
compared on both sides; afterwards :func:`model_digests` replays every session of each store
(as a restarting service would) and the learned models and policies are compared, session by
session. A mismatch is an error naming the table or the session.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from apomdp.service.errors import StoreError
from apomdp.service.store import Connection, Store

#: The tables in the order they are filled (a row's foreign keys point to earlier tables), with
#: the columns that order their rows.
COPY_ORDER: tuple[tuple[str, str], ...] = (
    ("sessions", "id"),
    ("steps", "session, step"),
    ("plans", "session, seq"),
    ("memberships", "session"),
    ("prior_members", "session, seq"),
    ("session_events", "session, seq"),
    ("studies", "name"),
    ("study_participants", "study, participant"),
    ("study_sessions", "session"),
    ("study_answers", "study, questionnaire, participant, position"),
)
#: Rows read and written at a time.
BATCH = 5000


@dataclass(frozen=True)
class TableCopy:
    """One table as copied: its row count and the digest of its rows (equal on both sides)."""

    table: str
    rows: int
    digest: str


@dataclass
class CopyReport:
    """What :func:`copy_store` copied and checked."""

    tables: list[TableCopy] = field(default_factory=list)
    sessions: int = 0
    models_checked: int = 0

    def to_json(self) -> dict[str, Any]:
        """The report as JSON-ready data."""
        return {
            "tables": {t.table: {"rows": t.rows, "digest": t.digest} for t in self.tables},
            "sessions": self.sessions,
            "models_checked": self.models_checked,
        }


def _canonical(value: Any) -> Any:
    """A column value in the form both databases give back alike (a float as its repr)."""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, float):
        return repr(value)
    return value


def _columns(db: Connection, table: str) -> list[str]:
    cur = db.execute(f"SELECT * FROM {table} WHERE 1 = 0")
    return [str(d[0]) for d in cur.description]


def _rows(
    db: Connection, table: str, columns: Sequence[str], order: str
) -> Iterable[tuple[Any, ...]]:
    yield from db.execute(f"SELECT {', '.join(columns)} FROM {table} ORDER BY {order}")


def _digest(rows: Iterable[Sequence[Any]]) -> tuple[int, str]:
    h = hashlib.sha256()
    n = 0
    for row in rows:
        h.update(json.dumps([_canonical(v) for v in row], separators=(",", ":")).encode())
        h.update(b"\n")
        n += 1
    return n, h.hexdigest()


def copy_store(
    src: Store, dst: Store, progress: Callable[[str, int], None] | None = None
) -> CopyReport:
    """Copy every row of ``src`` into the empty ``dst``, checked table by table before the
    copy commits (see the module docstring).

    Parameters
    ----------
    src, dst
        The stores (both claimed by the caller: no service may write them meanwhile).
    progress
        Called with a table's name and the rows copied of it so far.

    Raises
    ------
    StoreError
        If ``dst`` is not empty, a table's rows cannot be read or written, or a count or digest
        differs (nothing is committed then).
    """
    held = len(dst.session_ids())
    with dst._guard("read the studies") as db:
        studies = int(db.execute("SELECT COUNT(*) FROM studies").fetchone()[0])
    if held or studies:
        raise StoreError(
            f"db: {dst.path} holds {held} sessions and {studies} studies; copy into an empty store"
        )
    report = CopyReport(sessions=len(src.session_ids()))
    with src._guard("read the store") as ins, dst.transaction("copy the store") as out:
        for table, order in COPY_ORDER:
            columns = _columns(ins, table)
            insert = (f"INSERT INTO {table} ({', '.join(columns)}) VALUES "
                      f"({', '.join('?' for _ in columns)})")  # fmt: skip
            batch: list[tuple[Any, ...]] = []
            done = 0
            for row in _rows(ins, table, columns, order):
                batch.append(tuple(row))
                if len(batch) >= BATCH:
                    out.executemany(insert, batch)
                    done += len(batch)
                    batch = []
                    if progress is not None:
                        progress(table, done)
            if batch:
                out.executemany(insert, batch)
                done += len(batch)
            if progress is not None:
                progress(table, done)
            n_in, d_in = _digest(_rows(ins, table, columns, order))
            n_out, d_out = _digest(_rows(out, table, columns, order))
            if (n_in, d_in) != (n_out, d_out):
                raise StoreError(
                    f"db: table {table} differs after the copy ({n_in} rows, {n_out} copied); "
                    "nothing was committed"
                )
            report.tables.append(TableCopy(table, n_in, d_in))
    return report


def model_digests(store: Store, sessions: Callable[[Store], Any]) -> dict[str, str]:
    """Each session's learned model and policy as one digest, by replaying it (``sessions``
    builds the service that restores them: it is closed here, the store with it)."""
    service = sessions(store)
    try:
        service.restore()
        if service.restore_errors:
            sid, why = next(iter(service.restore_errors.items()))
            raise StoreError(f"db: session {sid} of {store.path} does not restore: {why}")
        out = {}
        for sid in service.store.session_ids():
            status = service.get(sid)
            cells = service.model(sid).cells
            text = json.dumps([status.policy_digest, status.steps, cells], default=repr)
            out[sid] = hashlib.sha256(text.encode()).hexdigest()
        return out
    finally:
        service.close()

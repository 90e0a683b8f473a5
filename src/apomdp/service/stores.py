"""Opening a session store by what names it: an SQLite file or a PostgreSQL URL.

``apomdp serve``, ``interact`` and ``ros1`` take ``--db PATH`` (SQLite, as always) or
``--store TARGET``, where ``TARGET`` is a PostgreSQL URL (``postgresql://user@host/db``, see
:mod:`apomdp.service.store_postgres`) or an SQLite path; ``$APOMDP_STORE`` gives the target
when neither is given (a URL with a password then stays out of ``ps``).
"""

from __future__ import annotations

import os
from pathlib import Path

from apomdp.errors import ValidationError
from apomdp.service.leases import LEASE_SECONDS
from apomdp.service.store import Store, default_db_path
from apomdp.service.store_postgres import PostgresStore, is_postgres_url

#: The environment variable naming the store when no option does.
STORE_ENV = "APOMDP_STORE"


def store_target(db: str | None, store: str | None) -> str:
    """The store to open: ``--db``, ``--store``, ``$APOMDP_STORE`` or the default SQLite file.

    Raises
    ------
    ValidationError
        Naming ``--store``, if both options are given or a URL is given to ``--db``.
    """
    if db is not None and store is not None:
        raise ValidationError("--store", "give --db PATH or --store TARGET, not both")
    if db is not None and is_postgres_url(db):
        raise ValidationError("--db", "is an SQLite file; give a PostgreSQL URL to --store")
    target = db if db is not None else store if store is not None else os.environ.get(STORE_ENV)
    return target if target else str(default_db_path())


def open_store(
    target: str | Path, durable: bool = False, lease_seconds: float | None = None
) -> Store:
    """The store ``target`` names: a :class:`PostgresStore` for a PostgreSQL URL (``durable``
    does not apply: the server's ``synchronous_commit`` decides), else the SQLite file.

    Parameters
    ----------
    lease_seconds
        PostgreSQL: the length of a replica's lease on a session (default
        :data:`~apomdp.service.leases.LEASE_SECONDS`).

    Raises
    ------
    StoreError
        If it cannot be opened (one line, never a password).
    ValidationError
        Naming ``--lease-seconds``, given for an SQLite file (its one writer holds no leases).
    """
    text = str(target)
    if is_postgres_url(text):
        return PostgresStore(text, lease_seconds=LEASE_SECONDS if lease_seconds is None
                             else lease_seconds)  # fmt: skip
    if lease_seconds is not None:
        raise ValidationError(
            "--lease-seconds", "applies to a PostgreSQL store (an SQLite file has one writer)"
        )
    return Store(Path(text), durable=durable)

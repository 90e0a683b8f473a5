"""Which store the options name (``--db``, ``--store``, ``$APOMDP_STORE``)."""

from __future__ import annotations

import pytest

from apomdp.errors import ValidationError
from apomdp.service.store import Store, default_db_path
from apomdp.service.stores import STORE_ENV, open_store, store_target


def test_the_store_named_by_the_options_or_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv(STORE_ENV, raising=False)
    assert store_target(None, None) == str(default_db_path())
    assert store_target("a.db", None) == "a.db"
    assert store_target(None, "postgresql://u@h/d") == "postgresql://u@h/d"
    monkeypatch.setenv(STORE_ENV, "postgresql://env@h/d")
    assert store_target(None, None) == "postgresql://env@h/d"
    assert store_target("b.db", None) == "b.db"  # an option wins over the environment
    with pytest.raises(ValidationError, match=r"^--store: give --db PATH or --store TARGET, not"):
        store_target("a.db", "b.db")
    with pytest.raises(ValidationError, match=r"^--db: is an SQLite file; give a PostgreSQL URL"):
        store_target("postgresql://u@h/d", None)
    store = open_store(tmp_path / "x.db")
    assert type(store) is Store and store.journal_mode == "wal"
    store.close()

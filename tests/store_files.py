"""Files the store tests share: a small study, and a session database taken back to schema 3."""

from __future__ import annotations

import sqlite3
from pathlib import Path


def ward_study(steps: int = 2) -> str:
    """A between-subjects study of ``real`` with one ISVR condition, sessions of ``steps``
    steps and the Godspeed questionnaire once per participant."""
    return f"""
name = "ward"
scenario = "real"
seed = 9
[design]
kind = "between"
participants = 2
[session]
steps = {steps}
[conditions.isvr]
reward = "isvr"
[questionnaires.godspeed]
instrument = "godspeed"
per = "participant"
"""


def downgrade_to_schema_3(db: Path) -> None:
    """Take a closed session database back to schema 3: no request keys, no key index."""
    raw = sqlite3.connect(db)
    raw.execute("DROP INDEX steps_request_key")
    raw.execute("ALTER TABLE steps DROP COLUMN request_key")
    raw.execute("ALTER TABLE steps DROP COLUMN complete")
    raw.execute("PRAGMA user_version=3")
    raw.commit()
    raw.close()

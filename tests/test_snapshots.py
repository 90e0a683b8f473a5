"""What the project promises not to change by accident: every ``--help`` text and the service's
OpenAPI schema, byte for byte against the snapshots in ``tests/snapshots/``.

A deliberate change regenerates them: ``APOMDP_UPDATE_SNAPSHOTS=1 python -m pytest
tests/test_snapshots.py`` (then review the diff).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import pytest

from apomdp.cli.main import build_parser, summary_parser
from apomdp.cli.verbs import VERBS

SNAPSHOTS = Path(__file__).with_name("snapshots")
UPDATE = os.environ.get("APOMDP_UPDATE_SNAPSHOTS") == "1"


def _check(name: str, text: str) -> None:
    path = SNAPSHOTS / name
    if UPDATE:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    assert path.is_file(), f"no snapshot {path} (APOMDP_UPDATE_SNAPSHOTS=1 writes it)"
    assert text == path.read_text(encoding="utf-8"), f"{name} differs from its snapshot"


def _sub(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def help_texts() -> dict[str, str]:
    """``apomdp --help`` and the help of every verb and sub-command, at 100 columns."""
    out = {"apomdp": summary_parser().format_help()}
    for verb in VERBS:
        p = _sub(build_parser(verb))[verb]
        out[f"apomdp {verb}"] = p.format_help()
        for sub, q in _sub(p).items():
            out[f"apomdp {verb} {sub}"] = q.format_help()
    return out


def test_every_help_text_is_its_snapshot(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "100")
    texts = help_texts()
    assert len(texts) > len(VERBS)
    for command, text in texts.items():
        _check(f"help/{command.replace(' ', '_')}.txt", text)


def _versions() -> str:
    """The libraries that render the schema (another version may render it differently)."""
    from importlib.metadata import version

    return f"fastapi {version('fastapi')}, pydantic {version('pydantic')}\n"


def test_the_openapi_schema_is_its_snapshot(tmp_path: Path) -> None:
    from apomdp.http.app import create_app
    from apomdp.service.sessions import SessionService
    from apomdp.service.store import Store

    versions = SNAPSHOTS / "openapi-versions.txt"
    if UPDATE:
        versions.write_text(_versions())
    if versions.read_text() != _versions():
        pytest.skip(f"the snapshot was rendered by {versions.read_text().strip()}, not this")
    service = SessionService(Store(tmp_path / "s.db"))
    try:
        for token in (None, "t0ken"):
            schema = create_app(service, token=token).openapi()
            text = json.dumps(schema, indent=1, sort_keys=True, ensure_ascii=False) + "\n"
            _check(f"openapi{'-token' if token else ''}.json", text)
    finally:
        service.close()

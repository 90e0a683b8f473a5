"""Text that would poison a store is refused where it comes in; a store that already holds
such a row still starts and lists, naming it (issue 33, item 2)."""

from __future__ import annotations

import json
import sqlite3

import httpx
import pytest
from fastapi.testclient import TestClient
from hypothesis import given, settings
from hypothesis import strategies as st

from apomdp.errors import ValidationError
from apomdp.http.app import create_app
from apomdp.scenarios.files import scenario_from_mapping
from apomdp.text import MAX_NAME, check_text, shown

SCENARIO = {
    "name": "companion",
    "description": "a robot that keeps its distance",
    "actions": ["closer", "away"],
    "variables": {"distance": ["near", "ok", "far"]},
    "values": [{"expression": 'distance == "ok"'}],
}

#: Where a scenario mapping holds a string the store keeps, and how to put ``bad`` there.
PLACES = {
    "name": lambda s, bad: {**s, "name": bad},
    "description": lambda s, bad: {**s, "description": bad},
    "action": lambda s, bad: {**s, "actions": ["closer", bad]},
    "variable": lambda s, bad: {**s, "variables": {bad: 3}, "values": "1"},
    "label": lambda s, bad: {**s, "variables": {"distance": ["near", bad, "far"]}},
}

BAD = {
    "lone surrogate": "x\ud800",
    "escape sequence": "x\x1b]0;pwned\x07",
    "DEL": "x\x7fy",
    "C1": "x\x9by",
    "trailing newline": "name\n",
    "bidi override": "x\u202ey",
    "a megabyte": "n" * (1 << 20),
}


@pytest.mark.parametrize("place", sorted(PLACES))
@pytest.mark.parametrize("kind", sorted(BAD))
def test_every_stored_scenario_string_is_checked(place, kind):
    data = PLACES[place](SCENARIO, BAD[kind])
    if place == "description" and kind == "trailing newline":
        assert scenario_from_mapping(data).description == "name\n"  # free text: lines allowed
        return
    with pytest.raises(ValidationError) as e:
        scenario_from_mapping(data, source="scenario")
    assert e.value.field.startswith("scenario") and "\n" not in str(e.value)
    assert len(str(e.value)) < 300


def test_the_http_create_refuses_poisoned_names_and_stores_nothing(service):
    http = TestClient(create_app(service), base_url="http://localhost")
    for place, put in PLACES.items():
        for kind, bad in BAD.items():
            if place == "description" and kind == "trailing newline":
                continue
            bad = bad[:100_000]  # (a megabyte is over the body limit: a 413)
            body = json.dumps({"scenario": put(SCENARIO, bad)})  # a lone surrogate as \\ud800
            r = http.post(
                "/v1/sessions", content=body, headers={"Content-Type": "application/json"}
            )
            assert r.status_code == 422, (place, kind)
            assert r.json()["detail"].startswith("scenario"), (place, kind)
    assert http.get("/v1/sessions").json() == {"sessions": []}
    assert service.store.session_ids() == []
    assert http.get("/ui").status_code == 200


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=80))
def test_check_text_accepts_exactly_what_can_be_stored_and_shown(text):
    try:
        out = check_text(text, "name", MAX_NAME)
    except ValidationError as e:
        assert e.field == "name"
        assert (
            len(text) > MAX_NAME
            or any("\ud800" <= c <= "\udfff" for c in text)
            or any(ord(c) < 0x20 or 0x7F <= ord(c) <= 0x9F for c in text)
            or any(
                c in "\u2028\u2029\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069"
                for c in text
            )
        )
        return
    assert out == text
    out.encode("utf-8")  # writable, and printable as it is
    assert shown(out) == out
    json.loads(json.dumps(out, ensure_ascii=False))


def _poison(db, sid: str, name: str) -> None:
    """Rewrite a stored session's scenario name as an old version could have stored it."""
    with sqlite3.connect(db) as con:
        (config,) = con.execute("SELECT config FROM sessions WHERE id = ?", (sid,)).fetchone()
        data = json.loads(config)
        data["scenario"]["name"] = name
        con.execute(
            "UPDATE sessions SET config = ? WHERE id = ?", (json.dumps(data), sid)
        )  # json.dumps escapes a lone surrogate as \\ud800: SQLite takes it


def test_a_store_holding_a_poisoned_row_starts_lists_and_names_it(tmp_path, make, launch):
    db = tmp_path / "s.db"
    svc = make("s.db")
    good = svc.create({"scenario": SCENARIO}, session_id="good")
    svc.step(good, ["ok"])
    for sid in ("surrogate", "huge"):
        svc.create({"scenario": SCENARIO}, session_id=sid)
    svc.close()
    _poison(db, "surrogate", "x\ud800")
    _poison(db, "huge", "n" * (1 << 20))
    server = launch(db)
    with httpx.Client(base_url=server.url, timeout=10) as http:
        listed = http.get("/v1/sessions")
        assert listed.status_code == 200
        assert [s["id"] for s in listed.json()["sessions"]] == ["good"]
        assert http.get("/ui").status_code == 200
        assert http.get("/v1/sessions/good").json()["steps"] == 1
    warnings = [w for w in server.stderr if w.startswith("apomdp serve: warning: session ")]
    assert len(warnings) == 2
    assert any("session surrogate not restored" in w and "lone surrogate" in w for w in warnings)
    assert any("session huge not restored" in w and "at most 64 characters" in w for w in warnings)
    assert all(len(w) < 400 for w in warnings)

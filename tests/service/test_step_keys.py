"""Exactly-once steps (issue 30, item 3): a step repeating a request key is answered with the
first reply and learned once, also after a restart; the key is stored with the step."""

from __future__ import annotations

import sqlite3

import pytest
from fastapi.testclient import TestClient

from apomdp.client import Client
from apomdp.client.api import ConnectionFailed
from apomdp.errors import ValidationError
from apomdp.http.app import create_app
from apomdp.service.sessions import SessionService
from apomdp.service.step_keys import RequestKeys, check_request_key
from apomdp.service.store import SCHEMA_VERSION, Store
from tests.store_files import downgrade_to_schema_3, ward_study

STUDY = ward_study(2)


def test_a_repeated_key_is_answered_with_the_first_reply_and_learned_once(service):
    sid = service.create({"scenario": "real", "replan": "sync", "seed": 1})
    first = service.step(sid, [1, 1, 1], key="k1")
    second = service.step(sid, [2, 1, 1], key="k2")
    cells = service.model(sid).cells
    again = service.step(sid, [2, 1, 1], key="k2")  # the retry of a step with no answer
    assert again == second
    assert service.step(sid, [1, 1, 1], key="k1") == first  # an older one too
    assert service.get(sid).steps == 2 and service.model(sid).cells == cells
    stored = service.store.load(sid)
    assert stored is not None and [(r.step, r.key) for r in stored.steps] == [(1, "k1"), (2, "k2")]
    # a new key is a new step
    assert service.step(sid, [2, 1, 1], key="k3").step == 3


def test_the_same_key_with_another_observation_is_refused_and_learns_nothing(service):
    sid = service.create({"scenario": "real", "replan": "sync", "seed": 1})
    service.step(sid, [1, 1, 1], key="k1")
    cells = service.model(sid).cells
    with pytest.raises(ValidationError) as e:
        service.step(sid, [3, 1, 1], key="k1")
    assert str(e.value) == "Idempotency-Key: 'k1' was used for step 1 with another observation"
    assert service.get(sid).steps == 1 and service.model(sid).cells == cells


@pytest.mark.parametrize("bad", ["", "a b", "é", "x" * 256, "tab\there", 7])
def test_a_malformed_key_is_refused_in_one_line(service, bad):
    sid = service.create({"scenario": "real"})
    with pytest.raises(ValidationError, match=r"^Idempotency-Key: must be 1 to 255 visible ASCII "):
        service.step(sid, [1, 1, 1], key=bad)
    assert service.get(sid).steps == 0
    assert check_request_key("x" * 255) == "x" * 255


def test_the_retry_of_a_completing_step_is_answered_not_refused(service):
    service.studies.create(STUDY)
    (s,) = service.studies.enrol("ward", "P01").sessions
    service.step(s.id, [1, 1, 1], key="a")
    done = service.step(s.id, [2, 1, 1], key="b")
    assert done.complete
    assert service.step(s.id, [2, 1, 1], key="b") == done  # not "complete after 2 steps"
    stored = service.store.load(s.id)
    assert stored is not None and [r.complete for r in stored.steps] == [False, True]


def test_keys_survive_a_restart(tmp_path):
    db = tmp_path / "s.db"
    live = SessionService(Store(db))
    sid = live.create({"scenario": "real", "replan": "sync", "seed": 4})
    replies = [live.step(sid, obs, key=f"k{i}") for i, obs in enumerate([[1, 1, 1], [2, 2, 1]])]
    live.close()
    again = SessionService(Store(db))
    try:
        assert again.restore() == 1
        assert again.step(sid, [2, 2, 1], key="k1") == replies[1]
        assert again.get(sid).steps == 2
    finally:
        again.close()


def test_a_schema_3_database_gains_the_key_columns(tmp_path):
    db = tmp_path / "s.db"
    svc = SessionService(Store(db))
    sid = svc.create({"scenario": "real", "replan": "sync", "seed": 4})
    svc.step(sid, [1, 1, 1])
    svc.close()
    downgrade_to_schema_3(db)
    again = SessionService(Store(db))
    try:
        assert again.restore() == 1
        r = again.step(sid, [2, 1, 1], key="new")
        assert again.step(sid, [2, 1, 1], key="new") == r and again.get(sid).steps == 2
    finally:
        again.close()
    raw = sqlite3.connect(db)
    assert raw.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 5
    raw.close()


def test_a_session_remembers_its_last_window_of_keys():
    keys = RequestKeys(window=3)
    for step in range(1, 6):
        keys.remember(f"k{step}", step)
    assert len(keys) == 3
    assert [keys.step_of(f"k{s}") for s in range(1, 6)] == [None, None, 3, 4, 5]


@pytest.mark.parametrize("fast_step", [True, False])
def test_http_repeats_the_first_reply_byte_for_byte(service, fast_step):
    http = TestClient(create_app(service, fast_step=fast_step), base_url="http://localhost")
    sid = http.post("/v1/sessions", json={"scenario": "real", "replan": "sync"}).json()["id"]
    body = {"observation": [1, 2, 3]}
    first = http.post(f"/v1/sessions/{sid}/step", json=body, headers={"Idempotency-Key": "r1"})
    again = http.post(f"/v1/sessions/{sid}/step", json=body, headers={"Idempotency-Key": "r1"})
    assert first.status_code == again.status_code == 200 and first.content == again.content
    assert http.get(f"/v1/sessions/{sid}").json()["steps"] == 1
    other = http.post(f"/v1/sessions/{sid}/step", json={"observation": [2, 2, 3]},
                      headers={"Idempotency-Key": "r1"})  # fmt: skip
    assert other.status_code == 422
    assert other.json()["detail"].startswith("Idempotency-Key: 'r1' was used for step 1")
    bad = http.post(f"/v1/sessions/{sid}/step", json=body, headers={"Idempotency-Key": "a b"})
    assert bad.status_code == 422 and bad.json()["detail"].startswith("Idempotency-Key: must be")


def test_the_client_retries_a_step_on_the_next_url_with_its_key(tmp_path, launch):
    server = launch(tmp_path / "s.db")
    dead = "http://127.0.0.1:9"  # the discard port: nothing listens there
    with Client(server.url) as one:
        sid = one.create_session("real")
    with Client([dead, server.url], retries=2, backoff=0.01) as client:
        with pytest.raises(ConnectionFailed):  # a create is not retried (it is not keyed)
            client.create_session("real")
        first = client.step(sid, [1, 1, 1], key="c1")
        assert client.retried == 1 and client.url == server.url
        assert client.step(sid, [1, 1, 1], key="c1") == first
        assert client.get(sid)["steps"] == 1
        client.step(sid, [2, 1, 1])  # a key of its own: a new step
        assert client.get(sid)["steps"] == 2


def test_an_undone_step_takes_its_key_with_it(service):
    sid = service.create({"scenario": "real", "replan": "sync", "seed": 1})
    service.step(sid, [1, 1, 1], key="k1")
    service.step(sid, [2, 1, 1], key="k2")
    service.session(sid).undo()  # the operator takes step 2 back
    again = service.step(sid, [3, 1, 1], key="k2")  # so the key is free: a new step 2
    assert again.step == 2 and service.get(sid).steps == 2
    stored = service.store.load(sid)
    assert stored is not None and [(r.state, r.key) for r in stored.steps][-1][1] == "k2"

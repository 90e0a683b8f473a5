"""Studies in the service: create, enrol by the design, gate the sessions, close, restore."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from apomdp.http.app import create_app
from apomdp.service.errors import Conflict, NotFound
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store
from apomdp.studies.spec import parse_study

BETWEEN = """
name = "ward"
scenario = "real"
seed = 9
[design]
kind = "between"
participants = 4
[session]
steps = 3
[conditions.isvr]
reward = "isvr"
[conditions.svr]
reward = "svr"
"""
WITHIN = BETWEEN.replace('name = "ward"', 'name = "cross"').replace(
    'kind = "between"', 'kind = "within"'
)


def _steps(service: SessionService, sid: str, states: list[list[int]]) -> list[str]:
    return [service.step(sid, s).action_name for s in states]


def test_enrolment_assigns_conditions_by_the_design_and_names_the_sessions(service):
    service.studies.create(BETWEEN)
    spec = parse_study(BETWEEN)
    for k in range(4):
        p = service.studies.enrol("ward", f"P{k + 1:02d}")
        assert p.conditions == spec.assignment(k) and p.slot == k and p.seq == k
        (s,) = p.sessions
        assert s.id == f"ward.P{k + 1:02d}.1" and s.state == "pending" and s.position == 1
        status = service.get(s.id)
        assert status.config["reward"] == p.conditions[0] and status.config["replan"] == "sync"
        assert status.config["seed"] == 9 and status.config["spawn_key"] == [k, 1]
        link = status.operator.study
        assert link is not None and (link.study, link.participant) == ("ward", f"P{k + 1:02d}")
    view = service.studies.get("ward")
    assert sorted(p.conditions[0] for p in view.participants) == ["isvr", "isvr", "svr", "svr"]
    assert view.next_participant == "P01"
    assert view.counts == {"waiting": 4, "running": 0, "done": 0, "replaced": 0}
    assert view.next_assignment == spec.assignment(4)


def test_a_participant_enrolled_twice_or_a_closed_study_is_refused(service):
    service.studies.create(BETWEEN)
    service.studies.enrol("ward", "P01")
    with pytest.raises(Conflict, match=r"^participant: P01 is enrolled in ward already$"):
        service.studies.enrol("ward", "P01")
    with pytest.raises(Conflict, match=r"^name: a study 'ward' exists already$"):
        service.studies.create(BETWEEN)
    service.step("ward.P01.1", [1, 1, 1])
    service.studies.close("ward")
    with pytest.raises(Conflict, match=r"^study: ward is closed: no more participants$"):
        service.studies.enrol("ward", "P02")
    with pytest.raises(Conflict, match=r"^study: ward is closed: its sessions take no more steps$"):
        service.step("ward.P01.1", [1, 1, 1])
    assert service.get("ward.P01.1").steps == 1  # nothing recorded
    with pytest.raises(NotFound, match=r"^study: no study 'ward9'$"):
        service.studies.enrol("ward9", "P01")


def test_a_session_is_complete_at_its_length_and_then_refuses_steps(service):
    service.studies.create(BETWEEN)
    service.studies.enrol("ward", "P01")
    replies = [service.step("ward.P01.1", s) for s in ([1, 1, 1], [2, 1, 1], [3, 1, 1])]
    assert [r.complete for r in replies] == [False, False, True]
    with pytest.raises(Conflict, match=r"is complete after 3 steps: its length \(3 steps\)"):
        service.step("ward.P01.1", [3, 1, 1])
    p = service.studies.participant("ward", "P01")
    assert p.state == "done" and p.next_session is None and p.sessions[0].state == "complete"


def test_within_subjects_a_session_waits_for_the_earlier_ones(service):
    service.studies.create(WITHIN)
    p = service.studies.enrol("cross", "P01")
    first, second = (s.id for s in p.sessions)
    assert sorted(p.conditions) == ["isvr", "svr"] and second == "cross.P01.2"
    with pytest.raises(Conflict, match=r"cross\.P01\.2 waits for cross\.P01\.1"):
        service.step(second, [1, 1, 1])
    _steps(service, first, [[1, 1, 1], [2, 1, 1]])
    assert service.studies.participant("cross", "P01").state == "running"
    service.session(first).exclude("robot fell over")  # excluded: the next may start
    service.step(second, [1, 1, 1])
    assert service.studies.participant("cross", "P01").next_session == second


def test_a_replacement_takes_the_replaced_participants_slot(service):
    service.studies.create(BETWEEN)
    first = service.studies.enrol("ward", "P01")
    service.studies.enrol("ward", "P02")
    again = service.studies.enrol("ward", "P01b", replaces="P01")
    assert again.slot == first.slot == 0 and again.conditions == first.conditions
    assert again.seq == 2 and again.replaces == "P01"
    with pytest.raises(Conflict, match=r"^replaces: P01 is replaced by P01b already$"):
        service.studies.enrol("ward", "P01c", replaces="P01")
    nxt = service.studies.enrol("ward", "P03")
    assert nxt.slot == 2  # the slots of participants who replace nobody: 0, 1, then 2
    # the replaced participant is withdrawn: not next, and its session takes no step
    replaced = service.studies.participant("ward", "P01")
    assert replaced.state == "replaced" and replaced.next_session is None
    with pytest.raises(Conflict, match=r"^participant: P01 is replaced in ward"):
        service.step("ward.P01.1", [1, 1, 1])
    view = service.studies.get("ward")
    assert view.counts["replaced"] == 1 and view.next_participant == "P02"


def test_study_sessions_cannot_be_deleted(service):
    service.studies.create(BETWEEN)
    service.studies.enrol("ward", "P01")
    with pytest.raises(Conflict, match=r"belongs to study ward and is kept"):
        service.delete("ward.P01.1")


def test_studies_and_their_sessions_come_back_after_a_restart(tmp_path: Path):
    db = tmp_path / "s.db"
    svc = SessionService(Store(db))
    svc.studies.create(WITHIN)
    p = svc.studies.enrol("cross", "P01")
    first = p.sessions[0].id
    before = _steps(svc, first, [[1, 1, 1], [2, 2, 1], [1, 3, 2]])
    svc.studies.enrol("cross", "P02")
    svc.close()
    again = SessionService(Store(db))
    try:
        assert again.restore() == 4
        view = again.studies.get("cross")
        assert [x.participant for x in view.participants] == ["P01", "P02"]
        assert view.participants[0].sessions[0].state == "complete"
        assert view.participants[0].conditions == p.conditions
        # the gate works again: P01's second session may run now, P02's second may not
        again.step(p.sessions[1].id, [1, 1, 1])
        with pytest.raises(Conflict, match=r"waits for cross\.P02\.1"):
            again.step("cross.P02.2", [1, 1, 1])
        replayed = [r.action for r in again.store.load(first).steps]  # type: ignore[union-attr]
        names = again.get(first).actions
        assert [names[a] for a in replayed] == before
    finally:
        again.close()


def test_the_http_routes_create_enrol_follow_and_close(service):
    http = TestClient(create_app(service), base_url="http://localhost")
    r = http.post("/v1/studies", json={"source": BETWEEN})
    assert r.status_code == 201 and r.json()["planned"] == 4 and r.json()["enrolled"] == 0
    r = http.post("/v1/studies/ward/participants", json={"participant": "P01"})
    assert r.status_code == 201
    body = r.json()
    assert body["sessions"][0]["id"] == "ward.P01.1" and body["next_session"] == "ward.P01.1"
    again = http.post("/v1/studies/ward/participants", json={"participant": "P01"})
    assert again.status_code == 409 and again.json() == {
        "detail": "participant: P01 is enrolled in ward already"
    }
    bad = http.post("/v1/studies/ward/participants", json={"participant": "P 01"})
    assert bad.status_code == 422 and bad.json()["detail"].startswith("participant: a participant")
    step = http.post("/v1/sessions/ward.P01.1/step", json={"observation": [1, 2, 3]})
    assert step.status_code == 200 and step.json()["complete"] is False
    study = http.get("/v1/studies/ward").json()
    assert study["running"] == 1 and study["participants"][0]["state"] == "running"
    assert http.get("/v1/studies").json()["studies"][0]["enrolled"] == 1
    assert http.post("/v1/studies/ward/close").json()["closed"] is not None
    refused = http.post("/v1/sessions/ward.P01.1/step", json={"observation": [1, 2, 3]})
    assert refused.status_code == 409 and "closed" in refused.json()["detail"]
    assert http.post("/v1/studies/ward/close").status_code == 409
    assert http.get("/v1/studies/nope").status_code == 404
    bad_file = http.post("/v1/studies", json={"source": BETWEEN.replace("between", "both")})
    assert bad_file.status_code == 422
    assert bad_file.json()["detail"] == "design.kind: must be 'between' or 'within', got 'both'"


def test_any_session_can_be_created_under_a_name_of_the_callers_choosing(service):
    http = TestClient(create_app(service), base_url="http://localhost")
    r = http.post("/v1/sessions", json={"scenario": "real", "id": "alice"})
    assert r.status_code == 201 and r.json() == {"id": "alice"}
    taken = http.post("/v1/sessions", json={"scenario": "real", "id": "alice"})
    assert taken.status_code == 409
    assert taken.json() == {"detail": "session: 'alice' exists already"}
    bad = http.post("/v1/sessions", json={"scenario": "real", "id": "a b"})
    assert bad.status_code == 422 and bad.json()["detail"].startswith("session: must be 1 to 64")

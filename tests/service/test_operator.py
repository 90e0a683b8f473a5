"""The operator's actions on a live session, and each decision's explanation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from apomdp.http.app import create_app
from apomdp.service.errors import Conflict
from apomdp.service.events import OperatorState
from apomdp.service.sessions import SessionService
from apomdp.service.store import EventRow, Store

REAL = {"scenario": "real", "reward": "isvr", "replan": "sync"}
STATES = [[1, 2, 2], [2, 2, 2], [2, 3, 1], [3, 3, 1], [1, 1, 3], [2, 1, 3], [3, 2, 2]]


def _flat(levels: list[int]) -> int:
    a, b, c = levels  # real: satisfaction, volume, distance, 3 levels each, first slowest
    return (a - 1) * 9 + (b - 1) * 3 + (c - 1)


def _fingerprint(service: SessionService, sid: str) -> tuple[object, ...]:
    s = service.get(sid)
    m = service.model(sid)
    return (m.cells, s.policy_digest, s.steps, s.samples, s.last_action, s.cumulative_reward,
            s.mean_entropy)  # fmt: skip


def test_undo_rolls_the_model_back_to_a_session_that_never_saw_the_step(service):
    a = service.create(REAL, session_id="with-typo")
    b = service.create(REAL, session_id="without")
    for s in STATES[:4]:
        service.step(a, s)
        service.step(b, s)
    service.step(a, [1, 3, 3])  # mistyped
    assert _fingerprint(service, a) != _fingerprint(service, b)
    event = service.session(a).undo()
    assert event.kind == "undo" and event.detail["step"] == 5
    assert event.detail["observation"] == [1, 3, 3]
    assert _fingerprint(service, a) == _fingerprint(service, b)
    ra, rb = service.step(a, STATES[4]), service.step(b, STATES[4])
    assert ra == rb  # same action, reward, entropy, policy version, explanation
    assert _fingerprint(service, a) == _fingerprint(service, b)
    with pytest.raises(Conflict, match="has no step to undo"):
        service.session(service.create(REAL)).undo()


def test_undo_is_exact_after_a_restart_too(tmp_path: Path):
    db = tmp_path / "s.db"
    svc = SessionService(Store(db))
    sid = svc.create(REAL, session_id="alice")
    for s in [*STATES[:3], [3, 3, 3]]:
        svc.step(sid, s)
    svc.session(sid).undo()
    svc.step(sid, STATES[3])
    before = _fingerprint(svc, sid)
    svc.close()
    again = SessionService(Store(db))
    try:
        again.restore()
        assert _fingerprint(again, sid) == before
        assert again.get(sid).replay_mismatches == 0
        kinds = [e.kind for e in again.session(sid).events()]
        assert kinds == ["undo"]
    finally:
        again.close()


def test_an_override_is_what_the_next_step_answers_and_is_learned_as_such(service):
    sid, twin = service.create(REAL), service.create(REAL)
    service.step(sid, STATES[0])
    service.step(twin, STATES[0])
    policy = service.step(twin, STATES[0])  # what the policy answers at step 2
    names = service.get(sid).actions
    other = next(n for n in names if n != policy.action_name)
    service.session(sid).set_override(other)
    assert service.get(sid).operator.pending_override == names.index(other)
    r = service.step(sid, STATES[0])
    assert r.action_name == other and r.explanation is not None
    assert r.explanation.override and r.explanation.suggested == policy.action
    assert r.explanation.top == policy.explanation.top  # the policy's view is unchanged
    assert service.get(sid).operator.pending_override is None  # used once
    service.step(sid, STATES[1])
    cells = {(a, s, s2): n for a, s, s2, n in service.model(sid).cells}
    assert cells[(names.index(other), _flat(STATES[0]), _flat(STATES[1]))] == 1
    assert (policy.action, _flat(STATES[0]), _flat(STATES[1])) not in cells
    history = service.history(sid)
    assert [x.override for x in history.records] == [False, True, False]
    detail = service.store.load(sid).steps[1].detail  # type: ignore[union-attr]
    assert detail is not None and detail.override and detail.suggested == policy.action


def test_an_override_can_be_cancelled_and_survives_a_restart(tmp_path: Path):
    db = tmp_path / "s.db"
    svc = SessionService(Store(db))
    sid = svc.create(REAL, session_id="bob")
    svc.step(sid, STATES[0])
    svc.session(sid).set_override("volume_up")
    svc.session(sid).cancel_override()
    with pytest.raises(Conflict, match="has no pending override"):
        svc.session(sid).cancel_override()
    svc.session(sid).set_override(4)  # by index: volume_down
    svc.close()
    again = SessionService(Store(db))
    try:
        again.restore()
        assert again.get(sid).operator.pending_override == 4
        r = again.step(sid, STATES[1])
        assert r.action_name == "volume_down" and r.explanation and r.explanation.override
        assert again.get(sid).replay_mismatches == 0
    finally:
        again.close()


def test_pause_refuses_steps_until_resume_and_is_not_active_time(service):
    sid = service.create(REAL)
    s = service.session(sid)
    service.step(sid, STATES[0])
    s.pause()
    with pytest.raises(Conflict, match=r"is paused by the operator; retry after resume"):
        service.step(sid, STATES[1])
    with pytest.raises(Conflict, match="is paused already"):
        s.pause()
    s.resume()
    with pytest.raises(Conflict, match="is not paused"):
        s.resume()
    service.step(sid, STATES[1])
    assert service.get(sid).steps == 2


def test_paused_time_is_subtracted_from_active_time():
    state = OperatorState.replay(
        [
            EventRow(1, 110.0, 1, "pause", {}),
            EventRow(2, 130.0, 1, "resume", {}),
            EventRow(3, 150.0, 2, "pause", {}),
        ]
    )
    assert state.paused_seconds(100.0, 160.0) == 20.0 + 10.0
    assert state.active_seconds(100.0, 160.0) == 60.0 - 30.0
    assert state.active_seconds(None, 160.0) == 0.0
    assert state.paused


def test_exclude_include_finish_and_annotations_are_recorded(service):
    sid = service.create(REAL)
    s = service.session(sid)
    service.step(sid, STATES[0])
    s.annotate("participant laughed")
    s.exclude("did not understand the task")
    assert service.get(sid).operator.excluded == "did not understand the task"
    s.include()
    assert service.get(sid).operator.excluded is None
    s.finish("participant left")
    assert service.get(sid).operator.complete
    with pytest.raises(Conflict, match="is complete after 1 steps: participant left"):
        service.step(sid, STATES[1])
    kinds = [(e.kind, e.step) for e in s.events()]
    assert kinds == [("annotation", 1), ("exclude", 1), ("include", 1), ("finish", 1)]


def test_operator_routes_validate_and_answer_the_state(service):
    http = TestClient(create_app(service), base_url="http://localhost")
    sid = service.create(REAL)
    http.post(f"/v1/sessions/{sid}/step", json={"observation": STATES[0]})
    r = http.post(f"/v1/sessions/{sid}/annotations", json={"text": "robot fell silent"})
    assert r.status_code == 200 and r.json()["event"]["kind"] == "annotation"
    assert r.json()["event"]["detail"] == {"text": "robot fell silent"}
    bad = http.post(f"/v1/sessions/{sid}/annotations", json={"text": "x\u0007y"})
    assert bad.status_code == 422
    assert bad.json() == {"detail": "text: must not hold control characters; character 2 is U+0007"}
    long = http.post(f"/v1/sessions/{sid}/annotations", json={"text": "x" * 2001})
    assert long.json() == {"detail": "text: must be at most 2,000 characters, got 2,001"}
    unknown = http.post(f"/v1/sessions/{sid}/override", json={"action": "dance"})
    assert unknown.status_code == 422 and unknown.json()["detail"].startswith(
        "action: unknown action 'dance'"
    )
    r = http.post(f"/v1/sessions/{sid}/pause")
    assert r.status_code == 200 and r.json()["operator"]["paused"] is True
    assert http.post(f"/v1/sessions/{sid}/step", json={"observation": STATES[1]}).status_code == 409
    assert http.post(f"/v1/sessions/{sid}/pause").status_code == 409
    http.post(f"/v1/sessions/{sid}/resume")
    r = http.post(f"/v1/sessions/{sid}/override", json={"action": "volume_up"})
    assert r.json()["operator"]["pending_override_name"] == "volume_up"
    step = http.post(f"/v1/sessions/{sid}/step", json={"observation": STATES[1]}).json()
    assert step["action_name"] == "volume_up" and step["explanation"]["override"] is True
    r = http.post(f"/v1/sessions/{sid}/undo")
    assert r.json()["event"]["detail"]["step"] == 2
    events = http.get(f"/v1/sessions/{sid}/events").json()
    kinds = [e["kind"] for e in events["events"]]
    assert kinds == ["annotation", "pause", "resume", "override", "undo"]
    # the override is pending again: the undone step had used it
    assert events["operator"]["pending_override_name"] == "volume_up"
    assert http.post("/v1/sessions/nope/pause").status_code == 404


def _entropy_bits(p: np.ndarray) -> float:
    p = p[p > 0]
    return float(-(p * np.log2(p)).sum())


def test_the_explanation_equals_an_independent_computation(service):
    """Q(b, a) by value iteration on the learned model, the impact and ISVR's entropy bonus of
    the row, all from the counts the service reports."""
    sid = service.create(REAL)
    replies = [service.step(sid, s) for s in STATES]
    last = replies[-1]
    m = service.model(sid)
    n_s, n_a, c = m.n_states, m.n_actions, m.prior
    counts = np.zeros((n_a, n_s, n_s))
    for a, s, s2, n in m.cells:
        counts[a, s, s2] = n
    # the explanation is of the last step: its model has every sample but none after it
    p = (counts + c) / (counts + c).sum(axis=2, keepdims=True)
    v = np.array([10.0 * (1 + i // 9) for i in range(n_s)])  # V = 10 * satisfaction
    impact = np.einsum("ast,t->sa", p, v) - v[:, None]
    bonus = np.array([[_entropy_bits(p[a, s]) for a in range(n_a)] for s in range(n_s)])
    r = impact + bonus  # ISVR, 1 reward unit per bit
    q = np.zeros((n_s, n_a))
    for _ in range(3000):
        q = r + 0.95 * np.einsum("ast,t->sa", p, q.max(axis=1))
    s = _flat(STATES[-1])
    b = np.full(n_s, 1e-3)
    b[s] = 1000.0
    b /= b.sum()
    qb = b @ q
    why = last.explanation
    assert why is not None and not why.override
    # ties (to rounding) go to the lower action, as the policy breaks them
    best = sorted(range(n_a), key=lambda a: (-round(float(qb[a]), 6), a))[:3]
    assert [a for a, _ in why.top] == best
    assert np.allclose([x for _, x in why.top], qb[best], rtol=0, atol=1e-6)
    assert why.suggested == last.action == best[0]
    assert why.value_impact == pytest.approx(impact[s, last.action], abs=1e-9)
    assert why.info_bonus == pytest.approx(bonus[s, last.action], abs=1e-9)
    assert last.reward == pytest.approx(r[s, last.action], abs=1e-9)


def test_undo_while_background_replans_run_keeps_the_log_and_the_model_in_step(tmp_path: Path):
    """Re-plans on a thread while steps are undone: a re-plan started before an undo is
    dropped, and the live model is the one the log rebuilds."""
    db = tmp_path / "s.db"
    svc = SessionService(Store(db), planner_threads=1)
    sid = svc.create({"scenario": "full", "reward": "isvr", "replan": "background", "seed": 2})
    rng = np.random.default_rng(0)
    for k in range(30):
        svc.step(sid, [int(x) for x in rng.integers(1, 4, size=5)])
        if k % 7 == 6:
            svc.session(sid).undo()
    assert svc.wait_idle(30)
    live = (svc.get(sid).steps, svc.model(sid).cells)
    assert live[0] == 30 - 4
    svc.close()
    again = SessionService(Store(db))
    try:
        again.restore()
        assert (again.get(sid).steps, again.model(sid).cells) == live
        assert [e.kind for e in again.session(sid).events()] == ["undo"] * 4
    finally:
        again.close()

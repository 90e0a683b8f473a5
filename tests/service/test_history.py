"""A session's in-memory step history: filled by steps and by the replay after a restart."""

from __future__ import annotations

import dataclasses

import pytest

from apomdp.errors import ValidationError
from apomdp.problem.spaces import StateSpace
from apomdp.service.errors import NotFound
from apomdp.service.history import StepHistory
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store


def test_steps_are_kept_in_order_and_read_after_a_step():
    h = StepHistory(limit=10)
    assert (h.first, h.last, len(h), h.last_entropy) == (1, 0, 0, None)
    for k in range(1, 6):
        h.append(100.0 + k, 10 * k, k % 3, 0.5 * k, 2.0 - 0.1 * k, k)
    assert (h.first, h.last, len(h)) == (1, 5, 5)
    assert h.last_entropy == pytest.approx(1.5)
    part = h.since(2, 100)
    assert part.first == 3 and len(part) == 3
    assert list(part.state) == [30, 40, 50] and list(part.action) == [0, 1, 2]
    assert list(part.at) == [103.0, 104.0, 105.0] and list(part.version) == [3, 4, 5]
    assert list(part.reward) == [1.5, 2.0, 2.5]
    assert list(h.since(0, 2).state) == [10, 20]  # at most `limit`, the oldest first
    assert len(h.since(5, 100)) == 0 and len(h.since(10**30, 100)) == 0
    assert len(h.since(0, 0)) == 0


def test_a_slice_is_a_copy():
    h = StepHistory(limit=10)
    h.append(1.0, 7, 1, 0.0, 1.0, 1)
    part = h.since(0, 10)
    h.append(2.0, 8, 1, 0.0, 1.0, 1)
    assert list(part.state) == [7]


def test_the_oldest_steps_are_dropped_beyond_the_limit():
    h = StepHistory(limit=4)
    for k in range(1, 8):  # 7 < 2 * 4: nothing dropped yet
        h.append(float(k), k, 0, 0.0, 0.0, 1)
    assert (h.first, h.last) == (1, 7)
    h.append(8.0, 8, 0, 0.0, 0.0, 1)  # 8 held: down to the last 4
    assert (h.first, h.last, len(h)) == (5, 8, 4)
    part = h.since(0, 100)  # asked from before the oldest held: from the oldest held
    assert part.first == 5 and list(part.state) == [5, 6, 7, 8]
    assert list(h.since(6, 100).state) == [7, 8]
    with pytest.raises(ValueError, match="limit must be >= 1"):
        StepHistory(limit=0)


def test_every_step_is_recorded_as_it_answered(service):
    sid = service.create({"scenario": "real", "replan": "sync", "seed": 4})
    empty = service.history(sid)
    assert (empty.steps, empty.first, empty.records, empty.top3_share) == (0, 1, (), None)
    assert empty.mean_entropy == service.get(sid).mean_entropy
    observations = [(1, 2, 2), (2, 2, 2), (3, 1, 1), (3, 3, 3)]
    replies = [service.step(sid, o) for o in observations]
    h = service.history(sid)
    assert [r.observation for r in h.records] == observations
    assert [(r.step, r.action, r.action_name) for r in h.records] == [
        (x.step, x.action, x.action_name) for x in replies
    ]
    assert [(r.reward, r.mean_entropy, r.policy_version) for r in h.records] == [
        (x.reward, x.mean_entropy, x.policy_version) for x in replies
    ]
    # the real scenario's value is 10 * satisfaction (one function, weight 1)
    assert [r.value for r in h.records] == [10.0, 20.0, 30.0, 30.0]
    status = service.get(sid)
    assert (h.steps, h.policy_version, h.mean_entropy, h.top3_share) == (
        4, status.policy_version, status.mean_entropy, status.top3_share
    )  # fmt: skip
    assert h.scenario == "real" and h.reward == "isvr"
    assert h.actions == status.actions
    assert [(v.name, v.levels, v.labels) for v in h.variables] == [
        ("satisfaction", 3, None), ("volume", 3, None), ("distance", 3, None)
    ]  # fmt: skip
    stored = service.store.load(sid).steps
    assert [r.at for r in h.records] == [row.at for row in stored]
    assert [r.step for r in service.history(sid, since=2).records] == [3, 4]
    assert [r.step for r in service.history(sid, since=1, limit=2).records] == [2, 3]


def test_a_refused_step_is_not_recorded(service):
    sid = service.create({"scenario": "real", "replan": "sync"})
    service.step(sid, [1, 1, 1])
    with pytest.raises(ValidationError, match=r"observation\.distance"):
        service.step(sid, [1, 1, 9])
    assert [r.observation for r in service.history(sid).records] == [(1, 1, 1)]


def test_weighted_values_are_the_true_value(service):
    values = {"functions": [[float(s) for s in range(27)], [1.0] * 27], "weights": [2.0, 0.5]}
    sid = service.create({"scenario": "real", "replan": "sync", "values": values})
    service.step(sid, [1, 1, 1])  # flat state 0
    service.step(sid, [2, 1, 3])  # flat state 11
    assert [r.value for r in service.history(sid).records] == [0.5, 2.0 * 11 + 0.5]


@pytest.mark.parametrize("replan", ["sync", "background"])
def test_a_restored_session_has_the_same_history(tmp_path, replan):
    first = SessionService(Store(tmp_path / "s.db"))
    sid = first.create({"scenario": "real", "replan": replan, "seed": 2})
    for k in range(30):
        first.step(sid, [1 + k % 3, 1 + (k // 3) % 3, 1 + (k // 9) % 3])
    first.wait_idle(30)
    before = first.history(sid)
    first.close()
    again = SessionService(Store(tmp_path / "s.db"))
    try:
        assert again.restore() == 1
        after = again.history(sid)
        assert after.steps == 30 and len(after.records) == 30
        assert after.records == before.records  # actions, rewards, entropies, versions, times
        assert after.mean_entropy == before.mean_entropy
        assert after.top3_share == before.top3_share
    finally:
        again.close()


def test_labels_are_reported_with_the_variables(service):
    sid = service.create({"scenario": "real", "replan": "sync"})
    session = service.session(sid)
    space = session.scenario.space
    labelled = StateSpace(space.variables, space.levels, (None, None, ("near", "ok", "far")))
    session.scenario = dataclasses.replace(session.scenario, space=labelled)
    service.step(sid, {"satisfaction": 1, "volume": 2, "distance": "far"})
    h = service.history(sid)
    assert [v.labels for v in h.variables] == [None, None, ("near", "ok", "far")]
    assert h.records[0].observation == (1, 2, 3)


def test_a_deleted_session_has_no_history(service):
    sid = service.create({"scenario": "real", "replan": "sync"})
    service.delete(sid)
    with pytest.raises(NotFound, match="no session"):
        service.history(sid)

"""Recordings of stored sessions: the replayed log, read back with the MCAP libraries."""

import sqlite3

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from apomdp.errors import ValidationError
from apomdp.recordings.mcap import (
    DECISION_MSG,
    DECISION_TOPIC,
    DECISION_TYPE,
    MODEL_MSG,
    MODEL_TOPIC,
    MODEL_TYPE,
    write_recording,
)
from apomdp.recordings.sessions import session_recording
from apomdp.scenarios import reduced
from apomdp.service.errors import NotFound
from apomdp.service.store import StoreError

LEVELS = (3, 3)  # the reduced scenario: satisfaction, volume


def read_back(path):
    """Per topic, ``(log_time, decoded message)`` in file order; schemas; metadata."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        out = {DECISION_TOPIC: [], MODEL_TOPIC: []}
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            assert message.publish_time == message.log_time
            out[channel.topic].append((message.log_time, decoded))
        summary = reader.get_summary()
        schemas = {s.name: (s.encoding, s.data.decode()) for s in summary.schemas.values()}
        encodings = {c.topic: c.message_encoding for c in summary.channels.values()}
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert reader.get_header().profile == "ros2"
    return out, schemas, encodings, meta


def drive(svc, sid, n, seed=0):
    """``n`` steps with random observations: the live observations and replies."""
    rng = np.random.default_rng(seed)
    seen, replies = [], []
    for _ in range(n):
        obs = [int(rng.integers(1, k + 1)) for k in LEVELS]
        seen.append(tuple(obs))
        replies.append(svc.step(sid, obs))
    return seen, replies


def stored_times(db, sid):
    with sqlite3.connect(db) as c:
        rows = c.execute("SELECT at FROM steps WHERE session = ? ORDER BY step", (sid,))
        return [round(t * 1e9) for (t,) in rows]


def cells_of(m):
    return list(zip(m.cell_action, m.cell_state, m.cell_next_state, m.cell_count, strict=True))


def check_decisions(got, seen, replies, times):
    assert len(got) == len(replies)
    variables = list(reduced().space.variables)
    for (t, d), obs, r, at in zip(got, seen, replies, times, strict=True):
        assert t == at
        assert d.step == r.step
        assert tuple(d.observation) == obs
        assert d.variables == variables
        assert d.action == r.action and d.action_name == r.action_name
        assert d.reward == r.reward  # bit for bit: the same computation on the same counts
        assert d.mean_entropy == r.mean_entropy
        assert d.policy_version == r.policy_version


def test_a_sync_session_recording_equals_the_live_replies(make, tmp_path):
    svc = make()
    sid = svc.create(
        {"scenario": "reduced", "reward": "isvr", "replan": "sync", "replan_every": 4, "seed": 3}
    )
    seen, replies = drive(svc, sid, 25)
    live_model = svc.model(sid)
    status = svc.get(sid)
    db = tmp_path / "s.db"
    out = tmp_path / "rec.mcap"

    written = write_recording(session_recording(db, sid), out)
    assert (written.decisions, written.bytes) == (25, out.stat().st_size)

    msgs, schemas, encodings, meta = read_back(out)
    assert schemas == {DECISION_TYPE: ("ros2msg", DECISION_MSG), MODEL_TYPE: ("ros2msg", MODEL_MSG)}
    assert encodings == {DECISION_TOPIC: "cdr", MODEL_TOPIC: "cdr"}
    assert meta["apomdp"]["source"] == "session" and meta["apomdp"]["session_id"] == sid
    times = stored_times(db, sid)
    check_decisions(msgs[DECISION_TOPIC], seen, replies, times)
    assert all(d.session_id == sid for _, d in msgs[DECISION_TOPIC])

    # t_c = 4: re-plans after samples 4, 8, ..., 24 -> step k acts with 1 + (k - 1) // 4
    assert [r.policy_version for r in replies] == [1 + (k - 1) // 4 for k in range(1, 26)]
    models = msgs[MODEL_TOPIC]
    firsts = {}
    for r in replies:
        firsts.setdefault(r.policy_version, r)
    # one summary per policy version, at its first step (the last one is also the final model)
    assert [m.policy_version for _, m in models] == sorted(firsts)
    assert [m.step for _, m in models] == [r.step for r in firsts.values()]
    for (t, m), r in zip(models, firsts.values(), strict=True):
        assert t == times[r.step - 1]
        assert m.samples == r.step - 1 == m.effective_samples
        assert m.mean_entropy == r.mean_entropy
        assert (m.n_states, m.n_actions, m.prior) == (9, 3, live_model.prior)
    last = models[-1][1]
    assert last.step == 25 and last.policy_version == status.policy_version == 7
    assert last.samples == live_model.samples == 24
    assert cells_of(last) == [(a, s, s2, float(n)) for a, s, s2, n in live_model.cells]
    assert last.mean_entropy == status.mean_entropy
    # an independent count of the observed transitions
    space = reduced().space
    flat = [space.index(o) for o in seen]
    counts = {}
    for s, r, s2 in zip(flat, replies, flat[1:], strict=False):
        counts[(r.action, s, s2)] = counts.get((r.action, s, s2), 0) + 1
    assert {(a, s, s2): n for a, s, s2, n in cells_of(last)} == counts
    # a summary's cells are the counts of the transitions before its step
    _, second = models[1]
    assert second.step == 5 and sum(second.cell_count) == 4


def test_a_background_session_recording_equals_the_live_replies(make, tmp_path):
    svc = make(planner_threads=1)
    sid = svc.create(
        {"scenario": "reduced", "reward": "isvr", "replan": "background", "replan_every": 3}
    )
    seen, replies = [], []
    rng = np.random.default_rng(1)
    for k in range(24):
        obs = [int(rng.integers(1, n + 1)) for n in LEVELS]
        seen.append(tuple(obs))
        replies.append(svc.step(sid, obs))
        if k % 5 == 4:
            svc.wait_idle(30)  # let some plans land mid-session
    assert svc.wait_idle(30)
    live_model, status = svc.model(sid), svc.get(sid)
    out = tmp_path / "bg.mcap"
    rec = session_recording(tmp_path / "s.db", sid)
    write_recording(rec, out)
    msgs, *_ = read_back(out)
    check_decisions(msgs[DECISION_TOPIC], seen, replies, stored_times(tmp_path / "s.db", sid))
    models = [m for _, m in msgs[MODEL_TOPIC]]
    versions = [r.policy_version for r in replies]
    changes = [r for k, r in enumerate(replies) if k == 0 or versions[k - 1] != r.policy_version]
    assert [m.step for m in models[: len(changes)]] == [r.step for r in changes]
    final = models[-1]
    assert (final.step, final.policy_version) == (24, status.policy_version)
    # the last message is the session's end: a plan that landed after the last step, or none
    last_change = models[len(changes) - 1]
    assert (
        status.policy_version > max(versions) or final.policy_version == last_change.policy_version
    )
    assert cells_of(final) == [(a, s, s2, float(n)) for a, s, s2, n in live_model.cells]
    # the export wrote nothing into the database (no plan logged, nothing re-planned)
    with sqlite3.connect(tmp_path / "s.db") as c:
        plans = c.execute("SELECT COUNT(*) FROM plans WHERE session = ?", (sid,)).fetchone()[0]
    assert plans == status.policy_version - 1


def test_a_session_without_steps_has_one_model_summary(make, tmp_path):
    svc = make()
    sid = svc.create({"scenario": "reduced", "seed": 1})
    rec = session_recording(tmp_path / "s.db", sid)
    assert rec.decisions == ()
    (m,) = rec.models
    assert (m.step, m.samples, m.policy_version, m.cells) == (0, 0, 1, ())


def test_a_factored_session_has_empty_cells(make, tmp_path):
    svc = make()
    sid = svc.create({"scenario": "reduced", "seed": 2, "factored": True, "replan_every": 5})
    _, replies = drive(svc, sid, 8)
    rec = session_recording(tmp_path / "s.db", sid)
    assert [d.mean_entropy for d in rec.decisions] == [r.mean_entropy for r in replies]
    assert all(m.cells == () for m in rec.models)
    assert rec.models[-1].samples == 7 == svc.model(sid).samples


def test_missing_database_and_unknown_session_are_one_line_errors(make, tmp_path):
    svc = make()
    svc.create({"scenario": "reduced", "seed": 1})
    missing = tmp_path / "nope.db"
    with pytest.raises(StoreError, match=r"^db: no session database at .*nope\.db$"):
        session_recording(missing, "x")
    assert not missing.exists()  # not created
    with pytest.raises(StoreError, match=r"is not a file$"):
        session_recording(tmp_path, "x")
    (tmp_path / "empty.db").write_bytes(b"")
    with pytest.raises(StoreError, match=r"is empty, not a session database$"):
        session_recording(tmp_path / "empty.db", "x")
    with pytest.raises(NotFound) as info:
        session_recording(tmp_path / "s.db", "abc")
    assert str(info.value) == f"session: no session 'abc' in {tmp_path / 's.db'}"


def test_a_value_that_does_not_fit_its_field_names_it(make, tmp_path):
    from dataclasses import replace

    svc = make()
    sid = svc.create({"scenario": "reduced", "seed": 1})
    drive(svc, sid, 2)
    rec = session_recording(tmp_path / "s.db", sid)
    bad = replace(rec, messages=(replace(rec.messages[1], action=70_000),))
    with pytest.raises(ValidationError, match=r"^messages\[0\]\.action: must be an integer in "):
        write_recording(bad, tmp_path / "bad.mcap")
    assert not (tmp_path / "bad.mcap").exists()

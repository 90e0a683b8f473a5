"""A session's last plan, stored (issue 30, item 2: a takeover or a restart installs it instead
of solving the session's plans again) — and the session it rebuilds is the live one."""

from __future__ import annotations

import logging
import sqlite3
import threading

import numpy as np
import pytest

import apomdp.service.session_plans as session_plans
from apomdp.agent.plan_codec import decode_plan, encode_plan
from apomdp.errors import ValidationError
from apomdp.problem.model import TabularPOMDP
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store
from apomdp.solvers.qmdp import QMDPSolver
from apomdp.solvers.sarsop import SARSOPSolver
from apomdp.solvers.sarsop.results import SARSOPPlan

CONFIG = {"scenario": "full", "seed": 5, "replan_every": 1}


def _tiger() -> TabularPOMDP:
    t = np.zeros((3, 2, 2))
    t[0] = np.eye(2)
    t[1:] = 0.5
    z = np.full((3, 2, 2), 0.5)
    z[0] = [[0.85, 0.15], [0.15, 0.85]]
    r = np.array([[-1.0, -1.0], [-100.0, 10.0], [10.0, -100.0]]).T
    return TabularPOMDP(t, r, z, 0.95, np.array([0.5, 0.5]))


def _same(a: object, b: object) -> None:
    pa, pb = a.policy, b.policy  # type: ignore[attr-defined]
    assert np.array_equal(pa.alphas, pb.alphas) and np.array_equal(pa.actions, pb.actions)
    assert a.info() == b.info()  # type: ignore[attr-defined]


def test_plans_of_both_solvers_come_back_exactly():
    m = _tiger()
    q = QMDPSolver().solve(m)
    back = decode_plan(encode_plan(q))
    _same(back, q)
    assert np.array_equal(back.mdp.q, q.mdp.q)  # (the warm start)
    tree = SARSOPSolver(timeout=1).solve(m)  # (a belief tree's result, inside a plan)
    plan = SARSOPPlan((tree,), batched=False)
    back = decode_plan(encode_plan(plan))
    _same(back, plan)
    assert back.results[0].history == tree.history
    assert np.array_equal(back.results[0].fib, tree.fib)
    short = SARSOPPlan((), False, q.mdp, np.float64(3.5), 0.25)  # (the exact-MDP shortcut)
    _same(decode_plan(encode_plan(short)), short)


def test_bytes_that_are_no_plan_are_refused_in_one_line():
    with pytest.raises(ValidationError, match=r"^plan: is not a stored plan"):
        decode_plan(b"not a zip")
    import io

    buf = io.BytesIO()
    np.savez(buf, meta=np.frombuffer(b'{"type": "os.system", "fields": {}}', dtype=np.uint8))
    with pytest.raises(ValidationError, match=r"^plan: names an unknown type 'os.system'"):
        decode_plan(buf.getvalue())
    buf = io.BytesIO()
    np.savez(buf, meta=np.array([object()], dtype=object))  # a pickle inside: never loaded
    with pytest.raises(ValidationError, match=r"^plan: is not a stored plan"):
        decode_plan(buf.getvalue())


def _live(db, n: int) -> tuple[SessionService, str]:
    svc = SessionService(Store(db))
    sid = svc.create(CONFIG, session_id="r")
    for k in range(n):
        svc.step(sid, [1 + k % 3, 1 + (k // 3) % 3, 1 + k % 2, 1, 1])
        svc.wait_idle()  # (every re-plan installed before the next step: many plans)
    return svc, sid


def _state(svc: SessionService, sid: str) -> tuple[object, ...]:
    st = svc.get(sid)
    nxt = svc.step(sid, [2, 2, 2, 2, 2])
    return st.policy_digest, st.policy_version, st.steps, svc.model(sid).cells, nxt


def test_a_restore_from_the_last_plan_is_the_full_replay(tmp_path, monkeypatch, caplog):
    monkeypatch.setattr(session_plans, "LAST_PLAN_SECONDS", 0.0)  # (stored at every install)
    svc, sid = _live(tmp_path / "s.db", 30)
    live_plans = len(svc.store.load(sid).plans)
    assert live_plans >= 25
    svc.close()
    copy = tmp_path / "full.db"
    with sqlite3.connect(tmp_path / "s.db") as src, sqlite3.connect(copy) as dst:
        src.backup(dst)
    with sqlite3.connect(copy) as raw:
        raw.execute("DELETE FROM last_plans")
    stored = Store(tmp_path / "s.db").load(sid)
    assert stored.last_plan is not None and stored.last_plan[0] == live_plans

    solves = []
    real = session_plans.AlphaPOMDPAgent.plan_from
    here = threading.current_thread()

    def counting(self, snapshot):
        if threading.current_thread() is here:  # (the replay's: not a planner thread's)
            solves.append(1)
        return real(self, snapshot)

    monkeypatch.setattr(session_plans.AlphaPOMDPAgent, "plan_from", counting)
    fast = SessionService(Store(tmp_path / "s.db"))
    assert fast.restore() == 1 and len(solves) == 0  # no plan solved again
    full = SessionService(Store(copy))
    assert full.restore() == 1 and len(solves) == live_plans
    try:
        assert fast.get(sid).replay_mismatches == full.get(sid).replay_mismatches == 0
        assert _state(fast, sid) == _state(full, sid)
    finally:
        fast.close()
        full.close()

    with sqlite3.connect(copy) as raw:  # a stored plan that does not fit is not used
        raw.execute("INSERT OR REPLACE INTO last_plans VALUES ('r', 999, x'00')")
    with caplog.at_level(logging.WARNING):
        again = SessionService(Store(copy))
        assert again.restore() == 1
    assert "stored last plan not used (is plan 999, but" in caplog.text
    again.close()


def test_an_undo_drops_the_stored_plan(tmp_path, monkeypatch):
    monkeypatch.setattr(session_plans, "LAST_PLAN_SECONDS", 0.0)
    svc, sid = _live(tmp_path / "s.db", 4)
    try:
        assert svc.store.load(sid).last_plan is not None
        svc.session(sid).undo()
        assert svc.store.load(sid).last_plan is None
    finally:
        svc.close()

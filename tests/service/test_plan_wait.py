"""A step of a background session that comes right after the previous one waits (a bounded
time) for the re-plan that step asked for (issue 30, item 4: worker processes by default, and
learning as good as the offline loop's when a client steps back to back)."""

from __future__ import annotations

import time

import pytest

from apomdp.errors import ValidationError
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store

CONFIG = {"scenario": "full", "seed": 2, "replan_every": 1, "replan": "background"}


def _obs(k: int) -> list[int]:
    return [1 + k % 3, 1 + (k // 3) % 3, 1 + k % 2, 1, 1]


@pytest.mark.parametrize("pool", [{"planner_processes": 1}, {"planner_threads": 2}])
def test_back_to_back_steps_act_on_the_plan_of_the_step_before(tmp_path, pool):
    svc = SessionService(Store(tmp_path / "s.db"), plan_wait_ms=2000, **pool)
    try:
        sid = svc.create(CONFIG)
        versions = [svc.step(sid, _obs(k)).policy_version for k in range(25)]
        # step k (from 1) acts on the plan solved after step k-1: the version counts them
        assert versions[1:] == list(range(versions[1], versions[1] + 24))
        assert svc.session(sid).replay_mismatches == 0
    finally:
        svc.close()


def test_a_robot_stepping_slowly_never_waits(tmp_path):
    svc = SessionService(Store(tmp_path / "s.db"), planner_processes=1, plan_wait_ms=30)
    try:
        sid = svc.create(CONFIG)
        s = svc.session(sid)
        svc.step(sid, _obs(0))
        svc.step(sid, _obs(1))
        with s._lock:
            s._planning = True  # (as if its re-plan were still running)
            assert s.stepping_fast  # the step before ended just now
            s._step_ended = time.monotonic() - 0.05  # ... or 50 ms ago: a robot's pace
            assert not s.stepping_fast
            s._planning = False
        t0 = time.perf_counter()
        svc.step(sid, _obs(2))
        assert time.perf_counter() - t0 < 1.0
    finally:
        svc.close()


@pytest.mark.parametrize("bad", [-1, 10_001, True, "5"])
def test_the_wait_is_checked(tmp_path, bad):
    with pytest.raises(ValidationError, match=r"^plan_wait_ms: must be in \[0, 10000\] ms"):
        SessionService(Store(tmp_path / "s.db"), plan_wait_ms=bad)

"""Background re-plans solved in worker processes (``planner_processes``)."""

from __future__ import annotations

import logging
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from apomdp.errors import ValidationError
from apomdp.service.plan_workers import PlanWorkers
from apomdp.service.planner_defaults import default_planners
from apomdp.service.sessions import SessionService, planner_pools
from apomdp.service.store import Store
from tests.conftest import ROOT, copy_db


class GatedPlanner:
    """A planner that, in whichever process solves, notes each start in ``started`` (one line)
    and waits for the file ``gate`` to exist before solving with ``inner``."""

    def __init__(self, inner: Any, gate: Path, started: Path) -> None:
        self.inner, self.gate, self.started = inner, str(gate), str(started)

    @property
    def name(self) -> str:
        return str(self.inner.name)

    def plan(self, *args: Any, **kwargs: Any) -> Any:
        with open(self.started, "a") as f:
            f.write(f"{os.getpid()}\n")
        deadline = time.monotonic() + 30
        while not os.path.exists(self.gate) and time.monotonic() < deadline:
            time.sleep(0.005)
        return self.inner.plan(*args, **kwargs)


def starts(path: Path) -> list[int]:
    """The pids that started a gated solve, in order."""
    return [int(x) for x in path.read_text().split()] if path.exists() else []


def wait_for(predicate: Any, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


def shipping(svc: SessionService) -> SessionService:
    """``svc`` with every background solve shipped to its worker processes (by default a
    solve cheaper than its pickling stays in the planner thread)."""
    assert svc.workers is not None
    svc.workers.inline_seconds = 0.0
    return svc


def gate(svc: SessionService, sid: str, tmp_path: Path) -> tuple[Path, Path]:
    """Put a :class:`GatedPlanner` in front of the session's planner; (gate, started)."""
    agent = svc.session(sid).agent
    g, started = tmp_path / "gate", tmp_path / "started"
    agent.planner = GatedPlanner(agent.planner, g, started)
    return g, started


def walk(svc: SessionService, sid: str, seed: int, n: int, idle: bool = True) -> list[Any]:
    """``n`` random steps (waiting for the re-plans after each if ``idle``)."""
    space = svc.session(sid).scenario.space
    out = []
    for k in np.random.default_rng(seed).integers(0, space.n_states, n):
        out.append(svc.step(sid, space.state(int(k))))
        if idle:
            assert svc.wait_idle(30)
    return out


def plan_log(svc: SessionService, sid: str) -> list[tuple[int, int]]:
    stored = svc.store.load(sid)
    assert stored is not None
    return [(p.snapshot, p.installed) for p in stored.plans]


CONFIGS = {
    "isvr-qmdp": {"scenario": "real", "replan": "background", "seed": 3},
    "psrl": {"scenario": "real", "reward": "psrl", "replan": "background", "seed": 5},
    "egreedy": {"scenario": "real", "reward": "egreedy", "replan": "background",
                "params": {"epsilon": 0.4}, "seed": 2},  # steps draw, re-plans do not
    "beb-every-2": {"scenario": "reduced", "reward": "beb", "replan": "background",
                    "replan_every": 2, "seed": 1},
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_processes_give_the_thread_replies_and_plan_log(make, name):
    config = CONFIGS[name]
    threads = make("threads.db", planner_threads=1)
    procs = shipping(make("procs.db", planner_processes=1))
    a, b = threads.create(config), procs.create(config)
    assert walk(threads, a, 1, 30) == walk(procs, b, 1, 30)
    assert plan_log(threads, a) == plan_log(procs, b) != []
    sa, sb = threads.get(a), procs.get(b)
    assert (sa.policy_version, sa.policy_digest) == (sb.policy_version, sb.policy_digest)
    assert threads.model(a) == procs.model(b)
    assert procs.workers is not None and procs.workers.stats["tasks"] == len(plan_log(procs, b))
    mirror = procs.session(b).mirror
    assert mirror is not None and mirror.stats["full"] == 1
    assert mirror.stats["delta"] == len(plan_log(procs, b)) - 1 > 0


def test_a_worker_that_lost_the_mirror_gets_the_snapshot_in_full(make, caplog):
    config = CONFIGS["psrl"]
    threads = make("threads.db", planner_threads=1)
    procs = shipping(make("procs.db", planner_processes=1))
    a, b = threads.create(config), procs.create(config)
    assert walk(threads, a, 1, 8) == walk(procs, b, 1, 8)
    assert procs.workers is not None
    (victim,) = procs.workers.pids()
    os.kill(victim, signal.SIGKILL)  # its mirrors die with it
    with caplog.at_level(logging.WARNING, logger="apomdp.service.plan_workers"):
        assert walk(threads, a, 2, 8) == walk(procs, b, 2, 8)
    assert plan_log(threads, a) == plan_log(procs, b)
    assert threads.get(a).policy_digest == procs.get(b).policy_digest
    mirror = procs.session(b).mirror
    assert mirror is not None and mirror.stats["full"] == 2  # the first, and after the loss
    assert mirror.stats["delta"] == len(plan_log(procs, b)) - 1  # the lost one was a delta


@pytest.mark.parametrize("name", ["isvr-qmdp", "psrl"])
def test_solves_cheaper_than_shipping_stay_in_the_thread_with_the_same_results(make, name):
    config = CONFIGS[name]
    threads = make("threads.db", planner_threads=1)
    hybrid = make("hybrid.db", planner_processes=1)
    assert hybrid.workers is not None
    hybrid.workers.inline_seconds = 1e9  # every solve is "cheap": in the thread
    a, b = threads.create(config), hybrid.create(config)
    assert walk(threads, a, 12, 10) == walk(hybrid, b, 12, 10)
    stats = hybrid.workers.stats
    assert stats["tasks"] == 0 and stats["in_thread"] == len(plan_log(hybrid, b)) > 0
    hybrid.workers.inline_seconds = 1e-12  # now every solve is worth shipping
    assert walk(threads, a, 13, 10) == walk(hybrid, b, 13, 10)
    assert stats["tasks"] == len(plan_log(hybrid, b)) - stats["in_thread"] > 0
    assert hybrid.workers.ship_seconds > 0
    assert plan_log(threads, a) == plan_log(hybrid, b)
    assert threads.get(a).policy_digest == hybrid.get(b).policy_digest


@pytest.mark.parametrize("name", ["isvr-qmdp", "psrl"])
def test_a_session_planned_in_processes_is_restored_the_same(make, tmp_path, name):
    live = shipping(make("live.db", planner_processes=1))
    sid = live.create(CONFIGS[name])
    replies = walk(live, sid, 2, 25, idle=False)  # plans coalesce: installs lag the steps
    assert live.wait_idle(30)
    stored = live.store.load(sid)
    assert stored is not None and [r.action for r in stored.steps] == [r.action for r in replies]
    copy_db(tmp_path / "live.db", tmp_path / "procs.db")
    copy_db(tmp_path / "live.db", tmp_path / "threads.db")
    restored = (
        shipping(make("procs.db", planner_processes=1)),
        make("threads.db", planner_threads=1),
    )
    for back in restored:
        assert back.restore() == 1
        a, b = live.get(sid), back.get(sid)
        assert b.replay_mismatches == 0
        assert (a.policy_version, a.policy_digest) == (b.policy_version, b.policy_digest)
        assert live.model(sid) == back.model(sid)
    back = restored[0]
    rng = np.random.default_rng(4)
    for _ in range(8):  # lockstep, waiting for the re-plan on both (psrl: the same draws)
        o = [int(x) for x in rng.integers(1, 4, size=3)]
        assert live.step(sid, o) == back.step(sid, o)
        assert live.wait_idle(30) and back.wait_idle(30)
    assert live.get(sid).policy_digest == back.get(sid).policy_digest


def test_replans_coalesce_one_running_per_session(make, tmp_path):
    svc = shipping(make(planner_processes=2))
    sid = svc.create({"scenario": "real", "replan": "background"})
    g, started = gate(svc, sid, tmp_path)
    replies = walk(svc, sid, 3, 30, idle=False)  # the first solve is held at the gate
    wait_for(lambda: len(starts(started)) == 1)
    assert {r.policy_version for r in replies} == {1}  # steps never waited for it
    assert svc.get(sid).replanning
    g.touch()
    assert svc.wait_idle(30)
    # one solve of step 2's snapshot (the first due), then once more from the newest one
    assert plan_log(svc, sid) == [(2, 30), (30, 30)]
    assert len(starts(started)) == 2 and svc.get(sid).policy_version == 3


def test_a_killed_worker_does_not_wedge_the_session(make, tmp_path, caplog):
    svc = shipping(make(planner_processes=1))
    sid = svc.create({"scenario": "real", "replan": "background"})
    g, started = gate(svc, sid, tmp_path)
    walk(svc, sid, 4, 2, idle=False)
    wait_for(lambda: len(starts(started)) == 1)
    assert svc.workers is not None
    (victim,) = svc.workers.pids()
    assert starts(started) == [victim]
    with caplog.at_level(logging.WARNING, logger="apomdp.service.plan_workers"):
        os.kill(victim, signal.SIGKILL)
        wait_for(lambda: len(starts(started)) == 2)  # retried in a fresh process
        assert starts(started)[1] != victim and svc.workers.pids() == [starts(started)[1]]
        more = walk(svc, sid, 5, 5, idle=False)  # answering with the current policy meanwhile
        assert [r.policy_version for r in more] == [1] * 5 and [r.step for r in more][-1] == 7
        g.touch()
        assert svc.wait_idle(30)
    assert any(
        re.search(rf"planner worker 0 \(pid {victim}, exit code -9\) died during a re-plan", m)
        for m in caplog.messages
    )
    assert plan_log(svc, sid)[0] == (2, 7) and svc.get(sid).policy_version >= 2
    assert svc.workers.stats["restarts"] == 1


def test_a_worker_that_died_idle_is_replaced_on_the_next_replan(make, caplog):
    svc = shipping(make(planner_processes=1))
    sid = svc.create({"scenario": "real", "replan": "background"})
    walk(svc, sid, 14, 3)
    assert svc.workers is not None
    (victim,) = svc.workers.pids()
    os.kill(victim, signal.SIGKILL)
    with caplog.at_level(logging.WARNING, logger="apomdp.service.plan_workers"):
        walk(svc, sid, 15, 3)
    assert f"pid {victim}, exit code -9) died during a re-plan" in caplog.text
    assert len(plan_log(svc, sid)) == 5 and svc.get(sid).policy_version == 6
    assert svc.workers.stats["restarts"] == 1 and svc.workers.pids() != [victim]


def test_a_worker_dying_twice_on_a_replan_is_logged_and_the_next_one_runs(make, tmp_path, caplog):
    svc = shipping(make(planner_processes=1))
    sid = svc.create({"scenario": "real", "replan": "background"})
    g, started = gate(svc, sid, tmp_path)
    walk(svc, sid, 6, 2, idle=False)
    assert svc.workers is not None
    with caplog.at_level(logging.WARNING):
        for n in (1, 2):
            wait_for(lambda n=n: len(starts(started)) == n)
            os.kill(starts(started)[-1], signal.SIGKILL)
        assert svc.wait_idle(30)  # given up: not wedged
    assert "died again on the retried re-plan" in caplog.text
    assert "background re-plan failed" in caplog.text
    assert plan_log(svc, sid) == [] and svc.get(sid).policy_version == 1
    g.touch()
    walk(svc, sid, 7, 3)  # the next re-plans run in a fresh process
    assert plan_log(svc, sid)[0][0] == 3 and svc.get(sid).policy_version == 4


def test_a_failing_planner_is_logged_and_the_session_keeps_its_policy(make, caplog):
    svc = shipping(make(planner_processes=1))
    sid = svc.create({"scenario": "real", "replan": "background"})
    svc.session(sid).agent.planner = BrokenPlanner()
    with caplog.at_level(logging.ERROR):
        walk(svc, sid, 8, 3)
    assert "RuntimeError: the solver broke" in caplog.text  # the worker's traceback
    assert plan_log(svc, sid) == [] and svc.get(sid).policy_version == 1
    assert svc.workers is not None and svc.workers.stats["restarts"] == 0


class BrokenPlanner:
    name = "broken"

    def plan(self, *args: Any, **kwargs: Any) -> Any:
        raise RuntimeError("the solver broke")


def test_sync_sessions_stay_in_process_and_bit_identical(make):
    config = {"scenario": "reduced", "reward": "psrl", "replan": "sync", "seed": 2}
    threads = make("t.db", planner_threads=1)
    procs = shipping(make("p.db", planner_processes=2))
    a, b = threads.create(config), procs.create(config)
    assert walk(threads, a, 9, 40, idle=False) == walk(procs, b, 9, 40, idle=False)
    assert threads.get(a).policy_digest == procs.get(b).policy_digest
    assert procs.workers is not None
    assert procs.workers.stats["tasks"] == 0 and procs.workers.pids() == []


def test_what_is_shipped_per_replan_is_small(make):
    svc = shipping(make(planner_processes=1))
    sid = svc.create({"scenario": "full", "replan": "background"})
    walk(svc, sid, 10, 20)
    assert svc.workers is not None
    stats = svc.workers.stats
    sent, back = stats["bytes_sent"] / stats["tasks"], stats["bytes_received"] / stats["tasks"]
    n = svc.session(sid).scenario.n_states * svc.session(sid).scenario.n_actions
    assert n == 243 * 8
    # The first re-plan ships the sparse counts, (S, A) row totals and the previous plan
    # (about 80 KB), far below the dense S x A x S tensor (3.8 MB); the next 19 ship the
    # samples learned since, and the belief (2 KB). A reply is the plan (Q and its vectors).
    assert sent < 8_000 and back < 60_000, (sent, back)


def test_close_stops_the_workers(make):
    svc = shipping(make(planner_processes=2))
    sid = svc.create({"scenario": "real", "replan": "background"})
    walk(svc, sid, 11, 3)
    assert svc.workers is not None
    pids = svc.workers.pids()
    assert len(pids) == 2  # started with the first background session
    svc.close()
    for pid in pids:
        with pytest.raises(ProcessLookupError):  # exited and reaped
            os.kill(pid, 0)


def test_pool_options_are_checked():
    assert planner_pools(3, None) == (3, 0) and planner_pools(None, 2) == (0, 2)
    assert default_planners(1) == (0, 1)  # (apomdp serve's: a worker process per core but one)
    assert default_planners(2) == (1, 0) and default_planners(3) == (2, 0)
    assert default_planners(16) == (4, 0)
    n = os.cpu_count() or 1
    assert planner_pools(None, None) == (0, min(4, n))  # (the library's: threads)
    for bad in (0, -1, True, 1.5):
        with pytest.raises(ValidationError, match=r"planner_processes: must be an integer >= 1"):
            planner_pools(bad, None)  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="not both"):
        planner_pools(1, 1)
    with pytest.raises(ValueError):
        PlanWorkers(0)


def test_service_refuses_a_bad_pool(tmp_path):
    with pytest.raises(ValidationError, match=r"planner_processes: must be an integer >= 1"):
        SessionService(Store(tmp_path / "s.db"), planner_processes=0)
    with pytest.raises(ValidationError, match=r"planner_inline_ms: must be a number >= 0"):
        SessionService(Store(tmp_path / "s.db"), planner_processes=1, planner_inline_ms=-1)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--planner-processes", "0"], "argument --planner-processes: must be an integer >= 1"),
        (["--planner-processes", "x"], "argument --planner-processes: must be an integer >= 1"),
        (["--planner-inline-ms", "-1"], "argument --planner-inline-ms: must be a number >= 0"),
        (
            ["--planner-processes", "1", "--planner-threads", "1"],
            "argument --planner-threads: not allowed with argument --planner-processes",
        ),
    ],
)
def test_the_cli_refuses_a_bad_pool_in_one_line(tmp_path, args, message):
    db = str(tmp_path / "d")
    cmd = [sys.executable, "-m", "apomdp.cli.main", "serve", "--port", "0", "--db", db]
    proc = subprocess.run(
        [*cmd, *args], cwd=ROOT, capture_output=True, text=True, timeout=60, check=False
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], proc.stderr


def children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            if int(stat.read_text().rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(stat.parent.name))
        except (OSError, IndexError, ValueError):
            continue
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_server_stopped_or_killed_leaves_no_worker_behind(launch, tmp_path, sig):
    from apomdp.client import Client

    server = launch(tmp_path / "s.db", extra=("--planner-processes", "1"))
    with Client(server.url) as c:
        sid = c.create_session("real", replan="background")
        for o in ([1, 1, 1], [2, 2, 2], [3, 3, 3]):
            c.step(sid, o)
    wait_for(lambda: len(children(server.proc.pid)) == 1)
    (worker,) = children(server.proc.pid)
    server.stop(sig)

    def gone() -> bool:
        try:
            state = Path(f"/proc/{worker}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            return True
        return state == "Z"  # exited (reparented, not yet reaped)

    wait_for(gone, timeout=20)

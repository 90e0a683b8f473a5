import threading
import time

import numpy as np
import pytest

from apomdp.agent.agent import AlphaPOMDPAgent
from apomdp.agent.schedule import Every
from apomdp.config import registry
from apomdp.config.session import SessionConfig
from apomdp.errors import ValidationError
from apomdp.rewards.state_value import StateValueFamily
from apomdp.scenarios import reduced
from apomdp.scenarios.draws import draw_values
from apomdp.service.errors import LimitExceeded, NotFound, Unavailable
from apomdp.service.store import StoreError
from apomdp.simulation.episode import run_episodes
from apomdp.simulation.setup import agent_setup
from apomdp.simulation.users import DeterministicUsers
from apomdp.solvers.qmdp import QMDPSolver
from tests.conftest import copy_db

MSVR = StateValueFamily("msvr", 3, 1.0)


def walk(svc, sid, rng, n, levels=(3, 3, 3)):
    """n steps with random observations; returns the replies."""
    return [svc.step(sid, [int(rng.integers(1, k + 1)) for k in levels]) for _ in range(n)]


def test_sync_session_reproduces_the_offline_trials_exactly(make):
    svc = make()
    sc, n = reduced(), 40
    seeds = [np.random.SeedSequence(3, spawn_key=(i,)) for i in range(4)]
    offline = run_episodes(agent_setup(sc, MSVR, QMDPSolver(), Every(1)), sc, n, seeds)
    for i, ss in enumerate(seeds):
        g = np.random.Generator(np.random.PCG64(ss))
        user = DeterministicUsers().build([g], sc.n_states, sc.n_actions, n)
        s = np.array([g.integers(0, sc.n_states)])
        v, w = draw_values([g], sc, 3)
        sid = svc.create(
            {
                "scenario": "reduced",
                "reward": "msvr",
                "replan": "sync",
                "values": {"functions": v[0].tolist(), "weights": w[0].tolist()},
            }
        )
        got = []
        for _ in range(n):
            r = svc.step(sid, list(sc.space.state(int(s[0]))))
            got.append((r.action, r.reward, r.mean_entropy))
            s = user.step(s, np.array([r.action]))
        a, rw, h = map(np.array, zip(*got, strict=True))
        assert np.array_equal(a, offline.actions[i])
        assert np.array_equal(rw, offline.rewards[i])
        assert np.array_equal(h, offline.entropy[i])


@pytest.mark.parametrize(
    ("config", "field"),
    [
        ({}, "scenario"),
        ({"scenario": "moon"}, "scenario"),
        ({"scenario": 3}, "scenario"),
        ({"scenario": "real", "colour": "red"}, "colour"),
        ({"scenario": "real", "reward": "xsvr"}, "reward"),
        ({"scenario": "real", "solver": "magic"}, "solver"),
        ({"scenario": "real", "replan_every": -1}, "replan_every"),
        ({"scenario": "real", "replan_every": True}, "replan_every"),
        ({"scenario": "real", "replan_every": 1.5}, "replan_every"),
        ({"scenario": "real", "replan": "later"}, "replan"),
        ({"scenario": "real", "seed": -1}, "seed"),
        ({"scenario": "real", "discount": 1.0}, "discount"),
        ({"scenario": "real", "prior": 0}, "prior"),
        ({"scenario": "real", "info_weight": float("nan")}, "info_weight"),
        ({"scenario": "real", "reward": "svr", "info_weight": 1}, "info_weight"),
        ({"scenario": "real", "values": "10*happiness"}, "values"),
        ({"scenario": "real", "values": [1, 2, 3]}, "values"),
        ({"scenario": "real", "values": [True] * 27}, "values[0]"),
        ({"scenario": "real", "values": {"functions": [[1] * 27]}}, "values.weights"),
        ({"scenario": "real", "values": {"functions": [[1] * 27], "weights": [-1]}}, "values.w"),
        ({"scenario": "real", "values": {"functions": [[1] * 26], "weights": [1]}}, "values.f"),
        ({"scenario": {"variables": {"a": 2}}}, "scenario.actions"),
        ({"scenario": "reduced", "values": [1e300] * 9}, "values.functions[0]"),
        ({"scenario": "real", "prior": 1e9}, "prior"),
        ({"scenario": {"variables": {"a": 0}, "actions": ["x"]}}, "scenario.variables.a"),
    ],
)
def test_bad_configs_name_the_field_and_record_nothing(make, config, field):
    svc = make()
    with pytest.raises(ValidationError) as e:
        svc.create(config)
    assert e.value.field.startswith(field), str(e.value)
    assert svc.store.session_ids() == [] and svc.list() == []


def test_random_values_come_from_the_seed_and_are_recorded(make):
    svc = make()
    a = svc.get(svc.create({"scenario": "reduced", "reward": "msvr", "seed": 5}))
    b = svc.get(svc.create({"scenario": "reduced", "reward": "msvr", "seed": 5}))
    g = np.random.Generator(np.random.PCG64(np.random.SeedSequence(5)))
    v, w = draw_values([g], reduced(), 3)
    assert a.values == b.values
    assert a.values["functions"] == v[0].tolist() and a.values["weights"] == w[0].tolist()
    c = svc.get(svc.create({"scenario": "full"}))
    assert isinstance(c.config["seed"], int)  # drawn, then recorded for the restart
    fixed = svc.get(svc.create({"scenario": "real"}))
    assert fixed.config["seed"] is None
    assert fixed.values["functions"][0][:3] == [10.0, 10.0, 10.0]


def test_values_override_the_scenario(make):
    svc = make()
    e = svc.get(svc.create({"scenario": "real", "values": "5*distance"}))
    assert e.values["functions"][0][:3] == [5.0, 10.0, 15.0]
    arr = svc.get(svc.create({"scenario": "reduced", "values": list(range(9))}))
    assert arr.values == {"functions": [list(map(float, range(9)))], "weights": [1.0]}
    tab = {"functions": [[1.0] * 9, [2.0] * 9], "weights": [0.25, 0.5]}
    t = svc.get(svc.create({"scenario": "reduced", "reward": "msvr", "values": tab}))
    assert t.values == tab  # weights used as given, not renormalised
    top = svc.create({"scenario": "reduced", "values": [0, 0, 0, 0, 0, 0, 7, 8, 9]})
    svc.step(top, [3, 1])
    svc.step(top, [1, 1])
    assert svc.get(top).top3_share == 0.5


@pytest.mark.parametrize(
    "observation",
    [
        [1, 2],
        [1, 2, 2, 2],
        [1, 2, 4],
        [0, 1, 1],
        [1, True, 2],
        [1, 2.0, 2],
        ["1", 2, 2],
        [1, None, 2],
        [[1], 2, 2],
        "122",
        None,
        122,
    ],
)
def test_rejected_steps_change_nothing(make, observation):
    svc = make()
    sid = svc.create({"scenario": "real"})
    walk(svc, sid, np.random.default_rng(0), 5)
    assert svc.wait_idle(10)
    before, model = svc.get(sid), svc.model(sid)
    rows = len(svc.store.load(sid).steps)
    with pytest.raises(ValidationError) as e:
        svc.step(sid, observation)
    assert e.value.field.startswith("observation")
    assert svc.get(sid) == before and svc.model(sid) == model
    assert len(svc.store.load(sid).steps) == rows


def test_a_step_that_cannot_be_stored_is_rolled_back(make, monkeypatch):
    svc, ref = make("a.db"), make("b.db")
    cfg = {"scenario": "real", "replan": "sync"}
    sid, rid = svc.create(cfg), ref.create(cfg)
    obs = [[1, 1, 1], [2, 1, 3], [3, 2, 1], [1, 3, 2]]
    for o in obs[:2]:
        svc.step(sid, o)
        ref.step(rid, o)
    before, model = svc.get(sid), svc.model(sid)
    real_append = svc.store.append_step

    def broken(*a, **k):
        raise StoreError("db: cannot record the step: disk I/O error")

    monkeypatch.setattr(svc.store, "append_step", broken)
    with pytest.raises(StoreError):
        svc.step(sid, obs[2])
    assert svc.get(sid) == before and svc.model(sid) == model
    monkeypatch.setattr(svc.store, "append_step", real_append)
    for o in obs[2:]:
        assert svc.step(sid, o) == ref.step(rid, o)
    assert svc.model(sid) == ref.model(rid)


def test_a_failed_solve_is_rolled_back_too(make, monkeypatch):
    svc = make()
    sid = svc.create({"scenario": "real", "replan": "sync"})
    svc.step(sid, [1, 1, 1])
    before, model = svc.get(sid), svc.model(sid)

    def broken(self):
        raise ValidationError("alphas", "contains NaN")

    monkeypatch.setattr(AlphaPOMDPAgent, "replan", broken)
    with pytest.raises(ValidationError):
        svc.step(sid, [2, 2, 2])
    assert svc.get(sid) == before and svc.model(sid) == model
    assert len(svc.store.load(sid).steps) == 1


def test_sync_restore_same_counts_same_next_action(make, tmp_path):
    live = make("live.db")
    sid = live.create({"scenario": "real", "replan": "sync", "replan_every": 3})
    walk(live, sid, np.random.default_rng(1), 50)
    copy_db(tmp_path / "live.db", tmp_path / "copy.db")
    back = make("copy.db")
    assert back.restore() == 1
    a, b = live.get(sid), back.get(sid)
    assert (a.steps, a.policy_version, a.policy_digest) == (
        b.steps,
        b.policy_version,
        b.policy_digest,
    )
    assert a.top3_share == b.top3_share and b.replay_mismatches == 0
    assert live.model(sid) == back.model(sid)
    for o in ([2, 2, 2], [3, 1, 1], [1, 3, 3]):
        assert live.step(sid, o) == back.step(sid, o)


def slow_planning(monkeypatch, delay=0.003, gate=None):
    """Make every background/replayed solve slower (or block it on ``gate``)."""
    original = AlphaPOMDPAgent.plan_from
    running = {}
    peak = {}
    lock = threading.Lock()

    def slow(self, snapshot):
        with lock:
            running[id(self)] = running.get(id(self), 0) + 1
            peak[id(self)] = max(peak.get(id(self), 0), running[id(self)])
        try:
            if gate is not None:
                gate.wait(10)
            time.sleep(delay)
            return original(self, snapshot)
        finally:
            with lock:
                running[id(self)] -= 1

    monkeypatch.setattr(AlphaPOMDPAgent, "plan_from", slow)
    return peak


def test_background_replans_one_at_a_time_coalesce_and_swap_in(make, monkeypatch):
    peak = slow_planning(monkeypatch, delay=0.01)
    svc = make(planner_threads=2)  # the patched solve runs in this process
    sid = svc.create({"scenario": "real", "replan": "background", "replan_every": 1})
    replies = walk(svc, sid, np.random.default_rng(2), 40)
    assert svc.wait_idle(10)
    status = svc.get(sid)
    plans = svc.store.load(sid).plans
    assert max(peak.values()) == 1  # a single worker per session
    assert 1 <= len(plans) < 39  # coalesced: far fewer solves than due re-plans
    assert plans[-1].snapshot == 40  # the last solve used the newest snapshot
    assert any(p.installed > p.snapshot for p in plans)  # replies did not wait for solves
    assert status.policy_version == 1 + len(plans) and not status.replanning
    versions = [r.policy_version for r in replies]
    assert versions == sorted(versions) and versions[0] == 1


def test_background_restore_replays_the_same_plans(make, monkeypatch, tmp_path):
    slow_planning(monkeypatch, delay=0.004)
    live = make("live.db", planner_threads=2)  # the patched solve runs in this process
    sid = live.create({"scenario": "real", "replan": "background"})
    replies = walk(live, sid, np.random.default_rng(3), 60)
    assert live.wait_idle(10)
    copy_db(tmp_path / "live.db", tmp_path / "copy.db")
    back = make("copy.db")
    back.restore()
    a, b = live.get(sid), back.get(sid)
    assert b.replay_mismatches == 0  # every logged action was reproduced
    assert (a.policy_version, a.policy_digest) == (b.policy_version, b.policy_digest)
    assert live.model(sid) == back.model(sid)
    logged = [r.action for r in live.store.load(sid).steps]
    assert logged == [r.action for r in replies]
    rng = np.random.default_rng(4)
    for _ in range(10):  # lockstep: wait for the re-plan on both, then compare
        o = [int(x) for x in rng.integers(1, 4, size=3)]
        assert live.step(sid, o) == back.step(sid, o)
        assert live.wait_idle(10) and back.wait_idle(10)


def test_a_replan_lost_with_the_process_is_redone_on_restore(make, monkeypatch, tmp_path):
    gate = threading.Event()
    slow_planning(monkeypatch, delay=0.0, gate=gate)
    live = make("live.db", planner_threads=2)  # the patched solve runs in this process
    sid = live.create({"scenario": "real", "replan": "background"})
    walk(live, sid, np.random.default_rng(5), 4)  # first re-plan blocked: nothing installed
    copy_db(tmp_path / "live.db", tmp_path / "copy.db")
    gate.set()
    back = make("copy.db")
    back.restore()
    assert back.wait_idle(10)
    plans = back.store.load(sid).plans
    assert [(p.snapshot, p.installed) for p in plans] == [(4, 4)]
    assert back.get(sid).policy_version == 2


def test_steps_on_one_session_are_serialised(make):
    svc = make()
    sid = svc.create({"scenario": "real", "replan": "background"})
    got = []

    def client(seed):
        got.extend(r.step for r in walk(svc, sid, np.random.default_rng(seed), 50))

    threads = [threading.Thread(target=client, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(got) == list(range(1, 401))
    assert svc.get(sid).steps == 400 and svc.model(sid).samples == 399
    assert [r.step for r in svc.store.load(sid).steps] == list(range(1, 401))


def test_different_sessions_run_in_parallel(make, monkeypatch):
    svc = make()
    slow = svc.create({"scenario": "real", "replan": "sync"})
    fast = svc.create({"scenario": "real", "replan": "sync"})
    slow_agent = svc.session(slow).agent
    original = AlphaPOMDPAgent.replan
    entered = threading.Event()

    def replan(self):
        if self is slow_agent:
            entered.set()
            time.sleep(0.5)
        original(self)

    monkeypatch.setattr(AlphaPOMDPAgent, "replan", replan)
    svc.step(slow, [1, 1, 1])
    t = threading.Thread(target=svc.step, args=(slow, [2, 2, 2]))
    t.start()
    assert entered.wait(5)
    t0 = time.perf_counter()
    svc.step(fast, [1, 1, 1])
    svc.step(fast, [2, 1, 1])
    assert time.perf_counter() - t0 < 0.3  # not stuck behind the slow session's solve
    t.join()


def test_deleted_sessions_stay_deleted(make, tmp_path):
    svc = make("a.db")
    keep, gone = svc.create({"scenario": "real"}), svc.create({"scenario": "real"})
    svc.step(gone, [1, 1, 1])
    svc.delete(gone)
    for call in (svc.get, svc.model, svc.delete):
        with pytest.raises(NotFound, match="session"):
            call(gone)
    with pytest.raises(NotFound):
        svc.step(gone, [1, 1, 1])
    assert [s.id for s in svc.list()] == [keep]
    svc.close()
    again = make("a.db")
    assert again.restore() == 1 and [s.id for s in again.list()] == [keep]


def test_limits_and_shutdown(make):
    svc = make(max_states=100, max_sessions=1)
    with pytest.raises(ValidationError, match="243 states"):
        svc.create({"scenario": "full"})
    sid = svc.create({"scenario": "real"})
    with pytest.raises(LimitExceeded):
        svc.create({"scenario": "real"})
    svc.close()
    with pytest.raises(Unavailable):
        svc.step(sid, [1, 1, 1])


@pytest.mark.parametrize(
    "solver",
    # other solvers may compile kernels on first use (seconds): slow, but still run
    [s if s == "qmdp" else pytest.param(s, marks=pytest.mark.slow) for s in registry.SOLVERS],
)
def test_every_registered_solver_serves_sessions(make, solver):
    svc = make()
    for mode in ("sync", "background"):
        sid = svc.create({"scenario": "real", "solver": solver, "replan": mode})
        replies = walk(svc, sid, np.random.default_rng(6), 4)
        assert svc.wait_idle(30)
        assert [r.step for r in replies] == [1, 2, 3, 4]
        status = svc.get(sid)
        assert status.policy_version > 1
        # exact observation: QMDP's exact policy iteration, SARSOP's exact-MDP shortcut
        assert status.solve["solver"] == solver and status.solve["stopped"] == "converged"


def test_config_json_round_trip():
    cfg = SessionConfig.from_mapping(
        {
            "scenario": {"variables": {"a": 2}, "actions": ["x", "y"]},
            "reward": "msvr",
            "values": {"functions": [[1, 2]], "weights": [1]},
            "seed": 3,
            "discount": 0.9,
            "forgetting": 0.5,
            "forgetting_mode": "global",
            "solver": "qmdp",
            "mdp_solver": "vi",
            "vi_tolerance": 0.01,
        }
    )
    stored = cfg.to_json()
    assert SessionConfig.from_mapping(stored) == cfg
    assert stored["discount"] == 0.9 and stored["prior"] is None  # only what was given
    assert cfg["prior"] == 1e-3  # ... and the defaults for the rest

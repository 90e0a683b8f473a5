"""Exploration strategies and learner options in sessions: create, validate, reproduce, resume."""

import numpy as np
import pytest
from fastapi.testclient import TestClient

from apomdp.agent.schedule import Every
from apomdp.client.conductor import learning_fields, replan_period, reward_fields
from apomdp.config import registry
from apomdp.config.registry import SESSION_REWARDS
from apomdp.errors import ValidationError
from apomdp.experiments.condition import Condition
from apomdp.http.app import create_app
from apomdp.learning.learners import Learning
from apomdp.scenarios import reduced
from apomdp.scenarios.draws import draw_values
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store, StoreError
from apomdp.simulation.episode import run_episodes
from apomdp.simulation.setup import agent_setup
from apomdp.simulation.users import DeterministicUsers
from apomdp.solvers.qmdp import QMDPSolver
from tests.conftest import copy_db


def observations(seed, n, levels=3):
    rng = np.random.default_rng(seed)
    return [[int(x) for x in rng.integers(1, 4, size=levels)] for _ in range(n)]


@pytest.mark.parametrize("replan", ["sync", "background"])
@pytest.mark.parametrize("reward", SESSION_REWARDS)
def test_every_strategy_serves_sessions_and_reports_its_knobs(make, reward, replan):
    svc = make()
    sid = svc.create({"scenario": "real", "reward": reward, "replan": replan, "forgetting": 0.9})
    replies = [svc.step(sid, o) for o in observations(0, 6)]
    assert svc.wait_idle(10)
    status = svc.get(sid)
    assert [r.step for r in replies] == list(range(1, 7)) and status.policy_version > 1
    assert status.reward == reward
    tuned = registry.TUNED_DEFAULTS.get(reward, {})
    assert status.config["params"] == tuned  # defaults pinned in the stored configuration
    assert {k: status.reward_params[k] for k in tuned} == tuned
    assert status.learning == {
        "prior": 0.001,
        "forgetting": 0.9,
        "forgetting_mode": "pair",
        "window": None,
        "factored": False,
    }
    drawn = reward in ("psrl", "egreedy")  # a seed is drawn (and stored) only when needed
    assert isinstance(status.config["seed"], int) == drawn


BAD = [
    ({"reward": "oracle"}, "reward: oracle plans on the simulated user's true dynamics"),
    ({"reward": "beb", "params": {"beta_v": -1}}, "params.beta_v: must be a number in [0, 1e+06]"),
    ({"reward": "beb", "params": {"beta": 1}}, "params.beta: unknown parameter for beb"),
    ({"reward": "beb", "params": {"beta_v": "x"}}, "params.beta_v: must be a number"),
    ({"reward": "beb", "params": [20]}, "params: must be a JSON object"),
    ({"reward": "egreedy", "params": {"epsilon": 2}}, "params.epsilon: must be a number in [0, 1]"),
    (
        {"reward": "psrl", "params": {"pseudo_count": 0}},
        "params.pseudo_count: must be a number in (0",
    ),
    ({"reward": "rmax", "params": {"m": 0.5}}, "params.m: must be a number in [1"),
    ({"reward": "svr", "params": {"info_weight": 1}}, "params.info_weight: unknown parameter"),
    (
        {"reward": "isvr", "params": {"info_weight": 1, "info_weight_v": 2}},
        "params.info_weight_v: give info_weight or info_weight_v",
    ),
    ({"reward": "isvr", "info_weight": 2, "params": {"info_weight": 1}}, "info_weight: given"),
    (
        {"reward": "mbie-eb", "info_weight": 1},
        "info_weight: only applies to rewards with an information term",
    ),
    ({"forgetting": 0}, "forgetting: must be a number in (0, 1], got 0"),
    ({"forgetting": 1.5}, "forgetting: must be a number in (0, 1], got 1.5"),
    (
        {"forgetting": 0.9, "forgetting_mode": "all"},
        "forgetting_mode: unknown forgetting mode 'all' (choose from pair, global)",
    ),
    ({"forgetting_mode": "global"}, "forgetting_mode: only applies with forgetting < 1"),
    ({"window": 0}, "window: must be an integer >= 1, got 0"),
    ({"window": 5, "forgetting": 0.9}, "window: a window and forgetting < 1 exclude"),
    ({"factored": 1}, "factored: must be true or false"),
    ({"spawn_key": [-1]}, "spawn_key[0]: must be an integer in 0..9223372036854775807, got -1"),
    ({"spawn_key": [0] * 9}, "spawn_key: must be a list of at most 8 integers >= 0"),
    ({"scenario": "riverswim"}, "scenario: 'riverswim' is a benchmark MDP"),
]


@pytest.mark.parametrize(("body", "detail"), BAD)
def test_bad_strategy_requests_are_422_and_store_nothing(tmp_path, body, detail):
    svc = SessionService(Store(tmp_path / "s.db"))
    http = TestClient(create_app(svc), base_url="http://localhost")
    r = http.post("/v1/sessions", json={"scenario": "real", **body})
    assert r.status_code == 422 and r.json()["detail"].startswith(detail), r.json()
    assert svc.store.session_ids() == [] and svc.list() == []
    svc.close()


def test_get_and_model_over_http_report_the_learner(tmp_path):
    svc = SessionService(Store(tmp_path / "s.db"))
    http = TestClient(create_app(svc), base_url="http://localhost")
    body = {"scenario": "real", "replan": "sync", "reward": "beb", "params": {"beta_v": 10}}
    ids = {
        name: http.post("/v1/sessions", json={**body, **extra}).json()["id"]
        for name, extra in [
            ("window", {"window": 2}),
            ("forgetting", {"forgetting": 0.5, "forgetting_mode": "global"}),
            ("factored", {"factored": True}),
        ]
    }
    for sid in ids.values():
        for o in ([1, 1, 1], [2, 1, 1], [1, 1, 1], [2, 1, 1]):
            assert http.post(f"/v1/sessions/{sid}/step", json={"observation": o}).status_code == 200
    info = http.get(f"/v1/sessions/{ids['window']}").json()
    assert info["reward"] == "beb" and info["reward_params"]["beta_v"] == 10.0
    assert info["learning"]["window"] == 2 and info["config"]["params"] == {"beta_v": 10.0}
    # the acting policy's solve: QMDP by exact policy iteration on the 27 states
    assert info["solve"]["solver"] == "qmdp" and info["solve"]["stopped"] == "converged"
    assert info["solve"]["residual"] < 1e-9 and info["solve"]["seconds"] >= 0
    window = http.get(f"/v1/sessions/{ids['window']}/model").json()
    assert window["samples"] == 3 and window["effective_samples"] == 2.0  # the first left
    assert sum(c[3] for c in window["cells"]) == 2 and window["factors"] == []
    decayed = http.get(f"/v1/sessions/{ids['forgetting']}/model").json()
    assert decayed["samples"] == 3 and decayed["effective_samples"] == 0.25 + 0.5 + 1
    assert any(isinstance(c[3], float) and c[3] < 1 for c in decayed["cells"])
    fac = http.get(f"/v1/sessions/{ids['factored']}/model").json()
    variables = list(info["variables"])
    assert fac["cells"] == [] and [f["variable"] for f in fac["factors"]] == variables
    assert fac["factors"][0]["parents"] == ["satisfaction"]
    assert sum(np.sum(f["counts"]) for f in fac["factors"]) == 3 * 3  # 3 samples x 3 factors
    svc.close()


@pytest.mark.parametrize(
    ("reward", "params", "learning"),
    [
        ("beb", {"beta_v": 10.0}, Learning(forgetting=0.8)),
        ("psrl", {}, Learning()),
        ("egreedy", {"epsilon": 0.3}, Learning(window=6)),
        ("rmax", {"m": 2.0}, Learning(factored=True)),
    ],
)
def test_sync_sessions_reproduce_the_offline_trials(make, reward, params, learning):
    svc = make()
    sc, n = reduced(), 25
    family = registry.reward_family(reward, None, params)
    seeds = [np.random.SeedSequence(11, spawn_key=(i,)) for i in range(3)]
    setup = agent_setup(sc, family, QMDPSolver(), Every(1), learning=learning)
    offline = run_episodes(setup, sc, n, seeds)
    for i, ss in enumerate(seeds):
        g = np.random.Generator(np.random.PCG64(ss))
        user = DeterministicUsers().build([g], sc.n_states, sc.n_actions, n)
        s = np.array([g.integers(0, sc.n_states)])
        v, w = draw_values([g], sc, 1)
        sid = svc.create(
            {
                "scenario": "reduced",
                "reward": reward,
                "params": params,
                "replan": "sync",
                "values": {"functions": v[0].tolist(), "weights": w[0].tolist()},
                "seed": 11,
                "spawn_key": [i],
                **learning.describe(),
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


RESUMED = [
    {"reward": "psrl", "replan": "sync", "replan_every": 2},
    {"reward": "psrl", "replan": "background"},
    {"reward": "beb", "replan": "sync", "forgetting": 0.8},
    {"reward": "beb", "replan": "background", "forgetting": 0.9, "forgetting_mode": "global"},
    {"reward": "egreedy", "replan": "background", "window": 7, "params": {"epsilon": 0.4}},
    {"reward": "psrl", "replan": "sync", "factored": True, "window": 5},
]


def test_restore_resumes_strategies_and_learners_exactly(make, tmp_path):
    live = make("live.db")
    sids = [live.create({"scenario": "real", **cfg}) for cfg in RESUMED]
    for o in observations(1, 40):
        for sid in sids:
            live.step(sid, o)
    assert live.wait_idle(10)
    copy_db(tmp_path / "live.db", tmp_path / "copy.db")
    back = make("copy.db")
    assert back.restore() == len(sids) and back.restore_errors == {}
    for sid in sids:
        a, b = live.get(sid), back.get(sid)
        assert b.replay_mismatches == 0
        assert (a.policy_version, a.policy_digest, a.reward_params, a.learning) == (
            b.policy_version,
            b.policy_digest,
            b.reward_params,
            b.learning,
        )
        assert live.model(sid) == back.model(sid)
    for o in observations(2, 8):  # lockstep: the random streams continue identically
        for sid in sids:
            assert live.step(sid, o) == back.step(sid, o)
        assert live.wait_idle(10) and back.wait_idle(10)


def test_restore_keeps_the_knobs_when_the_defaults_are_retuned(make, tmp_path, monkeypatch):
    live = make("live.db")
    sid = live.create({"scenario": "real", "reward": "beb", "replan": "sync"})
    for o in observations(3, 20):
        live.step(sid, o)
    copy_db(tmp_path / "live.db", tmp_path / "copy.db")
    tuned = registry.TUNED_DEFAULTS["beb"]["beta_v"]
    monkeypatch.setitem(registry.TUNED_DEFAULTS, "beb", {"beta_v": tuned + 70.0})
    back = make("copy.db")
    back.restore()
    assert back.get(sid).reward_params["beta_v"] == tuned
    assert back.get(sid).replay_mismatches == 0
    assert back.step(sid, [1, 2, 3]) == live.step(sid, [1, 2, 3])


@pytest.mark.parametrize(
    "config",
    [
        {"reward": "psrl", "replan": "sync"},
        {"reward": "egreedy", "replan": "sync", "params": {"epsilon": 0.5}},
        {"reward": "egreedy", "replan": "background", "params": {"epsilon": 0.5}},
        {"reward": "rmax", "replan": "sync", "window": 3},
    ],
)
def test_a_failed_step_rewinds_the_random_streams(make, monkeypatch, config):
    svc, ref = make("a.db"), make("b.db")
    cfg = {"scenario": "real", "seed": 4, **config}
    sid, rid = svc.create(cfg), ref.create(cfg)
    real_append = svc.store.append_step

    def broken(*a, **k):
        raise StoreError("db: cannot record the step: disk I/O error")

    for k, o in enumerate(observations(5, 24)):
        if k % 4 == 2:  # the failed attempt drew random numbers and re-planned: all undone
            monkeypatch.setattr(svc.store, "append_step", broken)
            with pytest.raises(StoreError):
                svc.step(sid, o)
            monkeypatch.setattr(svc.store, "append_step", real_append)
        assert svc.step(sid, o) == ref.step(rid, o)
        assert svc.wait_idle(10) and ref.wait_idle(10)
    assert svc.model(sid) == ref.model(rid)


def test_conductor_sends_the_strategy_and_the_learner():
    def cond(reward, info_weight=None, params=None, **learn):
        return Condition(
            reduced(),
            registry.reward_family(reward, info_weight, params),
            learning=Learning(**learn),
        )

    assert reward_fields(cond("isvr", params={"info_weight_v": 10})) == {
        "reward": "isvr",
        "info_weight": pytest.approx(0.5),
    }
    assert reward_fields(cond("beb")) == {
        "reward": "beb",
        "params": {"beta_v": registry.TUNED_DEFAULTS["beb"]["beta_v"]},
    }
    assert reward_fields(cond("isvr-ig", params={"info_weight": 0.5}))["params"] == {
        "info_weight_v": pytest.approx(10.0)
    }
    assert learning_fields(cond("psrl", forgetting=0.9, forgetting_mode="global")) == {
        "forgetting": 0.9,
        "forgetting_mode": "global",
    }
    assert learning_fields(cond("psrl", window=4, factored=True)) == {
        "window": 4,
        "factored": True,
    }
    with pytest.raises(ValidationError, match="reward: oracle"):
        replan_period(cond("oracle"))

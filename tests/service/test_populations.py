"""Populations of sessions: a new session's prior is fit from the population's sessions as of
its creation, recorded with it, and rebuilt identically after a restart (in process, and by a
real server killed with SIGKILL)."""

from __future__ import annotations

import signal
import sqlite3

import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient

from apomdp.client import Client
from apomdp.errors import ValidationError
from apomdp.http.app import create_app
from apomdp.learning.counts import TransitionCounts
from apomdp.priors.factored import FactoredMixtureCounts, FactorLayout
from apomdp.priors.population import fit_population_prior, user_counts
from apomdp.priors.prior_counts import MixtureCounts, PriorCounts
from apomdp.problem.spaces import StateSpace
from apomdp.service.populations import prior_from_json, prior_generator, prior_to_json
from apomdp.service.sessions import SessionService
from apomdp.service.store import SCHEMA_VERSION, Store

REDUCED = (3, 3)  # the reduced scenario's levels: 9 states, 3 actions
REDUCED_SPACE = StateSpace(("satisfaction", "volume"), REDUCED)


def walk(svc, sid, rng, n):
    """``n`` steps with random observations of the reduced scenario."""
    for _ in range(n):
        svc.step(sid, [int(rng.integers(1, k + 1)) for k in REDUCED])


def trajectory(svc, sid):
    """A session's stored (states, actions), in step order."""
    steps = svc.store.load(sid).steps
    return [r.state for r in steps], [r.action for r in steps]


def counts_of(svc, ids, n_steps=None):
    """``user_counts`` of the sessions' first ``n_steps[i]`` stored steps, one user each."""
    out = []
    for i, sid in enumerate(ids):
        st, ac = trajectory(svc, sid)
        n = len(st) if n_steps is None else n_steps[i]
        out.append(user_counts([st[:n]], [ac[: n - 1]], 9, 3)[0])
    return np.stack(out)


def learner_state(counts):
    """What a learner plans with: probabilities, entropies, and a mixture's type posterior."""
    post = counts.type_posterior() if isinstance(counts, MixtureCounts) else None
    return counts.probabilities(), counts.entropy(), post


def same_learner(a, b):
    pa, ha, qa = learner_state(a)
    pb, hb, qb = learner_state(b)
    assert type(a) is type(b)
    np.testing.assert_array_equal(pa, pb)
    np.testing.assert_array_equal(ha, hb)
    if qa is None:
        assert qb is None
    else:
        np.testing.assert_array_equal(qa, qb)


def population_session(svc, name="ward-3", **extra):
    body = {"scenario": "reduced", "replan": "sync", "seed": 11, "population": name, **extra}
    return svc.create(body)


@pytest.mark.parametrize("kind", ["pooled", "mixture"])
def test_the_prior_is_an_independent_fit_of_the_members_steps(make, kind):
    svc = make()
    rng = np.random.default_rng(1)
    a = population_session(svc)
    walk(svc, a, rng, 25)
    b = population_session(svc)
    walk(svc, b, rng, 40)
    lone = population_session(svc)
    walk(svc, lone, rng, 1)  # one step: no transition, not a member
    c = population_session(svc, population_prior=kind, spawn_key=[2])

    expected = fit_population_prior(
        kind, counts_of(svc, [a, b]), prior_generator(11, (2,)), prior=1e-3
    )
    learner = svc.session(c).agent.counts
    assert isinstance(learner, MixtureCounts if kind == "mixture" else PriorCounts)
    same_learner(learner, expected.learner())
    status = svc.get(c).population
    assert (status.name, status.kind, status.members, status.member_steps) == (
        "ward-3", kind, 2, 65,
    )  # fmt: skip
    assert status.prior == expected.describe()
    stored = svc.store.load(c).membership
    assert stored.members == ((a, 25), (b, 40)) and stored.seed == 11
    # Its own steps go on from there: the same transitions in an independent learner.
    walk(svc, c, rng, 12)
    own = expected.learner()
    st, ac = trajectory(svc, c)
    for k in range(len(st) - 1):
        own.record(st[k], ac[k], st[k + 1])
    same_learner(svc.session(c).agent.counts, own)
    model = svc.model(c)
    _, aa, ss, s2, n = own.cells()
    assert sorted(model.cells) == sorted(
        (int(x), int(y), int(z), float(m) if not float(m).is_integer() else int(m))
        for x, y, z, m in zip(aa, ss, s2, n, strict=True)
    )


def test_first_session_and_kind_none_start_flat_and_mixture_is_the_default(make):
    svc = make()
    first = population_session(svc)
    assert type(svc.session(first).agent.counts) is TransitionCounts
    status = svc.get(first)
    assert status.population.kind == "mixture" and status.population.members == 0
    assert status.config["population_prior"] == "mixture"  # the default is recorded
    walk(svc, first, np.random.default_rng(2), 10)
    joined = population_session(svc, population_prior="none", forgetting=0.9)
    assert not isinstance(svc.session(joined).agent.counts, PriorCounts)  # its own learner
    assert svc.get(joined).population.members == 0
    alone = svc.create({"scenario": "reduced", "replan": "sync"})
    assert svc.get(alone).population is None
    assert [sid for sid, _ in svc.population("ward-3").sessions] == [first, joined]


def test_members_later_steps_and_deletion_leave_the_prior_and_restore_rebuilds_it(make, tmp_path):
    svc = make("p.db")
    rng = np.random.default_rng(3)
    a = population_session(svc)
    walk(svc, a, rng, 30)
    b = population_session(svc)
    walk(svc, b, rng, 30)
    c = population_session(svc)
    walk(svc, c, rng, 20)
    before = svc.session(c).agent.counts.copy()
    digest = svc.get(c).population.digest
    walk(svc, a, rng, 50)  # a member goes on: c keeps the prior of a's first 30 steps
    svc.delete(b)  # a member is deleted: allowed, the prior is recorded with c
    same_learner(svc.session(c).agent.counts, before)
    d = population_session(svc)
    assert svc.store.load(d).membership.members == ((a, 80), (c, 20))
    reference = {sid: (svc.get(sid), svc.session(sid).agent.counts.copy()) for sid in (c, d)}
    svc.close()

    again = SessionService(Store(tmp_path / "p.db"))
    try:
        assert again.restore() == 3 and again.restore_errors == {}
        for sid, (status, counts) in reference.items():
            now = again.get(sid)
            assert now.population == status.population
            assert now.policy_digest == status.policy_digest and now.replay_mismatches == 0
            same_learner(again.session(sid).agent.counts, counts)
        assert again.get(c).population.digest == digest
    finally:
        again.close()


def test_the_stored_prior_round_trips_exactly(make):
    svc = make()
    rng = np.random.default_rng(4)
    for _ in range(3):
        walk(svc, population_session(svc), rng, 30)
    sid = population_session(svc)
    p = svc.session(sid).prior
    q = prior_from_json(prior_to_json(p))
    for name in ("keys", "type_base", "weights", "alpha"):
        np.testing.assert_array_equal(getattr(p, name), getattr(q, name))
    assert (p.kind, p.floor, p.users) == (q.kind, q.floor, q.users)


def test_a_factored_session_gets_a_prior_on_its_factor_cells_and_restores_it(make, tmp_path):
    svc = make("f.db")
    rng = np.random.default_rng(5)
    members = []
    for _ in range(3):
        sid = population_session(svc, factored=True)
        walk(svc, sid, rng, 30)
        members.append(sid)
    c = population_session(svc, factored=True, spawn_key=[1])
    learner = svc.session(c).agent.counts
    assert isinstance(learner, FactoredMixtureCounts)
    layout = FactorLayout(REDUCED_SPACE, 3)
    factor_counts = []
    for sid in members:
        st, ac = trajectory(svc, sid)
        factor_counts.append(layout.user_counts([st], [ac[:-1]])[0])
    expected = fit_population_prior(
        "mixture", np.stack(factor_counts), prior_generator(11, (1,)), layout=layout
    )
    reference = expected.learner()
    for got, want in zip(learner.factors(), reference.factors(), strict=True):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(learner.type_posterior(), reference.type_posterior())
    assert svc.get(c).population.prior == expected.describe()
    walk(svc, c, rng, 10)
    before = svc.session(c).agent.counts.copy()
    svc.close()
    again = SessionService(Store(tmp_path / "f.db"))
    try:
        assert again.restore() == 4 and again.restore_errors == {}
        after = again.session(c).agent.counts
        for got, want in zip(after.factors(), before.factors(), strict=True):
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(after.type_posterior(), before.type_posterior())
    finally:
        again.close()
    # a factored prior is not a flat learner's, and the record says which it is
    with pytest.raises(ValidationError, match=r"population\.prior: was fit for another learner"):
        prior_from_json(prior_to_json(expected))


@pytest.fixture
def http(service):
    return TestClient(create_app(service), base_url="http://localhost")


@pytest.mark.parametrize(
    ("body", "detail"),
    [
        (
            {"population": "ward 3"},
            "population: must be 1 to 64 letters, digits, '_', '.' or '-' (starting with a "
            "letter or digit), got 'ward 3'",
        ),
        ({"population": "x" * 65}, "population: must be 1 to 64 letters"),
        ({"population": ""}, "population: must be a non-empty string, got ''"),
        ({"population": 3}, "population: must be a string, got 3"),
        (
            {"population_prior": "mixture"},
            "population_prior: only applies to sessions in a population (give population)",
        ),
        (
            {"population": "w", "population_prior": "uniform"},
            "population_prior: unknown population prior 'uniform'",
        ),
        (
            {"population": "w", "window": 5},
            "population_prior: mixture needs a learner without forgetting or a window; use "
            "none to join the population without its prior",
        ),
    ],
)
def test_bad_population_fields_are_one_line_422s_and_record_nothing(http, service, body, detail):
    r = http.post("/v1/sessions", json={"scenario": "reduced", **body})
    assert r.status_code == 422, r.text
    assert r.json()["detail"].startswith(detail) and "\n" not in r.json()["detail"]
    assert service.store.session_ids() == []


def test_a_population_keeps_one_model_shape(http, service):
    r = http.post("/v1/sessions", json={"scenario": "reduced", "population": "w"})
    assert r.status_code == 201
    r = http.post("/v1/sessions", json={"scenario": "real", "population": "w"})
    assert r.status_code == 422
    assert r.json()["detail"].startswith("population: 'w' holds sessions of 9 states and 3")
    assert len(service.store.session_ids()) == 1


def test_get_population_and_session_status(http, service):
    rng = np.random.default_rng(5)
    ids = []
    for _ in range(2):
        r = http.post(
            "/v1/sessions",
            json={"scenario": "reduced", "replan": "sync", "seed": 1, "population": "w.1"},
        )
        ids.append(r.json()["id"])
        for _ in range(15):
            obs = [int(rng.integers(1, 4)) for _ in REDUCED]
            assert http.post(f"/v1/sessions/{ids[-1]}/step", json={"observation": obs}).is_success
    r = http.get("/v1/populations/w.1")
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["sessions"] == [{"id": ids[0], "steps": 15}, {"id": ids[1], "steps": 15}]
    assert body["samples"] == 28 and body["kind"] == "mixture"
    expected = fit_population_prior(
        "mixture", counts_of(service, ids), prior_generator(0), prior=1e-3
    ).describe()
    assert body["next_prior"] == expected
    assert http.get("/v1/populations/w.1").json() == body  # cached: no step since
    pooled = http.get("/v1/populations/w.1", params={"prior": "pooled"}).json()["next_prior"]
    assert pooled["kind"] == "pooled" and pooled["types"] == 1
    assert http.get("/v1/populations/w.1", params={"prior": "none"}).json()["next_prior"] is None
    bad = http.get("/v1/populations/w.1", params={"prior": "uniform"})
    assert bad.status_code == 422 and bad.json()["detail"].startswith("prior: ")
    missing = http.get("/v1/populations/ward-9")
    assert missing.status_code == 404
    assert missing.json() == {"detail": "population: no population 'ward-9'"}
    status = http.get(f"/v1/sessions/{ids[1]}").json()["population"]
    assert status["name"] == "w.1" and status["members"] == 1 and status["member_steps"] == 15
    assert (
        status["prior"]["users"] == 1 and len(status["type_posterior"]) == status["prior"]["types"]
    )
    # The documented examples are real answers.
    spec = http.get("/openapi.json").json()["paths"]["/v1/populations/{name}"]["get"]
    docs = {
        status: [e["value"] for e in r["content"]["application/json"]["examples"].values()]
        for status, r in spec["responses"].items()
        if status in ("404", "422")
    }
    assert docs == {"404": [missing.json()], "422": [bad.json()]}
    plain = http.post("/v1/sessions", json={"scenario": "reduced"}).json()["id"]
    assert http.get(f"/v1/sessions/{plain}").json()["population"] is None


def test_a_version_1_database_is_upgraded_and_stays_readable(tmp_path):
    path = tmp_path / "old.db"
    db = sqlite3.connect(path)
    db.executescript(
        """
        CREATE TABLE sessions (id TEXT PRIMARY KEY, config TEXT NOT NULL, vals TEXT NOT NULL,
                               created REAL NOT NULL);
        CREATE TABLE steps (session TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
                            step INTEGER NOT NULL, state INTEGER NOT NULL,
                            action INTEGER NOT NULL, at REAL NOT NULL,
                            PRIMARY KEY (session, step)) WITHOUT ROWID;
        CREATE TABLE plans (session TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
                            seq INTEGER NOT NULL, snapshot INTEGER NOT NULL,
                            installed INTEGER NOT NULL, PRIMARY KEY (session, seq)) WITHOUT ROWID;
        INSERT INTO sessions VALUES ('old', '{"scenario": "real"}', '{}', 1.0);
        INSERT INTO steps VALUES ('old', 1, 4, 0, 2.0);
        PRAGMA user_version=1;
        """
    )
    db.close()
    st = Store(path)
    (s,) = st.load_all()
    assert s.id == "old" and s.membership is None and len(s.steps) == 1
    assert st.population("anything") == []
    st.close()
    db = sqlite3.connect(path)
    assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 5
    db.close()


@pytest.mark.slow
def test_kill_9_then_the_prior_is_rebuilt_identically(launch, tmp_path):
    db = tmp_path / "pop.db"
    srv = launch(db)
    rng = np.random.default_rng(6)

    def drive(c, sid, n):
        for _ in range(n):
            c.step(sid, [int(rng.integers(1, 4)) for _ in REDUCED])

    with Client(srv.url, timeout=30) as c:
        members = []
        for seed in (1, 2, 3):
            members.append(c.create_session("reduced", seed=seed, population="ward-3"))
            drive(c, members[-1], 30)
        new = c.create_session("reduced", seed=4, population="ward-3", replan="background")
        drive(c, new, 25)
        drive(c, members[0], 10)  # a member goes on after the new session's creation
        before = {sid: (c.get(sid), c.model(sid)) for sid in (*members, new)}
        population = httpx.get(f"{srv.url}/v1/populations/ward-3", timeout=30).json()
    assert before[new][0]["population"]["members"] == 3
    srv.proc.send_signal(signal.SIGKILL)
    assert srv.proc.wait(10) == -signal.SIGKILL

    again = launch(db)
    with Client(again.url, timeout=30) as c:
        for sid, (info, model) in before.items():
            now = c.get(sid)
            assert now["population"] == info["population"]
            assert now["steps"] == info["steps"] and now["replay_mismatches"] == 0
            assert c.model(sid)["cells"] == model["cells"]
    assert httpx.get(f"{again.url}/v1/populations/ward-3", timeout=30).json() == population


def test_the_prior_counts_towards_the_session_memory_limit(make, tmp_path):
    from apomdp.agent.memory import agent_memory

    svc = make("m.db")
    first = population_session(svc)
    walk(svc, first, np.random.default_rng(7), 20)
    flat = agent_memory(svc.session(first).setup.agent).total
    svc.close()
    tight = make("m.db", max_session_bytes=flat + 1)
    tight.restore()
    with pytest.raises(ValidationError, match=r"population_prior: with its mixture prior"):
        population_session(tight)
    assert tight.store.session_ids() == [first]
    population_session(tight, population_prior="none")  # joins without the prior: fits


def test_a_fit_too_large_for_a_creation_is_refused_naming_the_option(make, monkeypatch):
    from apomdp.service import populations

    svc = make()
    rng = np.random.default_rng(6)
    for _ in range(2):
        walk(svc, population_session(svc), rng, 5)
    # 2 members x 243 cells x 8 bytes x 4 copies = 15,552 bytes
    monkeypatch.setattr(populations, "MAX_FIT_BYTES", 15_000)
    with pytest.raises(ValidationError) as e:
        population_session(svc)
    assert e.value.field == "population_prior" and "factored" in str(e.value)
    assert len(svc.list()) == 2  # nothing recorded
    monkeypatch.setattr(populations, "MAX_FIT_BYTES", 15_552)
    population_session(svc)

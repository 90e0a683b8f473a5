"""End to end: real ``python -m apomdp.server`` processes, the HTTP client and the conductor."""

import itertools
import json
import signal
import sqlite3
import threading
import time
from collections import Counter

import httpx
import numpy as np
import pytest

from apomdp.cli.main import main as cli_main
from apomdp.client import (
    Client,
    ConnectionFailed,
    RequestRejected,
    ServerError,
    SessionNotFound,
    Unauthorized,
)
from apomdp.client.conductor import conduct
from apomdp.config import registry
from apomdp.errors import ValidationError
from apomdp.experiments.condition import Condition
from apomdp.experiments.runner import LocalRunner
from apomdp.scenarios import reduced
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store
from tests.conftest import start_server

TOKEN = "t0ken"


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = start_server(tmp_path_factory.mktemp("srv") / "s.db")
    yield s
    s.stop()


def isvr_condition(trials=20, iterations=100, seed=0):
    return Condition(
        reduced(), registry.reward_family("isvr"), trials=trials, iterations=iterations, seed=seed
    )


@pytest.mark.slow
def test_conduct_reproduces_the_offline_simulation_exactly(server):
    cond = isvr_condition()
    with LocalRunner(workers=1) as runner:
        offline = runner.run(cond)
    with Client(server.url) as client:
        sync = conduct(client, cond, "reduced", workers=4)
        background = conduct(client, cond, "reduced", background=True, workers=4)
        assert client.list() == []  # the conductor deletes its sessions
    for key in ("top3_percent", "cumulative_reward", "final_entropy", "true_impact"):
        assert np.array_equal(sync.metrics[key], offline.metrics[key]), key
    assert np.array_equal(sync.actions, offline.actions)
    assert sync.summary()["top3_percent"].mean == offline.summary()["top3_percent"].mean
    t3_bg = background.summary()["top3_percent"].mean
    assert abs(t3_bg - offline.summary()["top3_percent"].mean) < 5.0


@pytest.mark.parametrize(
    "options",
    [
        ["--reward", "msvr"],
        ["--users", "stochastic", "--support", "2", "--seed", "9"],
        ["--mdp-solver", "vi", "--vi-tolerance", "0.01", "--cold-start"],  # solver knobs travel
    ],
)
def test_conduct_command_prints_what_simulate_prints(server, capsys, options):
    small = ["--trials", "6", "--iterations", "25", "--seed", "4", *options]
    assert cli_main(["simulate", *small, "--workers", "1", "--json"]) == 0
    offline = json.loads(capsys.readouterr().out)
    assert cli_main(["conduct", "--url", server.url, *small, "--workers", "3", "--json"]) == 0
    online = json.loads(capsys.readouterr().out)
    assert set(online) == set(offline)
    for key in ("top3_percent", "cumulative_reward", "final_entropy", "true_impact", "mean_value"):
        assert online[key] == offline[key], key
    assert cli_main(["conduct", "--url", server.url, *small]) == 0
    out = capsys.readouterr().out
    assert "QMDP" in out and "±" in out and "sync re-planning" in out


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--url", "http://127.0.0.1:9"], "server: cannot reach http://127.0.0.1:9"),
        (["--value-period", "5"], "--value-period: changing V(s) during a session"),
        (["--observation-accuracy", "0.9"], "--observation-accuracy: the service observes"),
    ],
)
def test_conduct_errors_are_one_line(server, capsys, extra, needle):
    argv = ["conduct", "--url", server.url, "--trials", "2", "--iterations", "3", *extra]
    assert cli_main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


def test_client_raises_typed_errors_with_the_server_message(launch, tmp_path):
    srv = launch(tmp_path / "auth.db", token=TOKEN)
    with Client(srv.url) as anonymous, pytest.raises(Unauthorized) as e:
        anonymous.list()
    assert e.value.status == 401 and "bearer token" in e.value.message
    with Client(srv.url, token=TOKEN) as c:
        sid = c.create_session("real", replan="sync")
        assert c.step(sid, [1, 2, 3]).step == 1
        with pytest.raises(RequestRejected) as e:
            c.step(sid, [1, 2, 9])
        assert e.value.status == 422 and e.value.message == (
            "observation.distance: must be in 1..3, got 9"
        )
        with pytest.raises(RequestRejected, match="reward: unknown reward"):
            c.create_session("real", reward="great")
        with pytest.raises(SessionNotFound):
            c.get("missing")
        assert c.get(sid)["steps"] == 1 and c.model(sid)["samples"] == 0
        c.delete(sid)
        with pytest.raises(SessionNotFound):
            c.step(sid, [1, 1, 1])
    with Client("http://127.0.0.1:9", timeout=2) as c, pytest.raises(ConnectionFailed):
        c.list()


def _expected_counts(acked, inflight):
    """Transitions implied by the acknowledged steps (plus the one in flight, if stored)."""
    cells = Counter()
    for (o1, a1), (o2, _) in itertools.pairwise(acked):
        cells[(a1, o1, o2)] += 1
    with_inflight = cells.copy()
    if acked and inflight is not None:
        with_inflight[(acked[-1][1], acked[-1][0], inflight)] += 1
    return cells, with_inflight


@pytest.mark.slow
def test_kill_9_loses_no_acknowledged_step(launch, tmp_path):
    db = tmp_path / "crash.db"
    srv = launch(db)
    levels = (3, 3, 3)
    space_index = np.ravel_multi_index  # flat index with the last variable fastest
    with Client(srv.url, timeout=10) as c:
        sids = [c.create_session("real", replan=m) for m in ("sync", "background") * 3]
    acked = {sid: [] for sid in sids}
    inflight = dict.fromkeys(sids)
    stop = threading.Event()

    def drive(sid, seed):
        rng = np.random.default_rng(seed)
        with Client(srv.url, timeout=10) as c:
            while not stop.is_set():
                obs = [int(x) for x in rng.integers(1, 4, size=3)]
                flat = int(space_index(tuple(o - 1 for o in obs), levels))
                inflight[sid] = flat
                try:
                    reply = c.step(sid, obs)
                except ConnectionFailed:
                    return
                acked[sid].append((flat, reply.action))
                inflight[sid] = None

    threads = [threading.Thread(target=drive, args=(s, i)) for i, s in enumerate(sids)]
    for t in threads:
        t.start()
    deadline = time.monotonic() + 20
    while min(len(v) for v in acked.values()) < 40 and time.monotonic() < deadline:
        time.sleep(0.05)
    srv.proc.send_signal(signal.SIGKILL)
    srv.proc.wait(10)
    stop.set()
    for t in threads:
        t.join(15)
    assert min(len(v) for v in acked.values()) >= 40

    again = launch(db)
    logged = sqlite3.connect(db)
    with Client(again.url) as c:
        for sid in sids:
            info, model = c.get(sid), c.model(sid)
            n = len(acked[sid])
            assert info["steps"] in (n, n + 1), (info["steps"], n)
            assert info["replay_mismatches"] == 0
            got = Counter({(a, s, s2): k for a, s, s2, k in model["cells"]})
            without, with_inflight = _expected_counts(acked[sid], inflight[sid])
            assert got == (without if info["steps"] == n else with_inflight)
            rows = logged.execute(
                "SELECT state, action FROM steps WHERE session=? ORDER BY step", (sid,)
            ).fetchall()
            assert [tuple(r) for r in rows[:n]] == acked[sid]
    logged.close()


def _wait_idle(client, sid, timeout=10.0):
    deadline = time.monotonic() + timeout
    while client.get(sid)["replanning"]:
        assert time.monotonic() < deadline
        time.sleep(0.02)


@pytest.mark.slow
def test_clean_restart_restores_counts_policy_and_next_action(launch, tmp_path):
    db = tmp_path / "restart.db"
    srv = launch(db)
    rng = np.random.default_rng(7)
    observations = [[int(x) for x in rng.integers(1, 4, size=3)] for _ in range(60)]
    with Client(srv.url) as c:
        sync = c.create_session("real", replan="sync", replan_every=2)
        bg = c.create_session("real", replan="background")
        gone = c.create_session("real")
        for o in observations:
            c.step(sync, o)
            c.step(bg, o)
        c.delete(gone)
        _wait_idle(c, bg)
        before = {sid: (c.get(sid), c.model(sid)) for sid in (sync, bg)}
    assert srv.stop(signal.SIGTERM) == 0

    # The next action the sync session must give: an in-process twin fed the same states.
    ref = SessionService(Store(tmp_path / "ref.db"))
    twin = ref.create({"scenario": "real", "replan": "sync", "replan_every": 2})
    for o in observations:
        ref.step(twin, o)
    expected_sync = ref.step(twin, [2, 3, 1])
    ref.close()

    again = launch(db)
    with Client(again.url) as c:
        for sid, (info, model) in before.items():
            now = c.get(sid)
            for key in ("steps", "samples", "policy_version", "policy_digest", "top3_share"):
                assert now[key] == info[key], key
            assert c.model(sid) == model
        with pytest.raises(SessionNotFound):
            c.get(gone)
        reply = c.step(sync, [2, 3, 1])
        assert (reply.action, reply.reward, reply.policy_version) == (
            expected_sync.action,
            expected_sync.reward,
            expected_sync.policy_version,
        )
        # Background: same policy digest (above) means the same next action; check it
        # against a second, in-process restore of the same store.
        assert again.stop(signal.SIGTERM) == 0
    other = SessionService(Store(db))
    other.restore()
    expected_bg = other.step(bg, [3, 3, 3])
    other.close()
    assert expected_bg.step == 61 and expected_bg.policy_version == before[bg][0]["policy_version"]


@pytest.mark.parametrize(
    "options",
    [
        ["--reward", "beb", "--param", "beta_v=10", "--forgetting", "0.9"],
        ["--reward", "psrl", "--param", "pseudo-count=0.01"],
    ],
)
def test_conduct_reproduces_simulate_for_exploration_strategies(server, capsys, options):
    small = ["--trials", "20", "--iterations", "30", "--seed", "5", *options]
    assert cli_main(["simulate", *small, "--workers", "1", "--json"]) == 0
    offline = json.loads(capsys.readouterr().out)
    argv = ["conduct", "--url", server.url, *small, "--workers", "4", "--json"]
    assert cli_main(argv) == 0
    online = json.loads(capsys.readouterr().out)
    assert set(online) == set(offline) and online["reward_params"] == offline["reward_params"]
    for key in ("top3_percent", "cumulative_reward", "final_entropy", "true_impact", "mean_value"):
        assert online[key] == offline[key], key


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--reward", "oracle"], "reward: oracle plans on the users' true dynamics"),
        (["--reward", "beb", "--param", "beta=2"], "beta: unknown parameter for beb"),
        (["--scenario", "chain"], "scenario: 'chain' is a benchmark MDP"),
    ],
)
def test_conduct_rejects_what_the_service_cannot_run(server, capsys, extra, needle):
    argv = ["conduct", "--url", server.url, "--trials", "2", "--iterations", "3", *extra]
    assert cli_main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


RESUMED = {
    "psrl-sync": {"reward": "psrl", "replan": "sync", "replan_every": 2, "seed": 21},
    "psrl-background": {"reward": "psrl", "replan": "background", "seed": 22},
    "beb-sync": {"reward": "beb", "replan": "sync", "forgetting": 0.8, "params": {"beta_v": 10}},
    "beb-background": {
        "reward": "beb",
        "replan": "background",
        "forgetting": 0.9,
        "forgetting_mode": "global",
    },
}


def test_strategy_sessions_resume_exactly_after_a_restart(launch, tmp_path):
    db = tmp_path / "strategies.db"
    srv = launch(db)
    rng = np.random.default_rng(8)
    seen = [[int(x) for x in rng.integers(1, 4, size=3)] for _ in range(40)]
    later = [[int(x) for x in rng.integers(1, 4, size=3)] for _ in range(6)]
    with Client(srv.url) as c:
        ids = {name: c.create_session("real", **cfg) for name, cfg in RESUMED.items()}
        for o in seen:
            for sid in ids.values():
                c.step(sid, o)
        for sid in ids.values():
            _wait_idle(c, sid)
        before = {sid: (c.get(sid), c.model(sid)) for sid in ids.values()}
    assert srv.stop(signal.SIGTERM) == 0
    src, dst = sqlite3.connect(db), sqlite3.connect(tmp_path / "copy.db")
    src.backup(dst)
    src.close()
    dst.close()

    # Uninterrupted references: sync sessions fed everything from scratch in-process (their
    # random streams come from the seed); background ones restored from a copy, in lockstep.
    twins = SessionService(Store(tmp_path / "twins.db"))
    twin = {
        name: twins.create({"scenario": "real", **RESUMED[name]})
        for name in RESUMED
        if "sync" in name
    }
    for o in seen:
        for t in twin.values():
            twins.step(t, o)
    restored = SessionService(Store(tmp_path / "copy.db"))
    assert restored.restore() == len(ids)

    again = launch(db)
    try:
        with Client(again.url) as c:
            for sid, (info, model) in before.items():
                now = c.get(sid)
                for key in (
                    "steps",
                    "policy_version",
                    "policy_digest",
                    "reward_params",
                    "learning",
                ):
                    assert now[key] == info[key], key
                assert now["replay_mismatches"] == 0 and c.model(sid) == model
            for o in later:
                for name, sid in ids.items():
                    reply = c.step(sid, o)
                    ref = twins.step(twin[name], o) if name in twin else restored.step(sid, o)
                    assert (reply.action, reply.reward, reply.policy_version) == (
                        ref.action,
                        ref.reward,
                        ref.policy_version,
                    ), name
                    _wait_idle(c, sid)
                    assert restored.wait_idle(10)
    finally:
        twins.close()
        restored.close()


# ------------------------------------------------- token servers, docs, names and files
def test_a_token_server_answers_health_and_docs_without_it_and_reads_curl_bodies(launch, tmp_path):
    srv = launch(tmp_path / "tok.db", token=TOKEN)
    auth = {"Authorization": f"Bearer {TOKEN}"}
    with httpx.Client(base_url=srv.url, timeout=10) as h:
        r = h.get("/v1/health")  # a liveness probe has no token
        assert r.status_code == 200 and r.json() == {"status": "ok"}
        for method, path in (
            ("GET", "/v1/sessions"),
            ("POST", "/v1/sessions"),
            ("GET", "/v1/sessions/x"),
            ("DELETE", "/v1/sessions/x"),
        ):
            r = h.request(method, path)
            assert r.status_code == 401, (method, path)
            assert r.json() == {"detail": "authorization: missing or invalid bearer token"}
        for page, assets in (
            ("/docs", ("swagger-ui-bundle.js", "swagger-ui.css")),
            ("/redoc", ("redoc.standalone.js",)),
        ):
            html = h.get(page).text
            assert "https://" not in html and "http://" not in html
            for name in (*assets, "favicon.png"):
                assert f'"/static/docs/{name}"' in html
                r = h.get(f"/static/docs/{name}")
                assert r.status_code == 200 and len(r.content) > 500, name
        assert h.get("/openapi.json").json()["components"]["securitySchemes"]["bearer"][
            "scheme"
        ] == ("bearer")
        # curl -d '{...}' declares a form: read as JSON all the same
        form = {**auth, "Content-Type": "application/x-www-form-urlencoded"}
        r = h.post(
            "/v1/sessions", content=b'{"scenario": "reduced", "replan": "sync"}', headers=form
        )
        assert r.status_code == 201, r.text
        sid = r.json()["id"]
        r = h.post(
            f"/v1/sessions/{sid}/step",
            content=b'{"observation": {"volume": 2, "satisfaction": 1}}',
            headers=form,
        )
        assert r.status_code == 200 and r.json()["step"] == 1, r.text
        r = h.post(f"/v1/sessions/{sid}/step", content=b"observation=1,2", headers=form)
        assert r.status_code == 415
        assert r.json() == {"detail": "body: send a JSON object (Content-Type: application/json)"}
        assert h.get(f"/v1/sessions/{sid}", headers=auth).json()["last_observation"] == [1, 2]
    assert not any("Traceback" in line for line in srv.stderr), "".join(srv.stderr)


SCENARIO_TOML = """
name = "my-robot"
actions = ["greet", "joke", "wait"]

[variables]
mood = 3
energy = 2

[[values]]
expression = "10*mood + 5*energy"
"""


def test_create_session_from_a_scenario_file(server, tmp_path):
    path = tmp_path / "my-robot.toml"
    path.write_text(SCENARIO_TOML, encoding="utf-8")
    with Client(server.url) as c:
        for spec in (str(path), path):
            sid = c.create_session(spec, replan="sync", seed=3)
            info = c.get(sid)
            assert info["scenario"] == "my-robot" and info["variables"] == {"mood": 3, "energy": 2}
            assert info["actions"] == ["greet", "joke", "wait"] and info["n_states"] == 6
            # V(s) = 10*mood + 5*energy over (1,1), (1,2), (2,1), ..., (3,2)
            assert info["values"]["functions"] == [[15.0, 20.0, 25.0, 30.0, 35.0, 40.0]]
            by_name = c.step(sid, {"energy": 2, "mood": 1})
            assert by_name.step == 1 and by_name.action_name in info["actions"]
            assert c.step(sid, [3, 1]).step == 2
            assert c.get(sid)["last_observation"] == [3, 1] and c.model(sid)["cells"][0][1:] == [
                1, 4, 1
            ]  # fmt: skip
            c.delete(sid)


def test_a_bad_scenario_file_is_refused_before_any_request(tmp_path):
    sent = []
    transport = httpx.MockTransport(lambda request: sent.append(request) or httpx.Response(500))
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n", encoding="utf-8")
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("actions = []\n[variables]\nmood = 3\n", encoding="utf-8")
    with Client("http://127.0.0.1:9", transport=transport) as c:
        for spec, message in (
            (tmp_path / "missing.toml", f"scenario: file not found: {tmp_path / 'missing.toml'}"),
            (
                str(tmp_path / "missing.toml"),
                f"scenario: file not found: {tmp_path / 'missing.toml'}",
            ),
            (tmp_path, f"scenario: cannot read {tmp_path}: Is a directory"),
            (bad, f"scenario: {bad}: invalid TOML: Invalid value (at line 1, column 8)"),
            (wrong, "scenario: wrong.toml.actions: must be a non-empty list of action names"),
        ):
            with pytest.raises(ValidationError) as e:
                c.create_session(spec)
            assert str(e.value) == message and e.value.field == "scenario"
        assert sent == []
        # a name that is neither built in nor a file is the server's to judge
        with pytest.raises(ServerError):
            c.create_session("moon")
        assert json.loads(sent[0].content)["scenario"] == "moon"

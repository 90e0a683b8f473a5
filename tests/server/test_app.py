import os
import subprocess
import sys

import pytest
from fastapi.testclient import TestClient

from apomdp.cli.server_cmds import serve_main
from apomdp.server.app import check_exposure, create_app, describe_validation, is_loopback
from apomdp.server.service import SessionService
from apomdp.server.store import Store, StoreError

from .conftest import ROOT

TOKEN = "s3cret-token"


@pytest.fixture
def service(tmp_path):
    svc = SessionService(Store(tmp_path / "s.db"))
    yield svc
    svc.close(timeout=5)


@pytest.fixture
def http(service):
    return TestClient(create_app(service, max_body=4096))


def new_session(http, **body):
    r = http.post("/v1/sessions", json={"scenario": "real", "replan": "sync", **body})
    assert r.status_code == 201, r.text
    return r.json()["id"]


def state_of(http, service, sid):
    return (
        http.get(f"/v1/sessions/{sid}").json(),
        http.get(f"/v1/sessions/{sid}/model").json(),
        len(service.store.load(sid).steps),
    )


def test_create_step_get_model_list_delete(http):
    sid = new_session(http)
    r = http.post(f"/v1/sessions/{sid}/step", json={"observation": [1, 2, 2]})
    assert r.status_code == 200
    body = r.json()
    assert set(body) == {
        "action",
        "action_name",
        "step",
        "policy_version",
        "reward",
        "mean_entropy",
    }
    assert body["step"] == 1 and body["action_name"] == "ask_question"
    http.post(f"/v1/sessions/{sid}/step", json={"observation": [2, 2, 2]})
    info = http.get(f"/v1/sessions/{sid}").json()
    assert info["steps"] == 2 and info["samples"] == 1 and info["config"]["replan"] == "sync"
    assert info["top3_share"] == 0.0 and info["policy_version"] == 2 and info["mean_entropy"] > 0
    model = http.get(f"/v1/sessions/{sid}/model").json()
    assert model["cells"] == [[0, 4, 13, 1]] and model["n_states"] == 27 and model["prior"] == 0.001
    assert [s["id"] for s in http.get("/v1/sessions").json()["sessions"]] == [sid]
    assert http.delete(f"/v1/sessions/{sid}").status_code == 204
    assert http.get(f"/v1/sessions/{sid}").status_code == 404
    assert http.get("/v1/health").json() == {"status": "ok"}


BAD_STEPS = [
    ({"observation": [1, 2]}, 422, "observation: expected 3 levels"),
    ({"observation": [1, 2, 2, 1]}, 422, "observation: expected 3 levels"),
    ({"observation": [1, 2, 4]}, 422, "observation.distance: must be in 1..3, got 4"),
    ({"observation": [0, 2, 2]}, 422, "observation.satisfaction: must be in 1..3, got 0"),
    ({"observation": [1, True, 2]}, 422, "observation[1]: must be an integer, got true"),
    ({"observation": [1, 2.0, 2]}, 422, "observation[1]: must be an integer, got 2.0"),
    ({"observation": [1, "2", 2]}, 422, "observation[1]: must be an integer"),
    ({"observation": [1, None, 2]}, 422, "observation[1]: must be an integer"),
    ({"observation": "1 2 2"}, 422, "observation: must be a list"),
    ({"observation": [1, 2, 2], "mood": "happy"}, 422, "mood: unknown field"),
    ({}, 422, "observation: required field missing"),
    ([1, 2, 2], 422, "body: must be a JSON object"),
]


@pytest.mark.parametrize(("body", "status", "detail"), BAD_STEPS)
def test_bad_steps_are_rejected_and_change_nothing(http, service, body, status, detail):
    sid = new_session(http)
    for o in ([1, 1, 1], [2, 3, 1], [3, 3, 3]):
        assert http.post(f"/v1/sessions/{sid}/step", json={"observation": o}).status_code == 200
    before = state_of(http, service, sid)
    r = http.post(f"/v1/sessions/{sid}/step", json=body)
    assert r.status_code == status
    assert r.json()["detail"].startswith(detail), r.json()
    assert "\n" not in r.json()["detail"]
    assert state_of(http, service, sid) == before


@pytest.mark.parametrize(
    ("raw", "headers", "status", "detail"),
    [
        (b'{"observation": [1, 2', {"content-type": "application/json"}, 400, "body: malformed"),
        (b"", {"content-type": "application/json"}, 422, "body: required"),
        (b'{"observation": [' + b"1, " * 3000 + b"1]}", {}, 413, "body: larger than"),
    ],
)
def test_malformed_and_oversized_bodies(http, service, raw, headers, status, detail):
    sid = new_session(http)
    http.post(f"/v1/sessions/{sid}/step", json={"observation": [1, 1, 1]})
    before = state_of(http, service, sid)
    r = http.post(f"/v1/sessions/{sid}/step", content=raw, headers=headers)
    assert r.status_code == status and r.json()["detail"].startswith(detail), r.text
    assert state_of(http, service, sid) == before


def test_oversized_chunked_body_is_413(http, service):
    sid = new_session(http)

    def chunks():
        yield b'{"observation": ['
        for _ in range(2000):
            yield b"1, "
        yield b"1]}"

    r = http.post(
        f"/v1/sessions/{sid}/step", content=chunks(), headers={"content-type": "application/json"}
    )
    assert r.status_code == 413 and r.json()["detail"].startswith("body: larger than")
    assert state_of(http, service, sid)[2] == 0


def test_unknown_sessions_are_404(http):
    for method, path, body in [
        ("POST", "/v1/sessions/nope/step", {"observation": [1, 1, 1]}),
        ("GET", "/v1/sessions/nope", None),
        ("GET", "/v1/sessions/nope/model", None),
        ("DELETE", "/v1/sessions/nope", None),
    ]:
        r = http.request(method, path, json=body)
        assert r.status_code == 404 and r.json() == {"detail": "session: no session 'nope'"}


@pytest.mark.parametrize(
    ("body", "detail"),
    [
        ({"scenario": "moon"}, "scenario: unknown scenario 'moon'"),
        ({"scenario": 7}, "scenario: must be a scenario name or a scenario object"),
        ({"scenario": "real", "speed": 1}, "speed: unknown field"),
        ({"scenario": "real", "replan_every": -2}, "replan_every: must be an integer >= 0, got -2"),
        ({"scenario": "real", "replan_every": 2.5}, "replan_every: must be an integer"),
        (
            {"scenario": "real", "replan": "later"},
            "replan: unknown re-planning mode 'later' (choose from background, sync)",
        ),
        ({"scenario": "real", "reward": "best"}, "reward: unknown reward 'best'"),
        ({"scenario": "real", "solver": "oracle"}, "solver: unknown solver 'oracle'"),
        ({"scenario": "real", "values": 3}, "values: must be an expression, a list"),
        ({"scenario": "real", "values": [1, 2]}, "values: must have 27 numbers"),
        ({"scenario": "real", "values": [1, "x"]}, "values[1]: must be a number"),
        ({"scenario": "real", "values": "2*mood"}, "values: unknown variable 'mood'"),
        ({"scenario": "real", "values": {"functions": [[1]], "w": [1]}}, "values.w: unknown"),
        ({"scenario": "real", "discount": 1}, "discount: must be a number in [0, 1), got 1"),
        ({"scenario": "real", "seed": True}, "seed: must be an integer, got true"),
        ({"scenario": {"variables": {"a": 2}, "actions": []}}, "scenario.actions: must be"),
        ({"scenario": "full"}, "scenario: has 243 states"),
    ],
)
def test_bad_session_requests_name_the_field(tmp_path, body, detail):
    svc = SessionService(Store(tmp_path / "s.db"), max_states=100)
    http = TestClient(create_app(svc))
    r = http.post("/v1/sessions", json=body)
    assert r.status_code == 422 and r.json()["detail"].startswith(detail), r.json()
    assert svc.store.session_ids() == []
    svc.close()


def test_bearer_token(service):
    http = TestClient(create_app(service, token=TOKEN))
    ok = {"Authorization": f"Bearer {TOKEN}"}
    for headers in ({}, {"Authorization": "Bearer nope"}, {"Authorization": f"Basic {TOKEN}"}):
        r = http.get("/v1/sessions", headers=headers)
        assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
        assert r.json()["detail"] == "authorization: missing or invalid bearer token"
    r = http.post("/v1/sessions", json={"scenario": "real"})
    assert r.status_code == 401 and service.store.session_ids() == []
    assert http.get("/openapi.json").status_code == 401
    assert http.get("/v1/sessions", headers=ok).status_code == 200
    r = http.post("/v1/sessions", json={"scenario": "real"}, headers=ok)
    assert r.status_code == 201
    no_auth = TestClient(create_app(service))
    assert no_auth.get("/v1/sessions").status_code == 200


def test_store_failures_are_503(http, service, monkeypatch):
    sid = new_session(http)

    def broken(*a, **k):
        raise StoreError("db: cannot record the step: disk full")

    monkeypatch.setattr(service.store, "append_step", broken)
    r = http.post(f"/v1/sessions/{sid}/step", json={"observation": [1, 1, 1]})
    assert r.status_code == 503 and r.json()["detail"] == "db: cannot record the step: disk full"


def test_openapi_documents_every_model(http):
    spec = http.get("/openapi.json").json()
    schemas = spec["components"]["schemas"]
    for name in (
        "CreateSessionRequest",
        "CreatedResponse",
        "StepRequest",
        "StepResponse",
        "SessionResponse",
        "SessionListResponse",
        "ModelResponse",
        "ErrorResponse",
        "ValueTablesModel",
    ):
        assert name in schemas, name
    step = spec["paths"]["/v1/sessions/{session_id}/step"]["post"]
    assert step["responses"]["200"]["content"]["application/json"]["schema"]["$ref"].endswith(
        "StepResponse"
    )
    assert "404" in step["responses"] and "422" in step["responses"]
    assert set(spec["paths"]) >= {"/v1/sessions", "/v1/sessions/{session_id}"}


def test_describe_validation_edge_cases():
    assert describe_validation([]) == (422, "body: invalid request")
    status, text = describe_validation(
        [{"type": "json_invalid", "loc": ("body", 3), "ctx": {"error": "Expecting value"}}]
    )
    assert status == 400 and text == "body: malformed JSON (Expecting value at position 3)"
    assert describe_validation([{"type": "missing", "loc": ("path", "id")}])[1] == (
        "path.id: required field missing"
    )


def test_loopback_rules():
    for host in ("127.0.0.1", "127.5.5.5", "::1", "localhost"):
        assert is_loopback(host)
        check_exposure(host, None)
    for host in ("0.0.0.0", "::", "192.168.1.20", "example.org"):
        assert not is_loopback(host)
        with pytest.raises(Exception, match="host: refusing to serve"):
            check_exposure(host, None)
        check_exposure(host, TOKEN)


def test_non_loopback_without_token_is_refused_with_exit_2(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "APOMDP_TOKEN"}
    cmd = [sys.executable, "-m", "apomdp.server", "--host", "0.0.0.0", "--port", "0"]
    r = subprocess.run(
        [*cmd, "--db", str(tmp_path / "s.db")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "host: refusing to serve on 0.0.0.0" in r.stderr
    assert not (tmp_path / "s.db").exists()  # refused before touching anything


def test_serve_option_errors_are_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        serve_main(["--port", "99999"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and "--port: must be an integer" in err
    assert serve_main(["--host", "10.1.2.3", "--db", str(tmp_path / "x.db")]) == 2
    err = capsys.readouterr().err
    assert err == (
        "apomdp serve: error: host: refusing to serve on 10.1.2.3 (not a loopback address) "
        "without a token; pass --token or set APOMDP_TOKEN\n"
    )


def test_the_token_can_come_from_the_environment(monkeypatch):
    import argparse

    from apomdp.cli.server_cmds import _token

    monkeypatch.setenv("APOMDP_TOKEN", "from-env")
    assert _token(argparse.Namespace(token=None)) == "from-env"
    assert _token(argparse.Namespace(token="flag")) == "flag"
    monkeypatch.setenv("APOMDP_TOKEN", "")
    assert _token(argparse.Namespace(token=None)) is None

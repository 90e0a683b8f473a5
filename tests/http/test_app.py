import os
import subprocess
import sys
import threading

import pytest
from fastapi.testclient import TestClient

from apomdp.cli.server_cmds import serve_main
from apomdp.http.app import create_app
from apomdp.http.serving import check_exposure, is_loopback
from apomdp.http.validation import describe_validation
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store, StoreError
from tests.conftest import ROOT

TOKEN = "s3cret-token"


@pytest.fixture
def http(service):
    return TestClient(create_app(service, max_body=4096), base_url="http://localhost")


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
        "complete",
        "explanation",
    }
    assert body["step"] == 1 and body["action_name"] == "ask_question"
    why = body["explanation"]
    assert why["suggested_action_name"] == "ask_question" and why["override"] is False
    assert why["top"][0]["action_name"] == "ask_question" and body["complete"] is False
    http.post(f"/v1/sessions/{sid}/step", json={"observation": [2, 2, 2]})
    info = http.get(f"/v1/sessions/{sid}").json()
    assert info["steps"] == 2 and info["samples"] == 1 and info["config"]["replan"] == "sync"
    assert info["top3_share"] == 0.0 and info["policy_version"] == 2 and info["mean_entropy"] > 0
    model = http.get(f"/v1/sessions/{sid}/model").json()
    assert model["cells"] == [[0, 4, 13, 1]] and model["n_states"] == 27 and model["prior"] == 0.001
    (line,) = http.get("/v1/sessions").json()["sessions"]
    # The list line has what the dashboard shows, equal to the full status's fields.
    shown = ("reward", "steps", "policy_version", "last_action", "mean_entropy", "top3_share")
    assert line["id"] == sid and {k: line[k] for k in shown} == {k: info[k] for k in shown}
    assert line["last_action_name"] == info["actions"][info["last_action"]]
    assert info["last_action_name"] == line["last_action_name"]
    assert http.delete(f"/v1/sessions/{sid}").status_code == 204
    assert http.get(f"/v1/sessions/{sid}").status_code == 404
    assert http.get("/v1/health").json() == {"status": "ok"}


NOT_A_LEVEL = "must be an integer level or a label (a string)"
BAD_STEPS = [
    ({"observation": [1, 2]}, 422, "observation: expected 3 levels"),
    ({"observation": [1, 2, 2, 1]}, 422, "observation: expected 3 levels"),
    ({"observation": [1, 2, 4]}, 422, "observation.distance: must be in 1..3, got 4"),
    ({"observation": [0, 2, 2]}, 422, "observation.satisfaction: must be in 1..3, got 0"),
    ({"observation": [1, True, 2]}, 422, f"observation[1]: {NOT_A_LEVEL}, got true"),
    ({"observation": [1, 2.0, 2]}, 422, f"observation[1]: {NOT_A_LEVEL}, got 2.0"),
    ({"observation": [1, "2", 2]}, 422, "observation.volume: must be an integer, got '2'"),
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
    http = TestClient(create_app(svc), base_url="http://localhost")
    r = http.post("/v1/sessions", json=body)
    assert r.status_code == 422 and r.json()["detail"].startswith(detail), r.json()
    assert svc.store.session_ids() == []
    svc.close()


def test_bearer_token(service):
    http = TestClient(create_app(service, token=TOKEN), base_url="http://localhost")
    ok = {"Authorization": f"Bearer {TOKEN}"}
    for headers in ({}, {"Authorization": "Bearer nope"}, {"Authorization": f"Basic {TOKEN}"}):
        r = http.get("/v1/sessions", headers=headers)
        assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
        assert r.json()["detail"] == "authorization: missing or invalid bearer token"
    r = http.post("/v1/sessions", json={"scenario": "real"})
    assert r.status_code == 401 and service.store.session_ids() == []
    # the schema, the docs pages and the health probe hold no session data: no token needed
    assert http.get("/openapi.json").status_code == 200
    assert http.get("/v1/health").json() == {"status": "ok"}
    assert http.get("/v1/sessions", headers=ok).status_code == 200
    r = http.post("/v1/sessions", json={"scenario": "real"}, headers=ok)
    assert r.status_code == 201
    no_auth = TestClient(create_app(service), base_url="http://localhost")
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
        "without a token; pass --token or --token-file, or set APOMDP_TOKEN\n"
    )


def test_the_token_can_come_from_the_environment(monkeypatch):
    import argparse

    from apomdp.cli.tokens import token_of

    monkeypatch.setenv("APOMDP_TOKEN", "from-env")
    assert token_of(argparse.Namespace(token=None)) == "from-env"
    assert token_of(argparse.Namespace(token="flag")) == "flag"
    monkeypatch.setenv("APOMDP_TOKEN", "")
    assert token_of(argparse.Namespace(token=None)) is None


# ------------------------------------------------------ documented errors and tags
_BODY = {"400", "401", "404", "409", "413", "415", "422", "503"}
_BARE = {"401", "404", "409", "413", "415", "503"}
#: (path, method) -> operation id, tag, and the statuses it documents (each it can answer).
OPERATIONS = {
    ("/v1/sessions", "post"): (
        "createSession", "sessions", {"201", "400", "401", "409", "413", "415", "422", "429", "503"}
    ),
    ("/v1/sessions", "get"): ("listSessions", "sessions", {"200", "401", "503"}),
    ("/v1/sessions/{session_id}/step", "post"): (
        "step", "steps", {"200", "400", "401", "404", "409", "413", "415", "422", "503"}
    ),
    ("/v1/sessions/{session_id}", "get"): ("getSession", "sessions", {"200", "401", "404", "503"}),
    ("/v1/sessions/{session_id}/model", "get"): ("getModel", "model", {"200", "401", "404", "503"}),
    ("/v1/sessions/{session_id}/history", "get"): (
        "getHistory", "sessions", {"200", "401", "404", "422", "503"}
    ),
    ("/v1/sessions/{session_id}", "delete"): (
        "deleteSession", "sessions", {"204", "401", "404", "409", "503"}
    ),
    ("/v1/populations/{name}", "get"): (
        "getPopulation", "populations", {"200", "401", "404", "422", "503"}
    ),
    ("/v1/health", "get"): ("health", "health", {"200", "503"}),
    ("/v1/sessions/{session_id}/events", "get"): (
        "getEvents", "operator", {"200", "401", "404", "503"}
    ),
    **{
        ("/v1/sessions/{session_id}/" + path, "post"): (op, "operator", {"200", *codes})
        for path, op, codes in (
            ("annotations", "annotate", _BODY), ("pause", "pause", _BARE),
            ("resume", "resume", _BARE), ("override", "override", _BODY),
            ("override/cancel", "cancelOverride", _BARE), ("undo", "undo", _BARE),
            ("exclude", "exclude", _BODY), ("include", "include", _BARE),
            ("finish", "finish", _BODY),
        )
    },
    ("/v1/studies", "post"): (
        "createStudy", "studies", {"201", "400", "401", "409", "413", "415", "422", "503"}
    ),
    ("/v1/studies", "get"): ("listStudies", "studies", {"200", "401", "503"}),
    ("/v1/studies/{name}", "get"): ("getStudy", "studies", {"200", "401", "404", "503"}),
    ("/v1/studies/{name}/participants", "post"): (
        "enrol", "studies", {"201", "400", "401", "404", "409", "413", "415", "422", "503"}
    ),
    ("/v1/studies/{name}/participants/{participant}", "get"): (
        "getParticipant", "studies", {"200", "401", "404", "503"}
    ),
    ("/v1/studies/{name}/close", "post"): (
        "closeStudy", "studies", {"200", "401", "404", "409", "503"}
    ),
    ("/v1/studies/{name}/answers", "post"): (
        "importAnswers", "studies", {"200", "400", "401", "404", "413", "415", "422", "503"}
    ),
    ("/v1/studies/{name}/export", "get"): (
        "exportStudy", "studies", {"200", "401", "404", "503"}
    ),
}  # fmt: skip


def test_each_operation_documents_exactly_its_errors_with_examples(http):
    spec = http.get("/openapi.json").json()
    tags = ["sessions", "steps", "model", "operator", "studies", "populations", "health"]
    assert [t["name"] for t in spec["tags"]] == tags
    assert all(len(t["description"]) > 20 for t in spec["tags"])
    found = {(p, m): op for p, ops in spec["paths"].items() for m, op in ops.items()}
    assert set(found) == set(OPERATIONS)
    for key, (op_id, tag, statuses) in OPERATIONS.items():
        op = found[key]
        assert op["operationId"] == op_id and op["tags"] == [tag], key
        assert set(op["responses"]) == statuses, (op_id, sorted(op["responses"]))
        for status, response in op["responses"].items():
            if int(status) < 400:
                continue
            body = response["content"]["application/json"]
            assert body["schema"] == {"$ref": "#/components/schemas/ErrorResponse"}, op_id
            examples = [e["value"] for e in body["examples"].values()]
            assert examples, (op_id, status)
            for value in examples:
                assert set(value) == {"detail"} and ": " in value["detail"], (op_id, value)
    # FastAPI's own validation-error body is neither answered nor documented
    assert "HTTPValidationError" not in spec["components"]["schemas"]
    health = found[("/v1/health", "get")]["responses"]["503"]["content"]["application/json"]
    assert "(" not in str(health["examples"])  # no session counts


def test_the_documented_error_examples_are_what_the_service_answers(http, service):
    """The examples of 401, 404, 413, 415 and 422 (step) are real answers."""
    spec = http.get("/openapi.json").json()
    step = spec["paths"]["/v1/sessions/{session_id}/step"]["post"]["responses"]
    examples = {
        status: {
            e["value"]["detail"] for e in r["content"]["application/json"]["examples"].values()
        }
        for status, r in step.items()
        if int(status) >= 400
    }
    sid = new_session(http)
    url = f"/v1/sessions/{sid}/step"
    answers = {
        http.post(url, json={"observation": o}).json()["detail"]
        for o in (
            {"satisfaction": 2, "volume": 7, "distance": 1},
            {"satisfaction": 2, "distance": 1},
            {"satisfaction": 2, "volume": 1, "distance": 1, "colour": 1},
            [1, 2],
        )
    }
    assert http.post(url, json={"observation": [1, 1, 1]}, headers={"Idempotency-Key": "k-1"})
    for o, key in (([2, 1, 1], "k-1"), ([1, 1, 1], "a b")):  # the request keys' errors
        answers.add(http.post(url, json={"observation": o}, headers={"Idempotency-Key": key})
                    .json()["detail"])  # fmt: skip
    assert answers == examples["422"]
    assert http.post(url, content=b"volume=2", headers={"content-type": "text/plain"}).json() == {
        "detail": next(iter(examples["415"]))
    }
    guarded = TestClient(create_app(service, token=TOKEN), base_url="http://localhost")
    assert guarded.post(url, json={"observation": [1, 1, 1]}).json()["detail"] in examples["401"]


# ------------------------------------------------------------- steps by name
def test_a_step_by_name_is_the_same_step_as_by_position(http, service):
    by_list = new_session(http, seed=7)
    by_name = new_session(http, seed=7)
    variables = http.get(f"/v1/sessions/{by_name}").json()["variables"]
    assert variables == {"satisfaction": 3, "volume": 3, "distance": 3}  # the scenario's order
    replies = []
    for levels in ([1, 2, 2], [2, 2, 3], [3, 1, 1], [3, 3, 2]):
        named = dict(reversed(list(zip(variables, levels, strict=True))))  # any order
        a = http.post(f"/v1/sessions/{by_list}/step", json={"observation": levels})
        b = http.post(f"/v1/sessions/{by_name}/step", json={"observation": named})
        assert a.status_code == b.status_code == 200, b.text
        assert a.json() == b.json()
        replies.append(b.json())
    assert [r["step"] for r in replies] == [1, 2, 3, 4]
    assert replies[0]["action_name"] == "ask_question"
    a_info, a_model, a_rows = state_of(http, service, by_list)
    b_info, b_model, b_rows = state_of(http, service, by_name)
    assert b_info["last_observation"] == [3, 3, 2] == a_info["last_observation"]
    assert b_info["steps"] == 4 and b_rows == a_rows == 4
    # (1,2,2) is state 4, (2,2,3) is 9 + 3 + 2 = 14, (3,1,1) is 18, (3,3,2) is 25
    cells = sorted(tuple(c[1:3]) for c in b_model["cells"])
    assert cells == [(4, 14), (14, 18), (18, 25)] and b_model["cells"] == a_model["cells"]


KNOWN = "(variables: satisfaction, volume, distance)"


@pytest.mark.parametrize(
    ("observation", "detail"),
    [
        (
            {"satisfaction": 2, "distance": 1},
            f"observation.volume: required variable missing {KNOWN}",
        ),
        (
            {"satisfaction": 2, "volume": 1, "distance": 1, "colour": 2},
            f"observation.colour: unknown variable {KNOWN}",
        ),
        (
            {"satisfaction": 2, "volume": 7, "distance": 1},
            "observation.volume: must be in 1..3, got 7",
        ),
        (
            {"satisfaction": 2, "volume": "2", "distance": 1},
            "observation.volume: must be an integer, got '2'",
        ),
        (
            {"satisfaction": 2, "volume": True, "distance": 1},
            f"observation.volume: {NOT_A_LEVEL}, got true",
        ),
        ({}, f"observation.satisfaction: required variable missing {KNOWN}"),
        ("high", "observation: must be a list of levels or an object of variable = level"),
    ],
)
def test_bad_steps_by_name_are_422_and_learn_nothing(http, service, observation, detail):
    sid = new_session(http)
    for o in ({"satisfaction": 1, "volume": 1, "distance": 1}, [2, 3, 1]):
        assert http.post(f"/v1/sessions/{sid}/step", json={"observation": o}).status_code == 200
    before = state_of(http, service, sid)
    r = http.post(f"/v1/sessions/{sid}/step", json={"observation": observation})
    assert r.status_code == 422 and r.json() == {"detail": detail}
    assert state_of(http, service, sid) == before
    assert before[0]["steps"] == 2


# ------------------------------------------------------ bodies not declared as JSON
@pytest.mark.parametrize(
    "headers",
    [
        {"content-type": "application/x-www-form-urlencoded"},  # curl -d
        {"content-type": "text/plain; charset=utf-8"},
        {},  # no Content-Type at all
    ],
    ids=["form", "text", "none"],
)
def test_a_json_body_is_read_whatever_its_content_type(http, service, headers):
    r = http.post(
        "/v1/sessions", content=b'{"scenario": "real", "replan": "sync"}', headers=headers
    )
    assert r.status_code == 201, r.text
    sid = r.json()["id"]
    assert service.get(sid).config["replan"] == "sync"
    r = http.post(
        f"/v1/sessions/{sid}/step", content=b'{"observation": [1, 2, 2]}', headers=headers
    )
    assert (
        r.status_code == 200 and r.json()["step"] == 1 and r.json()["action_name"] == "ask_question"
    )
    # what is JSON but wrong is refused with the usual message
    r = http.post(f"/v1/sessions/{sid}/step", content=b'{"observation": [1, 2]}', headers=headers)
    assert r.status_code == 422 and r.json()["detail"].startswith("observation: expected 3 levels")
    assert state_of(http, service, sid)[2] == 1


@pytest.mark.parametrize(
    ("raw", "headers"),
    [
        (b"observation=1,2,2", {"content-type": "application/x-www-form-urlencoded"}),
        (b'{"observation": [1, 2', {"content-type": "text/plain"}),
        (b"\xff\xfe{", {}),
        (b"[" * 4000, {}),
        (b'--x\r\nContent-Disposition: form-data; name="o"\r\n\r\n1\r\n--x--\r\n',
         {"content-type": "multipart/form-data; boundary=x"}),
        # from a browser (Origin): never read as JSON, even if it is (no CORS preflight)
        (b'{"observation": [1, 2, 2]}', {"content-type": "text/plain", "origin": "http://x.org"}),
        (b'{"observation": [1, 2, 2]}', {"origin": "null"}),
    ],
    ids=["form", "text", "binary", "deep", "multipart", "browser-text", "browser-none"],
)  # fmt: skip
def test_a_body_that_is_not_json_and_not_declared_so_is_415(http, service, raw, headers):
    sid = new_session(http)
    r = http.post(f"/v1/sessions/{sid}/step", content=raw, headers=headers)
    assert r.status_code == 415, r.text
    assert r.json() == {"detail": "body: send a JSON object (Content-Type: application/json)"}
    assert state_of(http, service, sid)[2] == 0
    r = http.post("/v1/sessions", content=raw.replace(b"observation", b"scenario"), headers=headers)
    assert r.status_code == 415 and service.store.session_ids() == [sid]


def test_declared_json_keeps_its_messages_and_an_empty_body_is_still_missing(http):
    sid = new_session(http)
    url = f"/v1/sessions/{sid}/step"
    r = http.post(
        url, content=b'{"observation": [1, 2', headers={"content-type": "application/json"}
    )
    assert r.status_code == 400 and r.json()["detail"].startswith("body: malformed JSON")
    r = http.post(
        url, content=b'{"observation": [1, 2, 2]}', headers={"content-type": "app/vnd+json"}
    )
    assert r.status_code == 200  # another type: read as JSON like any other
    r = http.post(
        url,
        content=b'{"observation": [1, 2, 2]}',
        headers={"content-type": "application/problem+json"},
    )
    assert r.status_code == 200  # a +json type is JSON, as FastAPI reads it
    for headers in ({}, {"content-type": "text/plain"}):
        r = http.post(url, content=b"", headers=headers)
        assert r.status_code == 422 and r.json() == {"detail": "body: required field missing"}
    big = b'{"observation": [' + b"1, " * 3000 + b"1]}"
    r = http.post(url, content=big, headers={"content-type": "text/plain"})
    assert (
        r.status_code == 413 and r.json()["detail"] == "body: larger than the limit of 4096 bytes"
    )


def test_health_is_ok_and_says_nothing_about_sessions(http):
    new_session(http)
    r = http.get("/v1/health")
    assert r.status_code == 200 and r.json() == {"status": "ok"}


def test_health_while_shutting_down_is_503(tmp_path):
    svc = SessionService(Store(tmp_path / "s.db"))
    http = TestClient(create_app(svc), base_url="http://localhost")
    svc.close(timeout=5)
    r = http.get("/v1/health")
    assert r.status_code == 503 and r.json() == {"detail": "service: shutting down"}
    assert r.headers["retry-after"] == "1"


def _race(http: TestClient, sid: str, n: int = 4) -> list[tuple[int, str | None]]:
    """``n`` creates of session ``sid`` let go at once; their statuses and details."""
    replies: list[tuple[int, str | None]] = []
    start = threading.Barrier(n)

    def create() -> None:
        start.wait()
        r = http.post("/v1/sessions", json={"scenario": "reduced", "id": sid})
        replies.append((r.status_code, r.json().get("detail")))

    threads = [threading.Thread(target=create) for _ in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return sorted(replies, key=str)


def test_racing_creates_of_one_id_give_one_session_and_409s(service):
    http = TestClient(create_app(service), base_url="http://localhost")
    for k in range(10):
        taken = (409, f"session: 'alice{k}' exists already")
        assert _race(http, f"alice{k}") == sorted([(201, None), taken, taken, taken], key=str)
    assert sorted(service.store.session_ids()) == sorted(f"alice{k}" for k in range(10))


def test_a_body_of_many_unknown_keys_names_the_first_and_costs_little(service):
    import json as _json
    import tracemalloc

    http = TestClient(create_app(service), base_url="http://localhost")
    body = _json.dumps({"scenario": "real", **{f"k{i}": 1 for i in range(50_000)}}).encode()
    tracemalloc.start()
    r = http.post("/v1/sessions", content=body, headers={"Content-Type": "application/json"})
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert (r.status_code, r.json()) == (422, {"detail": "k0: unknown field"})
    assert peak < 25 * len(body), peak / len(body)  # one pydantic error per key was ~90 x
    r = http.post("/v1/sessions", json={"scenario": "real", "sped": 1, "replan_evry": 2})
    assert r.json() == {"detail": "sped: unknown field"}

"""Labelled scenarios over HTTP: a session of a scenario file's content, stepped by labels."""

import tomllib
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from apomdp.http.app import create_app

COMPANION = Path(__file__).resolve().parents[2] / "examples" / "companion.toml"


@pytest.fixture
def http(service):
    return TestClient(create_app(service, max_body=8192), base_url="http://localhost")


def companion(http, **body):
    spec = tomllib.loads(COMPANION.read_text())
    r = http.post("/v1/sessions", json={"scenario": spec, "replan": "sync", **body})
    assert r.status_code == 201, r.text
    return r.json()["id"]


def step(http, sid, observation):
    r = http.post(f"/v1/sessions/{sid}/step", json={"observation": observation})
    assert r.status_code == 200, r.text
    return r.json()


def test_labels_and_numbers_give_the_same_states(http):
    by_label, by_number = companion(http), companion(http)
    a = step(http, by_label, [3, "normal", "ok"])
    b = step(http, by_number, [3, 2, 2])
    assert a == b
    a = step(http, by_label, {"distance": "far", "satisfaction": 1, "volume": "loud"})
    b = step(http, by_number, {"satisfaction": 1, "volume": 3, "distance": 3})
    assert a == b
    for sid in (by_label, by_number):
        info = http.get(f"/v1/sessions/{sid}").json()
        assert info["last_observation"] == [1, 3, 3] and info["samples"] == 1
        # flat index 9*(s-1) + 3*(v-1) + (d-1): (3, normal, ok) = 22 -> (1, loud, far) = 8
        first_action = http.get(f"/v1/sessions/{sid}/model").json()["cells"][0][0]
        assert http.get(f"/v1/sessions/{sid}/model").json()["cells"] == [[first_action, 22, 8, 1]]
    # the scenario's own values: V(3, normal, ok) = 19 is the best state
    values = http.get(f"/v1/sessions/{by_label}").json()["values"]
    table = values["functions"][0]
    assert table[22] == 19.0 and table[8] == 0 + 3 - 1 and values["weights"] == [1.0]


@pytest.mark.parametrize(
    ("observation", "detail"),
    [
        (
            [1, "normal", "okay"],
            "observation.distance: unknown label 'okay' (levels: near, ok, far, or 1..3)",
        ),
        (
            {"satisfaction": 1, "volume": "normal", "distance": "okay"},
            "observation.distance: unknown label 'okay' (levels: near, ok, far, or 1..3)",
        ),
        (["high", "normal", "ok"], "observation.satisfaction: must be an integer, got 'high'"),
        (
            [1, 2.5, "ok"],
            "observation[1]: must be an integer level or a label (a string), got 2.5",
        ),
        ([1, "normal", 4], "observation.distance: must be in 1..3, got 4"),
    ],
)
def test_bad_labels_are_422_naming_the_variable_and_learn_nothing(http, observation, detail):
    sid = companion(http)
    step(http, sid, [1, "quiet", "near"])
    r = http.post(f"/v1/sessions/{sid}/step", json={"observation": observation})
    assert r.status_code == 422 and r.json() == {"detail": detail}
    assert http.get(f"/v1/sessions/{sid}").json()["steps"] == 1


def test_a_values_expression_with_labels(http):
    sid = companion(http, values='5*(distance == "near") + (volume >= "normal")')
    table = http.get(f"/v1/sessions/{sid}").json()["values"]["functions"][0]
    assert table[:3] == [5.0, 0.0, 0.0]  # satisfaction 1, quiet: near, ok, far
    assert table[3:6] == [6.0, 1.0, 1.0]  # normal
    r = http.post("/v1/sessions", json={"scenario": "real", "values": "distance == 'ok'"})
    assert r.status_code == 422
    assert r.json()["detail"] == (
        "values: label 'ok' at 13 compared with distance, which has no labels: compare it with "
        "a level 1..3"
    )


def test_the_schema_shows_a_labelled_example(http):
    schema = http.get("/openapi.json").json()["components"]["schemas"]["StepRequest"]
    obs = schema["properties"]["observation"]
    assert {"satisfaction": 2, "volume": 1, "distance": "far"} in obs["examples"]
    assert obs["anyOf"][0]["items"] == {"anyOf": [{"type": "integer"}, {"type": "string"}]}

"""The step's fast path answers exactly what the documented route answers."""

from __future__ import annotations

import json

import pytest
from fastapi.testclient import TestClient

from apomdp.http.app import create_app
from apomdp.http.fast_step import simple_observation
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store


@pytest.mark.parametrize(
    ("body", "want"),
    [
        (b'{"observation": [1, 2, 3]}', [1, 2, 3]),
        (b'{"observation": {"volume": 2, "distance": "ok"}}', {"volume": 2, "distance": "ok"}),
        (b'{"observation": []}', []),
        (b'{"observation": [1, true, 3]}', None),  # a boolean: the route's message
        (b'{"observation": [1, 2.0, 3]}', None),  # a float: the route's message
        (b'{"observation": [1, null, 3]}', None),
        (b'{"observation": [1, 2, 3], "mood": 1}', None),  # an unknown field
        (b'{"observation": "1 2 3"}', None),
        (b'{"observation": [1, [2], 3]}', None),
        (b"[1, 2, 3]", None),
        (b'{"observation": [1, 2, 3]', None),  # malformed JSON: the route's 400
        (b'{"observation": [NaN]}', None),
        (b"", None),
    ],
)
def test_only_well_formed_bodies_take_the_fast_path(body, want):
    assert simple_observation(body) == want


BODIES = [
    {"observation": [1, 2, 3]},
    {"observation": {"satisfaction": 2, "volume": 1, "distance": 3}},
    {"observation": [1, 2]},  # wrong length: the state space's 422, on both paths
    {"observation": [1, 2, 4]},  # out of range
    {"observation": [1, True, 2]},  # the route's own message
    {"observation": [3, 3, 3], "mood": "happy"},
    {"observation": {"satisfaction": 2, "volume": 1}},  # missing variable
    {"observation": {"satisfaction": 2, "volume": 1, "distance": 1, "mood": 1}},
    {"observation": [2, 2, 2]},
    {"observation": ["2", 2, 2]},  # a string on an unlabelled variable
    {"observation": [3, 1, 2]},
]


def replies(tmp_path, fast: bool) -> list[tuple[int, object]]:
    service = SessionService(Store(tmp_path / f"fast-{fast}.sqlite3"))
    try:
        http = TestClient(
            create_app(service, max_body=4096, fast_step=fast), base_url="http://localhost"
        )
        r = http.post("/v1/sessions", json={"scenario": "real", "replan": "sync", "seed": 3})
        sid = r.json()["id"]
        out = []
        for body in BODIES:
            r = http.post(f"/v1/sessions/{sid}/step", content=json.dumps(body))
            out.append((r.status_code, r.json()))
        r = http.post("/v1/sessions/nobody/step", json={"observation": [1, 1, 1]})
        out.append((r.status_code, r.json()))
        out.append((0, service.get(sid).steps))
        return out
    finally:
        service.close()


def test_the_fast_path_gives_the_routes_replies(tmp_path):
    fast, slow = replies(tmp_path, True), replies(tmp_path, False)
    assert fast == slow
    statuses = [status for status, _ in fast]
    assert statuses == [200, 200, 422, 422, 422, 422, 422, 422, 200, 422, 200, 404, 0]
    assert fast[-1] == (0, 4)  # four accepted steps, nothing learned from the refused ones

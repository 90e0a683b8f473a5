"""The client's retry rule (issue 30, item 3): a step without an answer is sent again with the
same key, to the next URL, after a growing pause; a create is never sent twice."""

from __future__ import annotations

import json
import time

import httpx
import pytest

from apomdp.client import Client
from apomdp.client.api import ClientError, ServerError

REPLY = {
    "action": 1, "action_name": "b", "step": 3, "policy_version": 2, "reward": 0.5,
    "mean_entropy": 1.0, "complete": False,
    "explanation": {"suggested_action": 1, "suggested_action_name": "b", "override": False,
                    "value_impact": 0.5, "info_bonus": 0.0,
                    "top": [{"action": 1, "action_name": "b", "value": 2.0}]},
}  # fmt: skip


def _transport(statuses: list[int], sent: list[httpx.Request]) -> httpx.MockTransport:
    def answer(request: httpx.Request) -> httpx.Response:
        sent.append(request)
        status = statuses.pop(0) if statuses else 200
        if status != 200:
            return httpx.Response(status, json={"detail": "service: shutting down"})
        if request.url.path == "/v1/sessions":
            return httpx.Response(201, json={"id": "s"})
        return httpx.Response(200, json=REPLY)

    return httpx.MockTransport(answer)


def test_a_step_is_resent_with_its_key_to_the_next_url_after_a_503():
    sent: list[httpx.Request] = []
    urls = ["http://a.test", "http://b.test"]
    with Client(urls, transport=_transport([503, 502], sent), backoff=0.01) as c:
        t0 = time.monotonic()
        reply = c.step("s", [1, 2])
        assert time.monotonic() - t0 >= 0.01 + 0.02  # the pauses grow: 0.01 s, then 0.02 s
        assert reply.step == 3 and c.retried == 2
    assert [r.url.host for r in sent] == ["a.test", "b.test", "a.test"]
    keys = {r.headers["idempotency-key"] for r in sent}
    assert len(keys) == 1 and len(next(iter(keys))) == 32  # one random key for the step
    assert all(json.loads(r.content) == {"observation": [1, 2]} for r in sent)


def test_retries_are_bounded_and_a_create_is_not_resent():
    sent: list[httpx.Request] = []
    with Client("http://a.test", transport=_transport([503] * 9, sent), retries=2,
                backoff=0.0) as c:  # fmt: skip
        with pytest.raises(ServerError, match="shutting down"):
            c.step("s", [1, 2], key="mine")
        assert len(sent) == 3 and {r.headers["idempotency-key"] for r in sent} == {"mine"}
        sent.clear()
        with pytest.raises(ServerError):
            c.create_session({"variables": {"a": 2}, "actions": ["x"], "values": "a"})
        assert len(sent) == 1  # not keyed: never sent twice


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"url": []}, "url: give one URL or a list of URLs"),
        ({"url": "http://a.test", "retries": -1}, "retries: must be an integer >= 0"),
        ({"url": "http://a.test", "backoff": 99}, r"backoff: must be in \[0, 60\] seconds"),
    ],
)
def test_bad_client_settings_are_one_line(kwargs, message):
    with pytest.raises(ClientError, match=message):
        Client(**kwargs)

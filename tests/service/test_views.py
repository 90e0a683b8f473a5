"""The step reply is declared once (StepResult); every adapter's reply follows that declaration."""

import dataclasses
import json

from apomdp.client.api import StepReply
from apomdp.frontends.ros1 import decision_fields
from apomdp.http.models import StepResponse
from apomdp.http.payloads import REPLY_FIELDS, step_json, step_payload
from apomdp.service.views import Explanation, StepResult

NAMES = ("volume_up", "volume_down", "move_closer")
RESULT = StepResult(
    2, "move_closer", 7, 3, 0.25, 1.5, True,
    Explanation(((2, 4.0), (0, 3.5)), 0, True, -0.75, 1.0, NAMES),
)  # fmt: skip


def test_the_declaration_is_the_wire_order():
    assert REPLY_FIELDS == (
        "action", "action_name", "step", "policy_version", "reward", "mean_entropy",
        "complete", "explanation",
    )  # fmt: skip


def test_the_http_schema_is_generated_from_the_declaration():
    declared = {f.name: f for f in dataclasses.fields(StepResult)}
    assert tuple(StepResponse.model_fields) == REPLY_FIELDS
    for name, info in StepResponse.model_fields.items():
        f = declared[name]
        assert info.description == f.metadata["wire"], name
        assert info.is_required() == (f.default is dataclasses.MISSING), name
        if not info.is_required():
            assert info.default == f.default, name
    schema = StepResponse.model_json_schema()
    assert schema["required"] == [
        "action", "action_name", "step", "policy_version", "reward", "mean_entropy"
    ]  # fmt: skip
    assert schema["description"] == "The robot's next action."


def test_the_json_reply_and_the_client_follow_the_declaration():
    payload = step_payload(RESULT)
    assert tuple(payload) == REPLY_FIELDS
    body = step_json(RESULT)
    assert tuple(json.loads(body)) == REPLY_FIELDS
    assert StepResponse.model_validate_json(body).model_dump() == json.loads(body)
    reply = StepReply.from_json(json.loads(body))
    assert [f.name for f in dataclasses.fields(StepReply)] == list(REPLY_FIELDS)
    for f in dataclasses.fields(StepReply):
        if f.name != "explanation":
            assert getattr(reply, f.name) == getattr(RESULT, f.name), f.name
            assert type(getattr(reply, f.name)) is type(getattr(RESULT, f.name)), f.name
    assert reply.explanation == {
        "suggested_action": 0,
        "suggested_action_name": "volume_up",
        "override": True,
        "value_impact": -0.75,
        "info_bonus": 1.0,
        "top": [
            {"action": 2, "action_name": "move_closer", "value": 4.0},
            {"action": 0, "action_name": "volume_up", "value": 3.5},
        ],
    }
    defaults = {f.name: f.default for f in dataclasses.fields(StepResult)}
    assert {f.name: f.default for f in dataclasses.fields(StepReply)} == defaults
    # a reply without the optional fields (an older server) takes their defaults
    old = {k: v for k, v in json.loads(body).items() if k not in ("complete", "explanation")}
    assert StepReply.from_json(old) == dataclasses.replace(reply, complete=False, explanation=None)


def test_the_ros_decision_carries_every_field_of_the_declaration():
    d = decision_fields("s1", [2, 1, 3], ("satisfaction", "volume", "distance"), RESULT)
    for name in REPLY_FIELDS:
        if name != "explanation":
            assert d[name] == getattr(RESULT, name), name
    assert (d["override"], d["suggested_action"]) == (True, 0)
    assert (d["value_impact"], d["info_bonus"]) == (-0.75, 1.0)
    assert (d["top_actions"], d["top_values"]) == (["move_closer", "volume_up"], [4.0, 3.5])
    assert d["observation"] == [2, 1, 3] and d["session_id"] == "s1"

"""The JSON bodies of the service's replies, built from its views in one place.

Every adapter that answers with these objects — the HTTP routes and the step's fast path, the
dashboard's history, the ROS node's decisions — builds them here, so a field is declared once
(the schema's pydantic models in :mod:`apomdp.http.models` document the same fields; the step's
reply and its schema are both generated from :class:`~apomdp.service.views.StepResult`).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from collections.abc import Sequence
from typing import Any

from apomdp.service.store import EventRow, StudyLink
from apomdp.service.views import Explanation, OperatorView, StepResult


def explanation_json(why: Explanation | None) -> dict[str, Any] | None:
    """Why an action won: the best actions with their values, the action's value impact and
    information bonus, the policy's own action and whether an operator overrode it."""
    if why is None:
        return None
    actions = why.actions
    return {
        "suggested_action": why.suggested,
        "suggested_action_name": actions[why.suggested],
        "override": why.override,
        "value_impact": why.value_impact,
        "info_bonus": why.info_bonus,
        "top": [{"action": a, "action_name": actions[a], "value": v} for a, v in why.top],
    }


def link_json(link: StudyLink | None) -> dict[str, Any] | None:
    """A session's place in a study."""
    if link is None:
        return None
    return {
        "study": link.study,
        "participant": link.participant,
        "condition": link.condition,
        "position": link.position,
    }


def operator_json(op: OperatorView, actions: Sequence[str]) -> dict[str, Any]:
    """A session's operator state and progress."""
    pending = op.pending_override
    return {
        "paused": op.paused,
        "pending_override": pending,
        "pending_override_name": None if pending is None else actions[pending],
        "excluded": op.excluded,
        "finished": op.finished,
        "complete": op.complete,
        "active_seconds": op.active_seconds,
        "study": link_json(op.study),
        "max_steps": op.max_steps,
        "max_minutes": op.max_minutes,
    }


#: The reply's fields, in wire order: :class:`~apomdp.service.views.StepResult`'s.
REPLY_FIELDS = tuple(f.name for f in dataclasses.fields(StepResult))


def step_payload(r: StepResult) -> dict[str, Any]:
    """The reply to a step (the ``StepResponse`` schema): every field of the result, the
    explanation as its JSON object."""
    payload = {name: getattr(r, name) for name in REPLY_FIELDS}
    payload["explanation"] = explanation_json(r.explanation)
    return payload


@functools.lru_cache(maxsize=4096)
def _string(text: str) -> str:
    return json.dumps(text)


def step_json(r: StepResult) -> bytes:
    """:func:`step_payload` as strict JSON bytes: ``json.dumps`` of it with no spaces, written
    out by hand (the step's reply is the service's most frequent; this takes a fifth of the
    time); a number that is not finite falls back to ``json.dumps``, which refuses it."""
    why = r.explanation
    numbers: tuple[float, ...] = (r.reward, r.mean_entropy)
    if why is not None:
        numbers += (why.value_impact, why.info_bonus, *(v for _, v in why.top))
    if why is None or not all(math.isfinite(x) for x in numbers):
        return json.dumps(step_payload(r), separators=(",", ":"), allow_nan=False).encode()
    names = why.actions
    top = ",".join(
        f'{{"action":{a},"action_name":{_string(names[a])},"value":{v!r}}}' for a, v in why.top
    )
    text = (
        f'{{"action":{r.action},"action_name":{_string(r.action_name)},"step":{r.step},'
        f'"policy_version":{r.policy_version},"reward":{r.reward!r},'
        f'"mean_entropy":{r.mean_entropy!r},"complete":{"true" if r.complete else "false"},'
        f'"explanation":{{"suggested_action":{why.suggested},'
        f'"suggested_action_name":{_string(names[why.suggested])},'
        f'"override":{"true" if why.override else "false"},"value_impact":{why.value_impact!r},'
        f'"info_bonus":{why.info_bonus!r},"top":[{top}]}}}}'
    )
    return text.encode()


def event_json(e: EventRow) -> dict[str, Any]:
    """An operator's event."""
    return {"seq": e.seq, "at": e.at, "step": e.step, "kind": e.kind, "detail": e.detail}

"""The service's views as the HTTP reply models: a session's status and line, a population.

The service answers dataclasses (:mod:`apomdp.service.views`); these functions build the
pydantic reply models of :mod:`apomdp.http.models` from them (the JSON of a step and of the
operator state is built by :mod:`apomdp.http.payloads`, shared with the fast step path).
"""

from __future__ import annotations

from typing import Any

from apomdp.http.models import (
    ExplanationModel,
    PopulationResponse,
    PopulationSessionModel,
    PriorDescription,
    SessionPopulationModel,
    SessionResponse,
    ValueTablesModel,
)
from apomdp.http.payloads import explanation_json, operator_json
from apomdp.service.views import Explanation, PopulationSummary, SessionPopulation, SessionStatus


def summary_fields(s: SessionStatus) -> dict[str, Any]:
    """The fields of a session's line in the list (also the start of its full status)."""
    return {
        "id": s.id,
        "created": s.created,
        "scenario": s.scenario,
        "reward": s.reward,
        "steps": s.steps,
        "policy_version": s.policy_version,
        "last_action": s.last_action,
        "last_action_name": None if s.last_action is None else s.actions[s.last_action],
        "mean_entropy": s.mean_entropy,
        "top3_share": s.top3_share,
        "top_value_share": s.top_value_share,
        "cumulative_reward": s.cumulative_reward,
        "operator": operator_json(s.operator, s.actions),
    }


def _population_model(p: SessionPopulation | None) -> SessionPopulationModel | None:
    if p is None:
        return None
    return SessionPopulationModel(
        name=p.name,
        kind=p.kind,
        members=p.members,
        member_steps=p.member_steps,
        prior=None if p.prior is None else PriorDescription(**p.prior),
        type_posterior=None if p.type_posterior is None else list(p.type_posterior),
        digest=p.digest,
    )


def population_response(p: PopulationSummary) -> PopulationResponse:
    """The reply of ``GET /v1/populations/{name}``."""
    return PopulationResponse(
        name=p.name,
        n_states=p.n_states,
        n_actions=p.n_actions,
        sessions=[PopulationSessionModel(id=sid, steps=n) for sid, n in p.sessions],
        samples=p.samples,
        kind=p.kind,
        next_prior=None if p.next_prior is None else PriorDescription(**p.next_prior),
    )


def status_response(s: SessionStatus) -> SessionResponse:
    """The reply of ``GET /v1/sessions/{id}``: a session's configuration and progress."""
    return SessionResponse(
        **summary_fields(s),
        config=s.config,
        variables=s.variables,
        actions=list(s.actions),
        n_states=s.n_states,
        samples=s.samples,
        policy_digest=s.policy_digest,
        replanning=s.replanning,
        last_observation=None if s.last_observation is None else list(s.last_observation),
        replay_mismatches=s.replay_mismatches,
        values=ValueTablesModel.model_validate(s.values),
        reward_params=s.reward_params,
        learning=s.learning,
        solve=s.solve,
        population=_population_model(s.population),
        plan_age=s.plan_age,
        explanation=_explanation_model(s.explanation),
    )


def _explanation_model(why: Explanation | None) -> ExplanationModel | None:
    data = explanation_json(why)
    return None if data is None else ExplanationModel.model_validate(data)
